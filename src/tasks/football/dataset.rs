//! Last-pass sequences of real matches as a demonstration [`Dataset`] for the 2vs2 and
//! 4vs8 tasks, with the football provenance in `DatasetMeta::env` (JSON).
//!
//! Episode layout (agents: attackers first, passer then receiver then the others, then
//! defenders; normalised pitch coordinates, attacking towards +x):
//! - `positions`, `velocities`: `(len + 1) x n_agents x 2`; velocities are central
//!   differences of the positions (one-sided at the ends), units per second;
//! - `objects`: `(len + 1) x 1 x 2`, the ball;
//! - `observations`: per agent [`OBSERVATION`];
//! - `initial`: [`INITIAL`].

use super::labels::{self, Pitch};
use super::sequences::{self, Ending, Outcome, Rules, Sequence, Sizes, DT};
use super::tracking::{Match, TrackingError};
use crate::demo::{Dataset, DatasetMeta, Episode, Split};
use crate::env::EnvSpec;
use rand::seq::SliceRandom;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::PathBuf;

/// The observation layout.
pub const OBSERVATION: &str = "own x, y, vx, vy; for every other agent in agent order: x, y, vx, vy relative to the agent; the ball: x, y, vx, vy relative to the agent; the holder as one-hot over the agents (all zero when nobody holds the ball): 5 n_agents + 4 values";
/// The initial-state layout.
pub const INITIAL: &str = "n_attackers, n_defenders, then per agent x, y, vx, vy, then the ball x, y, vx, vy, then the holder's agent index (-1: nobody)";

/// The two football tasks' formations.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum Formation {
    /// Passer and receiver against the two defenders nearest the ball.
    #[serde(rename = "2vs2")]
    TwoVsTwo,
    /// Passer, receiver and the two attackers nearest the ball against the eight
    /// nearest defenders.
    #[serde(rename = "4vs8")]
    FourVsEight,
}

impl Formation {
    /// The players it takes.
    pub fn sizes(self) -> Sizes {
        match self {
            Formation::TwoVsTwo => Sizes {
                attackers: 2,
                defenders: 2,
            },
            Formation::FourVsEight => Sizes {
                attackers: 4,
                defenders: 8,
            },
        }
    }

    /// `2vs2` or `4vs8`.
    pub fn name(self) -> &'static str {
        match self {
            Formation::TwoVsTwo => "2vs2",
            Formation::FourVsEight => "4vs8",
        }
    }
}

impl std::str::FromStr for Formation {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "2vs2" => Ok(Formation::TwoVsTwo),
            "4vs8" => Ok(Formation::FourVsEight),
            _ => Err(format!("expected 2vs2 or 4vs8, found {s:?}")),
        }
    }
}

/// Everything that determines a football dataset (hash it to cache one).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FootballDemoConfig {
    /// SkillCorner open-data match directories.
    pub matches: Vec<PathBuf>,
    /// 2vs2 or 4vs8.
    pub task: Formation,
    /// Seed of the split.
    #[serde(default)]
    pub seed: u64,
    /// Thresholds of the rules.
    #[serde(default)]
    pub rules: Rules,
}

/// Why no dataset could be made.
#[derive(Debug, thiserror::Error)]
pub enum FootballError {
    /// A match could not be read.
    #[error(transparent)]
    Tracking(#[from] TrackingError),
    /// The configuration is unusable.
    #[error("{0}")]
    Config(String),
}

/// A player of a sequence.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PlayerRecord {
    /// `trackable_object`.
    pub id: u32,
    /// Jersey number.
    pub number: Option<u32>,
    /// Name.
    pub name: String,
    /// `passer`, `receiver`, `attacker` or `defender`.
    pub role: String,
}

/// Where an episode comes from.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SequenceRecord {
    /// Match id.
    pub match_id: u64,
    /// Period.
    pub period: u8,
    /// Match clock at the start (`MM:SS.s`).
    pub clock: String,
    /// File frame number of the start (the last pass).
    pub start_frame: u32,
    /// File frame number of the last state.
    pub end_frame: u32,
    /// Attacking team's name.
    pub team: String,
    /// How the possession ended.
    pub outcome: Outcome,
    /// How the sequence ended.
    pub ending: Ending,
    /// A target-RL initial state (shot or goal within the step limit).
    pub target: bool,
    /// The pass happened across frames without any detection.
    pub across_gap: bool,
    /// The agents in episode order.
    pub players: Vec<PlayerRecord>,
}

