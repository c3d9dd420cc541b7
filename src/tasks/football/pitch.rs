//! A standard 105 x 68 m pitch's markings (IFAB Laws of the Game, Law 1) in metres, origin
//! at the centre, for drawing trajectories: the environment's normalised pitch is this one
//! ([`super::labels::Pitch::new`]`(105, 68)`).

/// Half the pitch length (m).
pub const HALF_LENGTH_M: f64 = 52.5;
/// Half the pitch width (m).
pub const HALF_WIDTH_M: f64 = 34.0;

/// The markings as polylines: touch and goal lines, halfway line, centre circle,
/// penalty and goal areas and the goals, both ends.
pub fn markings() -> Vec<Vec<(f64, f64)>> {
    let (l, w) = (HALF_LENGTH_M, HALF_WIDTH_M);
    let rect = |x0: f64, x1: f64, y: f64| vec![(x0, -y), (x1, -y), (x1, y), (x0, y), (x0, -y)];
    let circle: Vec<(f64, f64)> = (0..=64)
        .map(|i| {
            let a = i as f64 / 64.0 * std::f64::consts::TAU;
            (9.15 * a.cos(), 9.15 * a.sin())
        })
        .collect();
    let mut lines = vec![rect(-l, l, w), vec![(0.0, -w), (0.0, w)], circle];
    for side in [-1.0, 1.0] {
        let end = side * l;
        // Penalty area 16.5 m deep, 40.32 m wide; goal area 5.5 m by 18.32 m; goal 7.32 m.
        lines.push(rect(end, end - side * 16.5, 20.16));
        lines.push(rect(end, end - side * 5.5, 9.16));
        lines.push(rect(end, end + side * 2.0, 3.66));
    }
    lines
}
