//! The paper's 12 football actions and how a real player's motion is labelled with them.
//!
//! Movement actions 0-7 point every 45 degrees in a frame whose action 0 points from the
//! player to the centre of the goal it attacks (attackers: `(+1, 0)`; defenders defend
//! there and attack `(-1, 0)`); the numbering turns counter-clockwise (y up), so action 2
//! is 90 degrees to the left of the goal direction. Directions are measured in the
//! normalised pitch coordinates the environment moves players in.

/// Actions per player.
pub const N_ACTIONS: usize = 12;
/// No movement.
pub const IDLE: u8 = 8;
/// High pass.
pub const HIGH_PASS: u8 = 9;
/// Short (ground) pass.
pub const SHORT_PASS: u8 = 10;
/// Shot.
pub const SHOT: u8 = 11;
/// Action names, by index.
pub const NAMES: [&str; N_ACTIONS] = [
    "move 0 (to goal)",
    "move 45 (left)",
    "move 90 (left)",
    "move 135 (left)",
    "move 180 (away)",
    "move 225 (right)",
    "move 270 (right)",
    "move 315 (right)",
    "idle",
    "high pass",
    "short pass",
    "shot",
];

/// Normalised pitch coordinates, as in GFootball: x in [-1, 1], y in [-0.42, 0.42].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Pitch {
    /// Metres per normalised unit along x (half the pitch length).
    pub metres_x: f64,
    /// Metres per normalised unit along y (half the pitch width / 0.42).
    pub metres_y: f64,
}

/// Half-width of the normalised pitch along y.
pub const HALF_WIDTH: f64 = 0.42;
/// Half-width of the goal mouth in normalised units (GFootball's, the paper's).
pub const GOAL_HALF_WIDTH: f64 = 0.044;

impl Pitch {
    /// The pitch of a match file (105 x 68 m for SkillCorner).
    pub fn new(length_m: f64, width_m: f64) -> Self {
        Pitch {
            metres_x: length_m / 2.0,
            metres_y: width_m / 2.0 / HALF_WIDTH,
        }
    }

    /// Metres (attacking towards +x) to normalised coordinates.
    pub fn normalise(&self, x: f64, y: f64) -> [f64; 2] {
        [x / self.metres_x, y / self.metres_y]
    }

    /// Length in metres of a normalised displacement.
    pub fn metres(&self, d: [f64; 2]) -> f64 {
        (d[0] * self.metres_x).hypot(d[1] * self.metres_y)
    }
}

/// The movement action from `p` to `q` (normalised positions one step of `dt` seconds
/// apart) for a player attacking the goal centre `goal`: [`IDLE`] below `idle_speed`
/// metres per second, else the nearest of the 8 directions.
pub fn movement(
    p: [f64; 2],
    q: [f64; 2],
    goal: [f64; 2],
    pitch: &Pitch,
    dt: f64,
    idle_speed: f64,
) -> u8 {
    let d = [q[0] - p[0], q[1] - p[1]];
    if pitch.metres(d) / dt < idle_speed {
        return IDLE;
    }
    let to_goal = (goal[1] - p[1]).atan2(goal[0] - p[0]);
    let rel = (d[1].atan2(d[0]) - to_goal).rem_euclid(std::f64::consts::TAU);
    let k = (rel / std::f64::consts::FRAC_PI_4).round() as u8;
    k % 8
}

/// The goal centre a team attacks: attackers `(+1, 0)`, defenders `(-1, 0)`.
pub fn goal_of(attacker: bool) -> [f64; 2] {
    if attacker {
        [1.0, 0.0]
    } else {
        [-1.0, 0.0]
    }
}

/// What the ball did after leaving its holder.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Flight {
    /// Highest ball height seen during the flight (metres), if the file gave any.
    pub max_z: Option<f64>,
    /// Whether a ball detection during the flight lay off the pitch: broadcast tracking
    /// projects a ball in the air onto the ground far behind it.
    pub off_pitch: bool,
    /// Distance from the release to the reception, metres.
    pub length_m: f64,
}

/// The pass action of a flight: a high pass when the ball rose to `high_z` metres, or was
/// projected off the pitch, or (no height known) travelled at least `high_length` metres;
/// a short pass otherwise.
pub fn pass(flight: &Flight, high_z: f64, high_length: f64) -> u8 {
    let high = match flight.max_z {
        Some(z) => z >= high_z || flight.off_pitch,
        None => flight.off_pitch || flight.length_m >= high_length,
    };
    if high {
        HIGH_PASS
    } else {
        SHORT_PASS
    }
}