/// A goal found in a match.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct GoalRecord {
    /// Match id.
    pub match_id: u64,
    /// Period.
    pub period: u8,
    /// Match clock at the end of the possession.
    pub clock: String,
    /// Scoring team's name.
    pub team: String,
    /// The ball was seen in the goal.
    pub by_ball: bool,
    /// Found by the restart rule.
    pub by_restart: bool,
    /// A shot was detected.
    pub shot_seen: bool,
    /// The episode built from this possession, if any.
    pub episode: Option<usize>,
}

/// Counts for one match.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct MatchRecord {
    /// SkillCorner id.
    pub id: u64,
    /// Directory read.
    pub dir: String,
    /// `home vs away, date`.
    pub name: String,
    /// Frames in the file.
    pub frames: usize,
    /// Frames with a period.
    pub in_play_frames: usize,
    /// In-play frames without any detection.
    pub in_play_frames_empty: usize,
    /// Team possessions.
    pub possessions: usize,
    /// ... ending with the other team taking over.
    pub lost: usize,
    /// ... ending in a stoppage.
    pub stoppages: usize,
    /// ... with two or more holders named by the file.
    pub file_passes: usize,
    /// ... with a last pass (holders from the file or the nearest player).
    pub last_passes: usize,
    /// Last passes across frames without detections.
    pub last_passes_across_gap: usize,
    /// Possessions ending in a shot (goals included).
    pub shots: usize,
    /// Goals found.
    pub goals: usize,
}

/// The football part of a dataset's provenance, stored as JSON in `DatasetMeta::env`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Provenance {
    /// What made it.
    pub config: FootballDemoConfig,
    /// Observation layout.
    pub observation: String,
    /// Initial-state layout.
    pub initial: String,
    /// Per match counts.
    pub matches: Vec<MatchRecord>,
    /// Last passes that gave no episode, by reason.
    pub skipped: BTreeMap<String, usize>,
    /// Goals found.
    pub goals: Vec<GoalRecord>,
    /// Per episode, where it comes from.
    pub sequences: Vec<SequenceRecord>,
}

impl Provenance {
    /// The provenance of a football dataset, `None` for other tasks.
    pub fn of(data: &Dataset) -> Option<Result<Provenance, serde_json::Error>> {
        data.meta
            .task
            .starts_with("football")
            .then(|| serde_json::from_str(&data.meta.env))
    }
}

fn clock(t: Option<f64>) -> String {
    t.map(|t| format!("{:02}:{:04.1}", (t / 60.0).floor() as u64, t % 60.0))
        .unwrap_or_default()
}

/// Makes the demonstration dataset of a configuration: same config, same bytes.
pub fn demos(cfg: &FootballDemoConfig) -> Result<Dataset, FootballError> {
    check_config(cfg)?;
    let r = &cfg.rules;
    let matches = super::matches::read_matches(&cfg.matches)?;
    let sizes = cfg.task.sizes();
    let n = sizes.attackers + sizes.defenders;
    let spec = EnvSpec {
        n_agents: n,
        n_actions: labels::N_ACTIONS,
        obs_dim: 5 * n + 4,
        pos_dim: 2,
        n_objects: 1,
        state_dim: 5 * n + 4,
        max_steps: r.max_steps,
    };
    let mut episodes = Vec::new();
    let mut records = Vec::new();
    let mut skipped = BTreeMap::new();
    let mut goals = Vec::new();
    let mut match_records = Vec::new();
    for m in &matches {
        let a = sequences::analyse(m, r);
        match_records.push(match_record(m, &a));
        for (i, pos) in a.possessions.iter().enumerate() {
            let built = sequences::sequence(m, &a, i, sizes, r);
            let episode = match built {
                Some(Ok(seq)) => {
                    records.push(sequence_record(m, pos, &seq));
                    episodes.push(episode(&seq, m, r));
                    Some(episodes.len() - 1)
                }
                Some(Err(skip)) => {
                    *skipped.entry(skip.to_string()).or_insert(0) += 1;
                    None
                }
                None => None,
            };
            if pos.outcome == Outcome::Goal {
                goals.push(goal_record(m, pos, episode));
            }
        }
    }
    let split = split(&records, cfg.seed);
    let prov = Provenance {
        config: cfg.clone(),
        observation: OBSERVATION.into(),
        initial: INITIAL.into(),
        matches: match_records,
        skipped,
        goals,
        sequences: records,
    };
    Ok(Dataset {
        meta: DatasetMeta {
            task: format!("football_{}", cfg.task.name()),
            spec,
            env: serde_json::to_string(&prov).expect("provenance encodes"),
            expert: "real players (SkillCorner broadcast tracking)".into(),
            seed: cfg.seed,
            dqaas_version: env!("CARGO_PKG_VERSION").into(),
        },
        episodes,
        split,
    })
}

