//! From frames to last-pass sequences: attack directions, team possessions, holders,
//! the last pass of each possession, shots and goals, the players of a 2vs2 or 4vs8
//! situation and their tracks. Every rule's threshold is a field of [`Rules`].

use super::labels::Pitch;
use super::tracking::{Frame, Match, Object, Side};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// Frames per second of SkillCorner broadcast tracking.
pub const FPS: f64 = 10.0;
/// Seconds per step.
pub const DT: f64 = 1.0 / FPS;

/// The thresholds of every rule (defaults in `docs/specs.md` and `docs/football.md`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Rules {
    /// A frame without a holder id takes the nearest identified player of the team in
    /// possession within this distance of the ball (m).
    pub holder_radius_m: f64,
    /// Steps a sequence lasts at most (the paper's 8.5 s).
    pub max_steps: usize,
    /// Longest gap (frames) in a chosen player's track that is interpolated; a longer
    /// absence ends the sequence there.
    pub max_gap_frames: usize,
    /// Sequences shorter than this (steps) after truncation are skipped.
    pub min_steps: usize,
    /// Width (frames) of the centred moving average applied to every track.
    pub smooth_frames: usize,
    /// Slower than this (m/s) is the idle action.
    pub idle_speed_m_s: f64,
    /// Ball detections further than this outside the pitch are dropped (a ball in the
    /// air is projected onto the ground behind it), m.
    pub ball_off_pitch_m: f64,
    /// Ball detections implying a faster move from the previous kept one are dropped, m/s.
    pub ball_max_speed_m_s: f64,
    /// Gaps in the ball track up to this many frames are interpolated; longer ones take
    /// the holder's position where it is known.
    pub ball_gap_frames: usize,
    /// A pass whose ball rose this high is a high pass (m).
    pub high_pass_z_m: f64,
    /// Without any ball height, a pass at least this long is a high pass (m).
    pub high_pass_length_m: f64,
    /// A shot: the ball leaves the last holder at least this fast (m/s) ...
    pub shot_speed_m_s: f64,
    /// ... heading to cross the goal line within this distance of its centre (m) ...
    pub shot_width_m: f64,
    /// ... released within this distance of the goal centre (m) ...
    pub shot_range_m: f64,
    /// ... within this many seconds after the release.
    pub shot_window_s: f64,
    /// A goal from the ball: seen beyond the goal line within this distance of the
    /// centre (the posts are 3.66 m from it; detection error allowed), m.
    pub goal_mouth_m: f64,
    /// A goal from the restart: the possession is followed by a stoppage this long (s),
    /// the kick-off after a goal taking about a minute ...
    pub restart_stoppage_s: f64,
    /// ... and the first ball seen within 10 s of the restart is further than this from
    /// both goal lines (else it is a set piece: corner, goal kick, free kick), m.
    pub restart_set_piece_m: f64,
}

impl Default for Rules {
    fn default() -> Self {
        Rules {
            holder_radius_m: 1.5,
            max_steps: 85,
            max_gap_frames: 5,
            min_steps: 5,
            smooth_frames: 3,
            idle_speed_m_s: 1.0,
            ball_off_pitch_m: 2.0,
            ball_max_speed_m_s: 40.0,
            ball_gap_frames: 10,
            high_pass_z_m: 1.5,
            high_pass_length_m: 30.0,
            shot_speed_m_s: 12.0,
            shot_width_m: 10.0,
            shot_range_m: 35.0,
            shot_window_s: 3.0,
            goal_mouth_m: 4.5,
            restart_stoppage_s: 55.0,
            restart_set_piece_m: 20.0,
        }
    }
}

/// How a team possession ended.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Outcome {
    /// A goal (from the ball or the restart).
    Goal,
    /// A shot without a goal.
    Shot,
    /// The other team took the ball over.
    Lost,
    /// Play stopped (out of play, foul, end of the period) or the file's possession
    /// stopped.
    Stoppage,
}