/// A configuration `demos` can build from: a match, and `0 < min_steps <= max_steps`.
fn check_config(cfg: &FootballDemoConfig) -> Result<(), FootballError> {
    if cfg.matches.is_empty() {
        return Err(FootballError::Config("no match directory given".into()));
    }
    let r = &cfg.rules;
    if r.max_steps == 0 || r.min_steps == 0 || r.min_steps > r.max_steps {
        return Err(FootballError::Config(format!(
            "rules: need 0 < min_steps <= max_steps, found {} and {}",
            r.min_steps, r.max_steps
        )));
    }
    Ok(())
}

/// The provenance record of a goal scored in possession `pos` of match `m`, with the
/// episode it became (if any).
fn goal_record(m: &Match, pos: &sequences::Possession, episode: Option<usize>) -> GoalRecord {
    GoalRecord {
        match_id: m.info.id,
        period: pos.run.period,
        clock: clock(m.frames[pos.run.end].time),
        team: m.info.team(pos.run.side).to_string(),
        by_ball: pos.goal_by_ball,
        by_restart: pos.goal_by_restart,
        shot_seen: pos.shot.is_some(),
        episode,
    }
}

/// Target sequences (shot or goal) are split into target-train and target-test initial
/// states (the paper's 16 : 5), the rest 80/10/10 for pre-training; both shuffled with
/// the seed.
pub fn split(records: &[SequenceRecord], seed: u64) -> Split {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let (mut target, mut pre): (Vec<usize>, Vec<usize>) =
        (0..records.len()).partition(|&i| records[i].target);
    pre.shuffle(&mut rng);
    target.shuffle(&mut rng);
    let (nv, nt) = (pre.len() / 10, pre.len() / 10);
    let test = pre.split_off(pre.len() - nt);
    let valid = pre.split_off(pre.len() - nv);
    let n_test = if target.len() >= 2 {
        ((target.len() as f64 * 5.0 / 21.0).round() as usize).max(1)
    } else {
        0
    };
    let target_test = target.split_off(target.len() - n_test);
    Split {
        pretrain_train: pre,
        pretrain_valid: valid,
        pretrain_test: test,
        target_train: target,
        target_test,
    }
}

fn match_record(m: &Match, a: &sequences::Analysis) -> MatchRecord {
    let p = &a.possessions;
    let count = |f: &dyn Fn(&sequences::Possession) -> bool| p.iter().filter(|x| f(x)).count();
    let in_play = m.frames.iter().filter(|f| f.period.is_some());
    MatchRecord {
        id: m.info.id,
        dir: m.dir.display().to_string(),
        name: format!(
            "{} vs {}, {}",
            m.info.home_team, m.info.away_team, m.info.date
        ),
        frames: m.frames.len(),
        in_play_frames: in_play.clone().count(),
        in_play_frames_empty: in_play.filter(|f| f.detections.is_empty()).count(),
        possessions: p.len(),
        lost: count(&|x| x.run.turnover),
        stoppages: count(&|x| !x.run.turnover),
        file_passes: count(&|x| x.file_pass),
        last_passes: count(&|x| x.last_pass.is_some()),
        last_passes_across_gap: count(&|x| x.last_pass.as_ref().is_some_and(|l| l.across_gap)),
        shots: count(&|x| x.shot.is_some() || x.outcome == Outcome::Goal),
        goals: count(&|x| x.outcome == Outcome::Goal),
    }
}

fn sequence_record(m: &Match, pos: &sequences::Possession, seq: &Sequence) -> SequenceRecord {
    let lp = pos.last_pass.as_ref().expect("a sequence has a last pass");
    let players = seq
        .agents
        .iter()
        .enumerate()
        .map(|(i, &id)| {
            let p = m.info.player(id);
            PlayerRecord {
                id,
                number: p.and_then(|p| p.number),
                name: p.map(|p| p.name.clone()).unwrap_or_default(),
                role: match i {
                    0 => "passer",
                    1 => "receiver",
                    i if i < seq.attackers => "attacker",
                    _ => "defender",
                }
                .into(),
            }
        })
        .collect();
    SequenceRecord {
        match_id: m.info.id,
        period: pos.run.period,
        clock: clock(m.frames[lp.start].time),
        start_frame: m.frames[lp.start].frame,
        end_frame: m.frames[lp.start + seq.len].frame,
        team: m.info.team(pos.run.side).to_string(),
        outcome: pos.outcome,
        ending: seq.ending,
        target: seq.target,
        across_gap: lp.across_gap,
        players,
    }
}

/// Central differences (one-sided at the ends) of per-state rows of points.
fn velocities(p: &[[f64; 2]], rows: usize, width: usize) -> Vec<[f64; 2]> {
    let mut v = Vec::with_capacity(p.len());
    for t in 0..rows {
        let (a, b) = (t.saturating_sub(1), (t + 1).min(rows - 1));
        let span = (b - a) as f64 * DT;
        for i in 0..width {
            let (pa, pb) = (p[a * width + i], p[b * width + i]);
            v.push([(pb[0] - pa[0]) / span, (pb[1] - pa[1]) / span]);
        }
    }
    v
}

/// Every agent's action label at every step: the first step's pass by the passer, the
/// shot by the receiver at its step, else each move's direction.
fn action_labels(seq: &Sequence, pitch: &Pitch, r: &Rules) -> Vec<u8> {
    let (n, na) = (seq.agents.len(), seq.attackers);
    let mut actions = Vec::with_capacity(seq.len * n);
    for t in 0..seq.len {
        for i in 0..n {
            let a = if t == 0 && i == 0 {
                seq.pass
            } else if i == 1 && seq.shot_step == Some(t) {
                labels::SHOT
            } else {
                let (p, q) = (seq.positions[t * n + i], seq.positions[(t + 1) * n + i]);
                labels::movement(p, q, labels::goal_of(i < na), pitch, DT, r.idle_speed_m_s)
            };
            actions.push(a);
        }
    }
    actions
}

/// The rewards, all at the last step: +1 to the attackers for a shot, +-10 for a goal,
/// -+1 for a lost ball.
fn rewards(seq: &Sequence) -> Vec<f32> {
    let (n, na) = (seq.agents.len(), seq.attackers);
    let mut rewards = vec![0.0f32; seq.len * n];
    let last = &mut rewards[(seq.len - 1) * n..];
    let mut give = |att: f32, def: f32| {
        for (i, x) in last.iter_mut().enumerate() {
            *x += if i < na { att } else { def };
        }
    };
    if seq.shot_step.is_some() {
        give(1.0, 0.0);
    }
    match seq.ending {
        Ending::Goal => give(10.0, -10.0),
        Ending::Lost => give(-1.0, 1.0),
        _ => {}
    }
    rewards
}