/// A maximal run of frames with one team in possession (consecutive frame numbers, one
/// period).
#[derive(Clone, Debug, PartialEq)]
pub struct Run {
    /// The team in possession.
    pub side: Side,
    /// The period.
    pub period: u8,
    /// First frame index (into `Match::frames`).
    pub start: usize,
    /// Last frame index.
    pub end: usize,
    /// Whether the next frame is the other team's possession.
    pub turnover: bool,
    /// Index of the next frame with a possession in the same period.
    pub next: Option<usize>,
}

/// The last pass of a run.
#[derive(Clone, Debug, PartialEq)]
pub struct LastPass {
    /// The passer's id.
    pub passer: u32,
    /// The receiver's id.
    pub receiver: u32,
    /// The passer's last frame on the ball: the sequence's start.
    pub start: usize,
    /// The receiver's first frame on the ball.
    pub reception: usize,
    /// Whether some frame between the two has no detection at all (camera away, replay):
    /// the pass seen may not be the real last pass.
    pub across_gap: bool,
}

/// One run with its holders, last pass and outcome.
#[derive(Clone, Debug, PartialEq)]
pub struct Possession {
    /// The frames.
    pub run: Run,
    /// `+1` when the team attacks towards +x in this period, `-1` otherwise.
    pub sign: f64,
    /// Per frame of the run, the holder's id (the file's, else the nearest player).
    pub holders: Vec<Option<u32>>,
    /// Whether the run has two or more distinct holders named by the file itself.
    pub file_pass: bool,
    /// The last pass.
    pub last_pass: Option<LastPass>,
    /// The last holder's release frame when it is a shot.
    pub shot: Option<usize>,
    /// The ball was seen in the goal.
    pub goal_by_ball: bool,
    /// The restart rule found a goal.
    pub goal_by_restart: bool,
    /// How it ended.
    pub outcome: Outcome,
}

impl Possession {
    /// The frame of the event that ended the run: the shot's release, else its last frame.
    pub fn event(&self) -> usize {
        self.shot.unwrap_or(self.run.end)
    }

    fn holder(&self, fi: usize) -> Option<u32> {
        fi.checked_sub(self.run.start)
            .and_then(|k| self.holders.get(k).copied().flatten())
    }
}

/// A match's possessions and the counts the report gives.
#[derive(Clone, Debug)]
pub struct Analysis {
    /// Per period, `+1` when the home team attacks towards +x.
    pub home_sign: BTreeMap<u8, f64>,
    /// Every team possession in order.
    pub possessions: Vec<Possession>,
}

/// Which players a task takes.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Sizes {
    /// Attackers: passer, receiver, then the nearest to the ball.
    pub attackers: usize,
    /// Defenders: the nearest to the ball.
    pub defenders: usize,
}

/// Why a last pass gave no sequence.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
pub enum Skip {
    /// The passer is not detected at the start.
    PasserOutOfView,
    /// The receiver is not detected at the start.
    ReceiverOutOfView,
    /// Too few identified attackers detected at the start.
    FewAttackers(usize),
    /// Too few identified defenders detected at the start.
    FewDefenders(usize),
    /// A chosen player leaves the view before `min_steps`.
    ShortInView(usize),
}

impl std::fmt::Display for Skip {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Skip::PasserOutOfView => write!(f, "passer not in view at the start"),
            Skip::ReceiverOutOfView => write!(f, "receiver not in view at the start"),
            Skip::FewAttackers(n) => write!(f, "fewer than {n} attackers in view at the start"),
            Skip::FewDefenders(n) => write!(f, "fewer than {n} defenders in view at the start"),
            Skip::ShortInView(n) => {
                write!(f, "a chosen player leaves the view within {n} steps")
            }
        }
    }
}