/// Every agent's observation at every state: its position and velocity, the others' and
/// the ball's relative to it, and the one-hot holder.
fn observations(seq: &Sequence, vel: &[[f64; 2]], bvel: &[[f64; 2]]) -> Vec<f32> {
    let (n, rows) = (seq.agents.len(), seq.len + 1);
    let obs_dim = 5 * n + 4;
    let mut observations = Vec::with_capacity(rows * n * obs_dim);
    for t in 0..rows {
        let p = &seq.positions[t * n..(t + 1) * n];
        let v = &vel[t * n..(t + 1) * n];
        let (b, bv) = (seq.ball[t], bvel[t]);
        for i in 0..n {
            let rel = |q: [f64; 2], w: [f64; 2]| {
                [
                    q[0] - p[i][0],
                    q[1] - p[i][1],
                    w[0] - v[i][0],
                    w[1] - v[i][1],
                ]
            };
            let mut o: Vec<f64> = vec![p[i][0], p[i][1], v[i][0], v[i][1]];
            for j in (0..n).filter(|&j| j != i) {
                o.extend(rel(p[j], v[j]));
            }
            o.extend(rel(b, bv));
            o.extend((0..n).map(|j| if seq.holder[t] == Some(j) { 1.0 } else { 0.0 }));
            observations.extend(o.iter().map(|&x| x as f32));
        }
    }
    observations
}

/// The episode of a sequence: labels, rewards, observations, initial state.
fn episode(seq: &Sequence, m: &Match, r: &Rules) -> Episode {
    let n = seq.agents.len();
    let na = seq.attackers;
    let rows = seq.len + 1;
    let pitch = Pitch::new(m.info.pitch_length, m.info.pitch_width);
    let vel = velocities(&seq.positions, rows, n);
    let bvel = velocities(&seq.ball, rows, 1);
    let actions = action_labels(seq, &pitch, r);
    let rewards = rewards(seq);
    let observations = observations(seq, &vel, &bvel);
    let mut initial = vec![na as f64, (n - na) as f64];
    for i in 0..n {
        initial.extend([
            seq.positions[i][0],
            seq.positions[i][1],
            vel[i][0],
            vel[i][1],
        ]);
    }
    initial.extend([seq.ball[0][0], seq.ball[0][1], bvel[0][0], bvel[0][1]]);
    initial.push(seq.holder[0].map_or(-1.0, |h| h as f64));
    let flat = |v: &[[f64; 2]]| v.iter().flat_map(|p| [p[0] as f32, p[1] as f32]).collect();
    // Ball actions are open to the holder only, as in the environment.
    let masks = (0..rows)
        .flat_map(|t| {
            (0..n).flat_map(move |i| {
                (0..labels::N_ACTIONS)
                    .map(move |a| a <= usize::from(labels::IDLE) || seq.holder[t] == Some(i))
            })
        })
        .collect();
    Episode {
        initial,
        len: seq.len,
        positions: flat(&seq.positions),
        velocities: flat(&vel),
        objects: flat(&seq.ball),
        masks,
        observations,
        actions,
        rewards,
        terminal: seq.ending.terminal(),
    }
}

/// What `dqaas demos info` prints for a football dataset.
pub fn describe(data: &Dataset) -> Result<String, String> {
    use std::fmt::Write;
    let prov = match Provenance::of(data) {
        Some(Ok(p)) => p,
        Some(Err(e)) => return Err(format!("football provenance (meta.env) unreadable: {e}")),
        None => return Err(format!("task {} is not a football task", data.meta.task)),
    };
    let mut s = String::new();
    for m in &prov.matches {
        let _ = writeln!(
            s,
            "match {} ({}; {}): {} frames, {} in play ({} without detections); {} possessions ({} lost, {} stoppages), {} with 2+ holders named by the file, {} last passes ({} across frames without detections), {} shots, {} goals",
            m.id, m.name, m.dir, m.frames, m.in_play_frames, m.in_play_frames_empty, m.possessions, m.lost, m.stoppages, m.file_passes, m.last_passes, m.last_passes_across_gap, m.shots, m.goals
        );
    }
    s.push_str(&split_line(data));
    let mut endings: BTreeMap<String, usize> = BTreeMap::new();
    for r in &prov.sequences {
        let name = serde_json::to_value(r.ending)
            .ok()
            .and_then(|v| v.as_str().map(str::to_string));
        *endings.entry(name.unwrap_or_default()).or_insert(0) += 1;
    }
    let _ = writeln!(s, "endings: {}", join(&endings));
    let _ = writeln!(
        s,
        "skipped last passes: {}",
        if prov.skipped.is_empty() {
            "none".into()
        } else {
            join(&prov.skipped)
        }
    );
    s.push_str(&action_frequencies(data, &prov));
    s.push_str(&goals(&prov));
    Ok(s)
}