/// How a sequence ended.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Ending {
    /// At a goal (after the shot, or at the possession's end).
    Goal,
    /// At a shot's release.
    Shot,
    /// The ball was lost.
    Lost,
    /// Play stopped.
    Stoppage,
    /// The `max_steps` limit.
    TimeLimit,
    /// A chosen player left the view (longer than `max_gap_frames`).
    OutOfView,
}

impl Ending {
    /// Whether an event (not a limit) ended the sequence.
    pub fn terminal(self) -> bool {
        !matches!(self, Ending::TimeLimit | Ending::OutOfView)
    }
}

/// One last-pass sequence of a task, in normalised coordinates, attacking towards +x.
#[derive(Clone, Debug, PartialEq)]
pub struct Sequence {
    /// Index of the possession in [`Analysis::possessions`].
    pub possession: usize,
    /// Agents' ids: attackers (passer, receiver, others) then defenders.
    pub agents: Vec<u32>,
    /// Number of attackers among `agents`.
    pub attackers: usize,
    /// Steps.
    pub len: usize,
    /// `(len + 1) x agents` positions.
    pub positions: Vec<[f64; 2]>,
    /// `len + 1` ball positions.
    pub ball: Vec<[f64; 2]>,
    /// Per state, the agent holding the ball.
    pub holder: Vec<Option<usize>>,
    /// The passer's action at step 0 (high or short pass).
    pub pass: u8,
    /// The step at which the holder shoots (the last step), if the sequence ends so.
    pub shot_step: Option<usize>,
    /// How it ended.
    pub ending: Ending,
    /// Whether the possession ended in a shot or goal within `max_steps` of the start
    /// (a target-RL initial state).
    pub target: bool,
}

/// Per period, `+1` when home attacks towards +x: as the data states it
/// ([`super::tracking::MatchInfo::attack`]), else each team defends the goal its
/// goalkeeper stands nearer to (all players' mean x when no goalkeeper is seen).
pub fn attack_directions(m: &Match) -> BTreeMap<u8, f64> {
    let mut found = goalkeeper_directions(m);
    found.extend(m.info.attack.iter().map(|(&p, &s)| (p, s)));
    found
}

/// [`attack_directions`] by the goalkeepers' (or all players') mean x.
fn goalkeeper_directions(m: &Match) -> BTreeMap<u8, f64> {
    // (home gk sum, n, away gk sum, n, home all sum, n, away all sum, n)
    let mut sums: BTreeMap<u8, [f64; 8]> = BTreeMap::new();
    for f in &m.frames {
        let Some(p) = f.period else { continue };
        let s = sums.entry(p).or_default();
        for d in &f.detections {
            if let Object::Player { id, side } = d.object {
                let gk = m.info.player(id).is_some_and(|p| p.role == "GK");
                let o = if side == Side::Home { 0 } else { 2 };
                if gk {
                    s[o] += d.x;
                    s[o + 1] += 1.0;
                }
                s[4 + o] += d.x;
                s[4 + o + 1] += 1.0;
            }
        }
    }
    sums.into_iter()
        .filter_map(|(p, s)| {
            let (h, a) = if s[1] > 0.0 && s[3] > 0.0 {
                (s[0] / s[1], s[2] / s[3])
            } else if s[5] > 0.0 && s[7] > 0.0 {
                (s[4] / s[5], s[6] / s[7])
            } else {
                return None;
            };
            Some((p, if h < a { 1.0 } else { -1.0 }))
        })
        .collect()
}

/// Every maximal team possession.
pub fn runs(frames: &[Frame]) -> Vec<Run> {
    let mut out = Vec::new();
    let mut i = 0;
    let follows = |a: &Frame, b: &Frame, team| {
        b.period == a.period && b.team == team && b.frame == a.frame + 1
    };
    while i < frames.len() {
        let (Some(period), Some(side)) = (frames[i].period, frames[i].team) else {
            i += 1;
            continue;
        };
        let mut j = i;
        while j + 1 < frames.len() && follows(&frames[j], &frames[j + 1], Some(side)) {
            j += 1;
        }
        let turnover =
            j + 1 < frames.len() && follows(&frames[j], &frames[j + 1], Some(side.other()));
        let mut k = j + 1;
        while k < frames.len() && frames[k].period == Some(period) && frames[k].team.is_none() {
            k += 1;
        }
        let next = (k < frames.len() && frames[k].period == Some(period)).then_some(k);
        out.push(Run {
            side,
            period,
            start: i,
            end: j,
            turnover,
            next,
        });
        i = j + 1;
    }
    out
}

/// A ball detection after cleaning, in metres, attacking towards +x.
#[derive(Clone, Copy, Debug, Default)]
struct BallSeen {
    pos: Option<[f64; 2]>,
    z: Option<f64>,
    off_pitch: bool,
}

/// The ball over frames `a..=b` (clamped to the match) with off-pitch and too-fast
/// detections dropped.
fn ball_seen(m: &Match, a: usize, b: usize, sign: f64, r: &Rules) -> Vec<BallSeen> {
    let (hx, hy) = (m.info.pitch_length / 2.0, m.info.pitch_width / 2.0);
    let b = b.min(m.frames.len() - 1);
    let mut out = vec![BallSeen::default(); b + 1 - a];
    let mut last: Option<(usize, [f64; 2])> = None;
    let mut rejected = 0;
    for k in a..=b {
        let Some(d) = m.frames[k].ball() else {
            continue;
        };
        let p = [sign * d.x, sign * d.y];
        let seen = &mut out[k - a];
        if p[0].abs() > hx + r.ball_off_pitch_m || p[1].abs() > hy + r.ball_off_pitch_m {
            seen.off_pitch = true;
            continue;
        }
        if let Some((lk, lp)) = last {
            let v = dist(p, lp) / ((k - lk) as f64 * DT);
            // Three rejections in a row: the kept point was the outlier; start again.
            if v > r.ball_max_speed_m_s && rejected < 3 {
                rejected += 1;
                continue;
            }
        }
        rejected = 0;
        last = Some((k, p));
        seen.pos = Some(p);
        seen.z = d.z;
    }
    out
}

fn dist(a: [f64; 2], b: [f64; 2]) -> f64 {
    (a[0] - b[0]).hypot(a[1] - b[1])
}

/// Position of identified player `id` at frame `fi`, metres, attacking towards +x.
fn player_at(m: &Match, fi: usize, id: u32, sign: f64) -> Option<[f64; 2]> {
    m.frames[fi].player(id).map(|d| [sign * d.x, sign * d.y])
}

/// Finds the possessions of a match with their holders, last passes and outcomes.
pub fn analyse(m: &Match, r: &Rules) -> Analysis {
    let home_sign = attack_directions(m);
    let window = (r.shot_window_s * FPS).round() as usize;
    let mut possessions = Vec::new();
    for run in runs(&m.frames) {
        let Some(&hs) = home_sign.get(&run.period) else {
            continue;
        };
        let sign = if run.side == Side::Home { hs } else { -hs };
        let (holders, file_pass) = holders(m, &run, sign, r);
        let segs = holder_segments(&run, &holders);
        let last_pass = (segs.len() >= 2).then(|| {
            let (p, q) = (segs[segs.len() - 2], segs[segs.len() - 1]);
            LastPass {
                passer: p.0,
                receiver: q.0,
                start: p.2,
                reception: q.1,
                across_gap: (p.2..q.1).any(|fi| m.frames[fi].detections.is_empty()),
            }
        });
        let shot = segs
            .last()
            .and_then(|&(h, _, release)| shot(m, h, release, sign, window, r));
        let (goal_by_ball, goal_by_restart) = goal(m, &run, sign, window, r);
        let outcome = if goal_by_ball || goal_by_restart {
            Outcome::Goal
        } else if shot.is_some() {
            Outcome::Shot
        } else if run.turnover {
            Outcome::Lost
        } else {
            Outcome::Stoppage
        };
        possessions.push(Possession {
            run,
            sign,
            holders,
            file_pass,
            last_pass,
            shot,
            goal_by_ball,
            goal_by_restart,
            outcome,
        });
    }
    Analysis {
        home_sign,
        possessions,
    }
}