/// The split's sequence counts and lengths, a line.
fn split_line(data: &Dataset) -> String {
    use std::fmt::Write;
    let mut s = String::new();
    let sp = &data.split;
    let lens = |idx: &[usize]| -> String {
        if idx.is_empty() {
            return "-".into();
        }
        let l: Vec<usize> = idx.iter().map(|&i| data.episodes[i].len).collect();
        let mean = l.iter().sum::<usize>() as f64 / l.len() as f64;
        format!(
            "mean {mean:.1}, min {}, max {}",
            l.iter().min().unwrap(),
            l.iter().max().unwrap()
        )
    };
    let pre: Vec<usize> = [&sp.pretrain_train, &sp.pretrain_valid, &sp.pretrain_test]
        .iter()
        .flat_map(|v| v.iter().copied())
        .collect();
    let tgt: Vec<usize> = sp
        .target_train
        .iter()
        .chain(&sp.target_test)
        .copied()
        .collect();
    let _ = writeln!(
        s,
        "sequences: {} pre-training ({} train / {} valid / {} test; lengths {}), {} target ({} train / {} test initial states; lengths {})",
        pre.len(), sp.pretrain_train.len(), sp.pretrain_valid.len(), sp.pretrain_test.len(), lens(&pre),
        tgt.len(), sp.target_train.len(), sp.target_test.len(), lens(&tgt)
    );
    s
}

/// Each role's action frequencies (passer, receiver, other attackers, defenders), a line
/// each, and the actions' names.
fn action_frequencies(data: &Dataset, prov: &Provenance) -> String {
    use std::fmt::Write;
    let mut s = String::new();
    let spec = data.meta.spec;
    let na = prov.config.task.sizes().attackers;
    // Agent index ranges of the roles: passer, receiver, other attackers, defenders.
    let roles = [
        ("passer", 0..1),
        ("receiver", 1..2),
        ("other attackers", 2..na),
        ("defenders", na..spec.n_agents),
    ];
    let _ = writeln!(s, "action frequencies per role (% of steps):");
    for (name, is) in &roles {
        let mut counts = [0usize; labels::N_ACTIONS];
        for e in &data.episodes {
            for (k, &a) in e.actions.iter().enumerate() {
                if is.contains(&(k % spec.n_agents)) {
                    counts[usize::from(a).min(labels::N_ACTIONS - 1)] += 1;
                }
            }
        }
        let total: usize = counts.iter().sum();
        if total == 0 {
            continue;
        }
        let row: Vec<String> = counts
            .iter()
            .enumerate()
            .map(|(a, &c)| format!("{a}:{:.1}", 100.0 * c as f64 / total as f64))
            .collect();
        let _ = writeln!(s, "  {name:<16} {}", row.join(" "));
    }
    let _ = writeln!(
        s,
        "  (actions: {})",
        labels::NAMES
            .iter()
            .enumerate()
            .map(|(i, n)| format!("{i} {n}"))
            .collect::<Vec<_>>()
            .join(", ")
    );
    s
}

/// The goals found, a line each, with the episode each became.
fn goals(prov: &Provenance) -> String {
    use std::fmt::Write;
    let mut s = String::new();
    let _ = writeln!(s, "goals found: {}", prov.goals.len());
    for g in &prov.goals {
        let how = match (g.by_ball, g.by_restart) {
            (true, true) => "ball in the goal and restart",
            (true, false) => "ball in the goal",
            _ => "restart after a long stoppage",
        };
        let ep = match g.episode {
            Some(e) => format!(
                "episode {e} ({})",
                if prov.sequences[e].target {
                    "target"
                } else {
                    "not target"
                }
            ),
            None => "no episode".into(),
        };
        let _ = writeln!(
            s,
            "  match {} period {} {} {}: {how}{}; {ep}",
            g.match_id,
            g.period,
            g.clock,
            g.team,
            if g.shot_seen { ", shot seen" } else { "" }
        );
    }
    s
}

fn join(m: &BTreeMap<String, usize>) -> String {
    m.iter()
        .map(|(k, v)| format!("{k} {v}"))
        .collect::<Vec<_>>()
        .join(", ")
}