/// The holder of every frame of `run`: the file's when it names one of the side's
/// players, else the side's player nearest the ball within the holder radius; and
/// whether the file's own holders change (a pass the file records).
fn holders(m: &Match, run: &Run, sign: f64, r: &Rules) -> (Vec<Option<u32>>, bool) {
    let ball = ball_seen(m, run.start, run.end, sign, r);
    let mut holders = Vec::with_capacity(run.end + 1 - run.start);
    let mut file_holders: Vec<u32> = Vec::new();
    for (k, fi) in (run.start..=run.end).enumerate() {
        let f = &m.frames[fi];
        let own = |id: u32| m.info.player(id).is_some_and(|p| p.side == run.side);
        let h = match f.holder.filter(|&h| own(h)) {
            Some(h) => {
                if file_holders.last() != Some(&h) {
                    file_holders.push(h);
                }
                Some(h)
            }
            None => ball[k].pos.and_then(|b| {
                f.detections
                    .iter()
                    .filter_map(|d| match d.object {
                        Object::Player { id, side } if side == run.side => {
                            Some((dist([sign * d.x, sign * d.y], b), id))
                        }
                        _ => None,
                    })
                    .filter(|&(dd, _)| dd <= r.holder_radius_m)
                    .min_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)))
                    .map(|(_, id)| id)
            }),
        };
        holders.push(h);
    }
    (holders, file_holders.len() >= 2)
}

/// Segments `(holder, first frame, last frame)` of one holder (unknown frames between
/// two equal holders join them).
fn holder_segments(run: &Run, holders: &[Option<u32>]) -> Vec<(u32, usize, usize)> {
    let mut segs: Vec<(u32, usize, usize)> = Vec::new();
    for (k, h) in holders.iter().enumerate() {
        let Some(h) = *h else { continue };
        match segs.last_mut() {
            Some(s) if s.0 == h => s.2 = run.start + k,
            _ => segs.push((h, run.start + k, run.start + k)),
        }
    }
    segs
}

/// The frame of a shot by the last holder `h`, released at `release`: the ball leaves
/// them fast towards the goal mouth, or is seen beyond the goal line near it, within
/// `window` frames.
fn shot(m: &Match, h: u32, release: usize, sign: f64, window: usize, r: &Rules) -> Option<usize> {
    let hx = m.info.pitch_length / 2.0;
    let goal_c = [hx, 0.0];
    let after = ball_seen(m, release, release + window, sign, r);
    let from = after[0]
        .pos
        .or_else(|| player_at(m, release, h, sign))
        .or_else(|| after.iter().find_map(|b| b.pos))?;
    if dist(from, goal_c) > r.shot_range_m {
        return None;
    }
    let pts: Vec<(usize, [f64; 2])> = after
        .iter()
        .enumerate()
        .filter_map(|(k, b)| b.pos.map(|p| (k, p)))
        .collect();
    let crossed = pts
        .iter()
        .any(|(_, p)| p[0] >= hx && p[1].abs() <= r.shot_width_m);
    let fast = pts.windows(2).any(|w| {
        let ((k1, p1), (k2, p2)) = (w[0], w[1]);
        let t = (k2 - k1) as f64 * DT;
        let v = [(p2[0] - p1[0]) / t, (p2[1] - p1[1]) / t];
        let y_line = p1[1] + v[1] * (hx - p1[0]) / v[0];
        k2 - k1 <= 3
            && v[0] > 0.0
            && v[0].hypot(v[1]) >= r.shot_speed_m_s
            && y_line.abs() <= r.shot_width_m
    });
    (crossed || fast).then_some(release)
}

/// Whether `run` ends in a goal, seen by the ball (in the goal mouth, low, near the run's
/// end) and by the restart (a long stoppage, then the ball at the centre).
fn goal(m: &Match, run: &Run, sign: f64, window: usize, r: &Rules) -> (bool, bool) {
    let hx = m.info.pitch_length / 2.0;
    let from = run.start.max(run.end.saturating_sub(window));
    let goal_by_ball = ball_seen(m, from, run.end + 2 * window, sign, r)
        .iter()
        .filter_map(|b| b.pos.map(|p| (p, b.z)))
        .any(|(p, z)| p[0] >= hx && p[1].abs() <= r.goal_mouth_m && z.is_none_or(|z| z <= 3.0));
    let goal_by_restart = !run.turnover
        && run.next.is_some_and(|n| {
            let gap = f64::from(m.frames[n].frame - m.frames[run.end].frame) / FPS;
            let horizon = (n + (10.0 * FPS) as usize).min(m.frames.len() - 1);
            let first_ball = m.frames[n..=horizon].iter().find_map(Frame::ball);
            gap >= r.restart_stoppage_s
                && first_ball.is_none_or(|b| b.x.abs() <= hx - r.restart_set_piece_m)
        });
    (goal_by_ball, goal_by_restart)
}

/// Builds the sequence of possession `index`'s last pass for a task, or says why not.
pub fn sequence(
    m: &Match,
    a: &Analysis,
    index: usize,
    sizes: Sizes,
    r: &Rules,
) -> Option<Result<Sequence, Skip>> {
    let pos = &a.possessions[index];
    let lp = pos.last_pass.as_ref()?;
    Some(build(m, pos, index, lp, sizes, r))
}

/// The sequence of possession `index` from its last pass `lp` on: the agents chosen,
/// cut where it ends, leaves the view or reaches the step limit; tracks and ball cleaned.
fn build(
    m: &Match,
    pos: &Possession,
    index: usize,
    lp: &LastPass,
    sizes: Sizes,
    r: &Rules,
) -> Result<Sequence, Skip> {
    let (s, sign) = (lp.start, pos.sign);
    let pitch = Pitch::new(m.info.pitch_length, m.info.pitch_width);
    let passer = player_at(m, s, lp.passer, sign).ok_or(Skip::PasserOutOfView)?;
    player_at(m, s, lp.receiver, sign).ok_or(Skip::ReceiverOutOfView)?;
    let ball0 = ball_seen(m, s, s, sign, r)[0].pos.unwrap_or(passer);
    let agents = choose_agents(m, pos, lp, ball0, sizes)?;
    let (mut end, mut ending, target) = natural_end(m, pos, s, r);
    let mut tracks: Vec<Vec<Option<[f64; 2]>>> = agents
        .iter()
        .map(|&id| (s..=end).map(|fi| player_at(m, fi, id, sign)).collect())
        .collect();
    let valid = in_view(&tracks, end - s, r.max_gap_frames);
    if valid < end - s {
        end = s + valid;
        ending = Ending::OutOfView;
    }
    let len = end - s;
    if len < r.min_steps {
        return Err(Skip::ShortInView(r.min_steps));
    }
    for t in &mut tracks {
        t.truncate(len + 1);
        fill(t);
    }
    let tracks: Vec<Vec<[f64; 2]>> = tracks
        .into_iter()
        .map(|t| smooth(t.into_iter().map(Option::unwrap).collect(), r.smooth_frames))
        .collect();
    let seen = ball_seen(m, s, end, sign, r);
    let (ball, mut holder) = ball_track(pos, &agents, &tracks, &seen, s, r);
    let pass = last_pass_kind(m, lp, seen[0].pos.unwrap_or(passer), sign, r);
    let shot_step =
        (matches!(ending, Ending::Shot | Ending::Goal) && pos.shot.is_some()).then_some(len - 1);
    let n = agents.len();
    let mut positions = Vec::with_capacity((len + 1) * n);
    for t in 0..=len {
        positions.extend(tracks.iter().map(|tr| pitch.normalise(tr[t][0], tr[t][1])));
    }
    holder[0] = Some(0);
    Ok(Sequence {
        possession: index,
        agents,
        attackers: sizes.attackers,
        len,
        positions,
        ball: ball.iter().map(|b| pitch.normalise(b[0], b[1])).collect(),
        holder,
        pass,
        shot_step,
        ending,
        target,
    })
}

/// The passer, the receiver, then the identified teammates and opponents in view at the
/// pass, nearest to the ball (`ball0`) first (ties by id), as many as `sizes` asks.
fn choose_agents(
    m: &Match,
    pos: &Possession,
    lp: &LastPass,
    ball0: [f64; 2],
    sizes: Sizes,
) -> Result<Vec<u32>, Skip> {
    let sign = pos.sign;
    let nearest = |own: bool| -> Vec<u32> {
        let mut v: Vec<(f64, u32)> = m.frames[lp.start]
            .detections
            .iter()
            .filter_map(|d| match d.object {
                Object::Player { id, side } if (side == pos.run.side) == own => {
                    Some((dist([sign * d.x, sign * d.y], ball0), id))
                }
                _ => None,
            })
            .filter(|&(_, id)| id != lp.passer && id != lp.receiver)
            .collect();
        v.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
        v.into_iter().map(|(_, id)| id).collect()
    };
    let mates = nearest(true);
    let opponents = nearest(false);
    if mates.len() + 2 < sizes.attackers {
        return Err(Skip::FewAttackers(sizes.attackers));
    }
    if opponents.len() < sizes.defenders {
        return Err(Skip::FewDefenders(sizes.defenders));
    }
    let mut agents = vec![lp.passer, lp.receiver];
    agents.extend_from_slice(&mates[..sizes.attackers - 2]);
    agents.extend_from_slice(&opponents[..sizes.defenders]);
    Ok(agents)
}

/// Where a sequence starting at frame `s` would end without visibility limits, how, and
/// whether it is a target sequence (a goal or shot within the step limit).
fn natural_end(m: &Match, pos: &Possession, s: usize, r: &Rules) -> (usize, Ending, bool) {
    let (mut end, mut ending) = match (pos.outcome, pos.shot) {
        (Outcome::Goal, Some(rel)) => (rel + 1, Ending::Goal),
        (Outcome::Shot, Some(rel)) => (rel + 1, Ending::Shot),
        (Outcome::Goal, None) => (pos.run.end, Ending::Goal),
        (Outcome::Lost, _) => (pos.run.end, Ending::Lost),
        _ => (pos.run.end, Ending::Stoppage),
    };
    let target =
        matches!(pos.outcome, Outcome::Goal | Outcome::Shot) && pos.event() - s <= r.max_steps;
    end = end.min(m.frames.len() - 1);
    if end - s > r.max_steps {
        end = s + r.max_steps;
        ending = Ending::TimeLimit;
    }
    (end, ending, target)
}

/// The last step (of `steps`) up to which every track is in view: gaps up to `max_gap`
/// frames are interpolated later; a longer one, or one running to the end, cuts the
/// sequence at the last frame before it.
fn in_view(tracks: &[Vec<Option<[f64; 2]>>], steps: usize, max_gap: usize) -> usize {
    let mut valid = steps;
    for t in tracks {
        let mut k = 0;
        while k <= valid {
            if t[k].is_none() {
                let next = (k..t.len()).find(|&j| t[j].is_some());
                match next {
                    Some(j) if j - k <= max_gap => k = j,
                    _ => {
                        valid = valid.min(k.saturating_sub(1));
                        break;
                    }
                }
            }
            k += 1;
        }
    }
    valid
}

/// The ball's track from its cleaned detections `seen` (from frame `s`): short gaps
/// interpolated, longer ones at the holder, smoothed; with the holder (an agent index)
/// at every step.
fn ball_track(
    pos: &Possession,
    agents: &[u32],
    tracks: &[Vec<[f64; 2]>],
    seen: &[BallSeen],
    s: usize,
    r: &Rules,
) -> (Vec<[f64; 2]>, Vec<Option<usize>>) {
    let mut ball: Vec<Option<[f64; 2]>> = seen.iter().map(|b| b.pos).collect();
    interpolate_short(&mut ball, r.ball_gap_frames);
    let holder: Vec<Option<usize>> = (s..s + seen.len())
        .map(|fi| {
            pos.holder(fi)
                .and_then(|h| agents.iter().position(|&a| a == h))
        })
        .collect();
    for (t, b) in ball.iter_mut().enumerate() {
        if b.is_none() {
            *b = holder[t].map(|i| tracks[i][t]);
        }
    }
    if ball.iter().all(Option::is_none) {
        ball[0] = Some(tracks[0][0]);
    }
    fill(&mut ball);
    let ball = smooth(
        ball.into_iter().map(Option::unwrap).collect(),
        r.smooth_frames,
    );
    (ball, holder)
}

/// The last pass's kind from its flight, from the start (the ball at `from`) to the
/// reception.
fn last_pass_kind(m: &Match, lp: &LastPass, from: [f64; 2], sign: f64, r: &Rules) -> u8 {
    let s = lp.start;
    let flight = ball_seen(m, s + 1, lp.reception.max(s + 1), sign, r);
    let to = flight
        .last()
        .and_then(|b| b.pos)
        .or_else(|| player_at(m, lp.reception, lp.receiver, sign))
        .unwrap_or(from);
    super::labels::pass(
        &super::labels::Flight {
            max_z: flight.iter().filter_map(|b| b.z).reduce(f64::max),
            off_pitch: flight.iter().any(|b| b.off_pitch),
            length_m: dist(from, to),
        },
        r.high_pass_z_m,
        r.high_pass_length_m,
    )
}

/// Linear interpolation over gaps of at most `max` values.
fn interpolate_short(v: &mut [Option<[f64; 2]>], max: usize) {
    let mut last: Option<usize> = None;
    for k in 0..v.len() {
        if v[k].is_none() {
            continue;
        }
        if let Some(l) = last {
            if k - l > 1 && k - l - 1 <= max {
                let (a, b) = (v[l].unwrap(), v[k].unwrap());
                for j in l + 1..k {
                    let w = (j - l) as f64 / (k - l) as f64;
                    v[j] = Some([a[0] + w * (b[0] - a[0]), a[1] + w * (b[1] - a[1])]);
                }
            }
        }
        last = Some(k);
    }
}

/// Fills every gap: linear inside, the nearest value at the ends. No-op when empty.
fn fill(v: &mut [Option<[f64; 2]>]) {
    interpolate_short(v, usize::MAX);
    let Some(first) = v.iter().position(Option::is_some) else {
        return;
    };
    let last = v.iter().rposition(Option::is_some).unwrap_or(first);
    let (a, b) = (v[first], v[last]);
    v[..first].iter_mut().for_each(|x| *x = a);
    v[last + 1..].iter_mut().for_each(|x| *x = b);
}

/// Centred moving average of width `w` (narrower near the ends).
fn smooth(v: Vec<[f64; 2]>, w: usize) -> Vec<[f64; 2]> {
    let h = w / 2;
    if h == 0 {
        return v;
    }
    (0..v.len())
        .map(|k| {
            // Symmetric, so the first and last states stay as tracked.
            let h = h.min(k).min(v.len() - 1 - k);
            let (a, b) = (k - h, k + h);
            let n = (b + 1 - a) as f64;
            let s = v[a..=b]
                .iter()
                .fold([0.0, 0.0], |s, p| [s[0] + p[0], s[1] + p[1]]);
            [s[0] / n, s[1] / n]
        })
        .collect()
}
