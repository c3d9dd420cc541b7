//! Workloads timed by `dqaas bench` and by the criterion benches in `benches/`, so both
//! measure exactly the same code.

pub mod anchor;
pub mod cds_profile;
pub mod machine;
pub mod profile;

use crate::dtw::{align, Alignment, Series, Window};
use crate::tasks::chase::env::{
    sample_initial, ChaseBatch, ChaseConfig, N_ACTIONS, N_AGENTS, OBS_DIM,
};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::time::Instant;

/// Chase 2vs1 in the target environment with random actions: each step moves every
/// running episode, writes rewards and all 54 observation values, and restarts ended
/// episodes from a fresh random initial state (as the numpy anchor does).
pub struct EnvWorkload {
    batch: ChaseBatch,
    actions: Vec<usize>,
    rewards: Vec<f32>,
    obs: Vec<f32>,
    rng: ChaCha8Rng,
    cursor: usize,
}

impl EnvWorkload {
    /// `episodes` parallel episodes and a pre-drawn table of random actions.
    pub fn new(episodes: usize) -> Self {
        let cfg = ChaseConfig::with_ratio(1.1);
        let mut rng = ChaCha8Rng::seed_from_u64(0);
        let inits: Vec<Vec<f64>> = (0..episodes)
            .map(|_| sample_initial(&cfg, &mut rng))
            .collect();
        let actions = (0..N_AGENTS * episodes * 64)
            .map(|_| rng.random_range(0..N_ACTIONS))
            .collect();
        Self {
            batch: ChaseBatch::new(cfg, &inits),
            actions,
            rewards: vec![0.0; N_AGENTS * episodes],
            obs: vec![0.0; N_AGENTS * OBS_DIM * episodes],
            rng,
            cursor: 0,
        }
    }

    /// Steps every episode once; returns the number of environment steps taken.
    pub fn step(&mut self) -> usize {
        let width = N_AGENTS * self.batch.states.len();
        let start = self.cursor * width;
        self.cursor = (self.cursor + 1) % (self.actions.len() / width);
        self.batch
            .step(&self.actions[start..start + width], &mut self.rewards);
        self.batch.observe(&mut self.obs);
        let cfg = self.batch.cfg;
        for s in &mut self.batch.states {
            if s.done {
                *s = crate::tasks::chase::env::ChaseState::at_rest(&sample_initial(
                    &cfg,
                    &mut self.rng,
                ));
            }
        }
        self.batch.states.len()
    }

    /// The observations written by the last step (keeps the work observable).
    pub fn observations(&self) -> &[f32] {
        &self.obs
    }
}

/// Two random trajectories of `n` and `m` steps in `d` dimensions, aligned as the
/// adaptive learners do (full matrix sweep, per-row argmin, distance).
pub struct DtwWorkload {
    a: Vec<f64>,
    b: Vec<f64>,
    d: usize,
}

impl DtwWorkload {
    /// Seeded random walks, like trajectories of `d / 2` agents in the plane.
    pub fn new(n: usize, m: usize, d: usize) -> Self {
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let mut walk = |len: usize| {
            let mut cur = vec![0.0f64; d];
            let mut out = Vec::with_capacity(len * d);
            for _ in 0..len {
                for c in cur.iter_mut() {
                    *c += rng.random_range(-0.05..0.05);
                }
                out.extend_from_slice(&cur);
            }
            out
        };
        let (a, b) = (walk(n), walk(m));
        Self { a, b, d }
    }

    /// One alignment.
    pub fn run(&self) -> Alignment {
        align(
            Series::new(&self.a, self.d),
            Series::new(&self.b, self.d),
            Window::Full,
        )
    }
}

/// Environment steps per second on this thread, measured for about `seconds`.
pub fn env_steps_per_s(seconds: f64) -> f64 {
    let mut w = EnvWorkload::new(256);
    for _ in 0..100 {
        w.step();
    }
    let t = Instant::now();
    let mut steps = 0usize;
    while t.elapsed().as_secs_f64() < seconds {
        for _ in 0..100 {
            steps += w.step();
        }
    }
    std::hint::black_box(w.observations());
    steps as f64 / t.elapsed().as_secs_f64()
}

/// Microseconds per 150 x 150 x 6 alignment, measured for about `seconds`.
pub fn dtw_us_per_call(n: usize, m: usize, d: usize, seconds: f64) -> f64 {
    let w = DtwWorkload::new(n, m, d);
    std::hint::black_box(w.run());
    let t = Instant::now();
    let mut calls = 0usize;
    while t.elapsed().as_secs_f64() < seconds {
        for _ in 0..20 {
            std::hint::black_box(w.run());
        }
        calls += 20;
    }
    t.elapsed().as_secs_f64() * 1e6 / calls as f64
}

/// One update of two chase predators (input 18 observations + 13 one-hot last action) on
/// a random batch of `n` transitions, with the anchor's losses (Double-DQN TD +
/// cross-entropy action supervision, gradient clipping).
pub struct UpdateWorkload {
    learner: crate::learn::dq::learner::Learner,
    batch: crate::learn::replay::Batch,
    method: crate::learn::dq::method::Method,
    net: crate::learn::dq::qnet::QNetConfig,
    actions: usize,
}

impl UpdateWorkload {
    /// Random inputs, actions, rewards and expert actions for `n` transitions of the two
    /// chase predators: episodes of 150 steps (`n / 150` of them), or one episode of `n`
    /// steps when `n < 150`.
    pub fn new(n: usize) -> Self {
        Self::with_shapes(2, OBS_DIM, N_ACTIONS, n, 150)
    }

    /// The same for `k` agents with `obs_dim` observations and `a` actions, in episodes of
    /// `episode_len` steps (football 4vs8: 4 agents, 64, 12, 8 x 85).
    pub fn with_shapes(k: usize, obs_dim: usize, a: usize, n: usize, episode_len: usize) -> Self {
        use crate::learn::dq::method::{DqMethodName, LossWeights, Method};
        use crate::learn::dq::qnet::QNetConfig;
        let d = obs_dim + a;
        let mut rng = ChaCha8Rng::seed_from_u64(2);
        let net = QNetConfig::default();
        let learner = crate::learn::dq::learner::Learner::new(&net, k, d, a, 1e-4, &mut rng);
        // `n` transitions laid out as in an episode batch of `episode_len`-step episodes.
        let len = n.min(episode_len);
        let episodes = n / len;
        let mut batch = crate::learn::replay::Batch::with_capacity(k, n + episodes, d);
        for _ in 0..episodes {
            let ep = crate::learn::replay::StoredEpisode {
                len,
                inputs: (0..(len + 1) * k * d)
                    .map(|_| rng.random_range(-1.0..1.0))
                    .collect(),
                actions: (0..len * k).map(|_| rng.random_range(0..a) as u8).collect(),
                rewards: (0..len * k).map(|_| rng.random_range(-1.0..1.0)).collect(),
                targets: (0..len * k).map(|_| rng.random_range(0..a) as u8).collect(),
                terminal: true,
                demo: false,
                masks: Vec::new(),
            };
            for t in 0..len {
                batch.push_row(&ep, t, 1.0);
            }
            batch.push_row(&ep, len, 0.0);
        }
        let mut method = Method::new(DqMethodName::Dqas, LossWeights::default());
        method.l2 = false;
        Self {
            learner,
            batch,
            method,
            net,
            actions: a,
        }
    }

    /// One update of every agent.
    pub fn run(&mut self) {
        self.learner
            .update(&self.batch, &self.method, 0.9)
            .expect("finite losses");
    }
}

/// Milliseconds per update of two agents on `n` transitions, measured for about `seconds`.
pub fn update_ms(n: usize, seconds: f64) -> f64 {
    time_update(UpdateWorkload::new(n), seconds)
}

/// Milliseconds per update of the 4 football 4vs8 attackers on 8 episodes of 85 steps.
pub fn update_4vs8_ms(seconds: f64) -> f64 {
    time_update(UpdateWorkload::with_shapes(4, 64, 12, 8 * 85, 85), seconds)
}

/// NFootball steps per second on one thread: 64 episodes of `n_attackers` against
/// `n_defenders` with random actions, every player's observation written each step (as
/// training reads them), ended episodes restarted from a drawn initial state.
pub fn football_env_steps_per_s(n_attackers: usize, n_defenders: usize, seconds: f64) -> f64 {
    use crate::env::MultiAgentEnv;
    use crate::tasks::football::env::{Football, FootballConfig};
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let proto = Football::new(FootballConfig::default(), n_attackers, n_defenders);
    let spec = proto.spec();
    let n = spec.n_agents;
    let mut envs: Vec<Football> = (0..64)
        .map(|_| {
            let mut e = proto.clone();
            let init = e.sample_initial(&mut rng);
            e.reset(&init);
            e
        })
        .collect();
    let actions: Vec<usize> = (0..n * 4096)
        .map(|_| rng.random_range(0..spec.n_actions))
        .collect();
    let (mut rewards, mut obs) = (vec![0.0f32; n], vec![0.0f32; spec.obs_dim]);
    let (t, mut steps, mut cursor) = (Instant::now(), 0usize, 0usize);
    while t.elapsed().as_secs_f64() < seconds {
        for _ in 0..100 {
            for e in &mut envs {
                cursor = (cursor + n) % actions.len();
                let status = e.step(&actions[cursor..cursor + n], &mut rewards);
                for i in 0..n {
                    e.observe(i, &mut obs);
                }
                std::hint::black_box(&obs);
                if status.is_done() {
                    let init = e.sample_initial(&mut rng);
                    e.reset(&init);
                }
                steps += 1;
            }
        }
    }
    steps as f64 / t.elapsed().as_secs_f64()
}

/// The costs of one football team size: an NFootball step with every player observed, the
/// attackers' greedy Q-values for 8 parallel episodes (one acting step of training), and
/// one DQN-family update of the attackers on 8 episodes of `episode_len` steps.
#[derive(Clone, Debug, serde::Serialize)]
pub struct ScalingRow {
    /// Attackers (the learners).
    pub attackers: usize,
    /// Defenders.
    pub defenders: usize,
    /// Episode length of the update's batch.
    pub episode_len: usize,
    /// Microseconds per environment step.
    pub env_us: f64,
    /// Microseconds per acting step.
    pub acting_us: f64,
    /// Milliseconds per update.
    pub update_ms: f64,
}

/// [`ScalingRow`] of `attackers` against `defenders`, each figure measured for about
/// `seconds`.
pub fn team_scaling(
    attackers: usize,
    defenders: usize,
    episode_len: usize,
    seconds: f64,
) -> ScalingRow {
    use crate::env::MultiAgentEnv;
    use crate::tasks::football::env::{Football, FootballConfig};
    let spec = Football::new(FootballConfig::default(), attackers, defenders).spec();
    let env_us = 1e6 / football_env_steps_per_s(attackers, defenders, seconds);
    let d = spec.obs_dim + spec.n_actions;
    let update = UpdateWorkload::with_shapes(
        attackers,
        spec.obs_dim,
        spec.n_actions,
        8 * episode_len,
        episode_len,
    );
    let net = update.learner.networks().clone();
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let inputs: Vec<f32> = (0..attackers * 8 * d)
        .map(|_| rng.random_range(-1.0..1.0))
        .collect();
    let acting_us = 1e3
        * time_ms(seconds, || {
            std::hint::black_box(net.q_values(&inputs));
        });
    ScalingRow {
        attackers,
        defenders,
        episode_len,
        env_us,
        acting_us,
        update_ms: time_update(update, seconds),
    }
}

/// The least-squares slope of `ln y` against `ln x`: the exponent of a power law.
pub fn power_law_exponent(points: &[(f64, f64)]) -> f64 {
    let logs: Vec<(f64, f64)> = points.iter().map(|&(x, y)| (x.ln(), y.ln())).collect();
    let n = logs.len() as f64;
    let (mx, my) = (
        logs.iter().map(|p| p.0).sum::<f64>() / n,
        logs.iter().map(|p| p.1).sum::<f64>() / n,
    );
    let sxy: f64 = logs.iter().map(|p| (p.0 - mx) * (p.1 - my)).sum();
    let sxx: f64 = logs.iter().map(|p| (p.0 - mx).powi(2)).sum();
    sxy / sxx
}

/// Milliseconds per update of `w`, measured for about `seconds`.
fn time_update(mut w: UpdateWorkload, seconds: f64) -> f64 {
    time_ms(seconds, || w.run())
}

/// Milliseconds per call of `f`, after three warm-up calls, over about `seconds` (at least
/// three calls).
fn time_ms(seconds: f64, mut f: impl FnMut()) -> f64 {
    for _ in 0..3 {
        f();
    }
    let t = Instant::now();
    let mut calls = 0usize;
    while t.elapsed().as_secs_f64() < seconds || calls < 3 {
        f();
        calls += 1;
    }
    t.elapsed().as_secs_f64() * 1e3 / calls as f64
}

/// Wall seconds of two copies of the quick chase job (at [`PARALLEL_STEPS`] target steps)
/// run one after the other, then side by side on two threads (as `dqaas run --jobs 2`
/// does), the best of [`PARALLEL_ROUNDS`] rounds each: a job lasts a few seconds, long
/// enough that start-up (demonstrations, first allocations) does not weigh, short enough
/// that one round is not at the mercy of the other tenants of a shared machine. Returns
/// `(serial, parallel)`.
pub fn parallel_jobs() -> anyhow::Result<(f64, f64)> {
    use crate::runner::job::{run_job, JobConfig, JobPaths};
    use crate::spec::load::load;
    let dir = tempfile::tempdir()?;
    let sets = [
        format!("train.target_steps={PARALLEL_STEPS}"),
        "train.curve_every=0".to_string(),
    ];
    let loaded = load(None, &sets).map_err(|e| anyhow::anyhow!("{e}"))?;
    let jobs: Vec<JobConfig> =
        crate::runner::expand(&loaded).map_err(|e| anyhow::anyhow!("{e}"))?;
    let pick = [jobs[0].clone(), jobs[1].clone()];
    let paths = |k: usize| JobPaths {
        demo_cache: dir.path().join("demos"),
        checkpoints: dir.path().join(format!("ckpt-{k}")),
        pretrained: None,
    };
    // Generate the shared demonstrations before timing.
    crate::runner::job::demonstrations(&pick[0].settings, &paths(0).demo_cache, &mut |_| {})?;
    // Every run writes its checkpoints to a directory of its own.
    let mut runs = 0;
    let fresh = |runs: &mut usize| {
        *runs += 1;
        paths(*runs)
    };
    Ok(best_of_rounds(
        &mut runs,
        |runs| {
            for j in &pick {
                run_job(j, &fresh(runs), &mut |_| {});
            }
        },
        |runs| {
            let p = [fresh(runs), fresh(runs)];
            std::thread::scope(|s| {
                for (j, p) in pick.iter().zip(&p) {
                    s.spawn(move || run_job(j, p, &mut |_| {}));
                }
            });
        },
    ))
}

/// The best wall seconds of `serial` and of `parallel` (both given `state`) over
/// [`PARALLEL_ROUNDS`] rounds, each round running one, then the other.
fn best_of_rounds<T>(
    state: &mut T,
    mut serial: impl FnMut(&mut T),
    mut parallel: impl FnMut(&mut T),
) -> (f64, f64) {
    let (mut one, mut two) = (f64::INFINITY, f64::INFINITY);
    for _ in 0..PARALLEL_ROUNDS {
        let t = Instant::now();
        serial(state);
        one = one.min(t.elapsed().as_secs_f64());
        let t = Instant::now();
        parallel(state);
        two = two.min(t.elapsed().as_secs_f64());
    }
    (one, two)
}

/// Target steps of each of [`parallel_jobs`]' jobs.
pub const PARALLEL_STEPS: usize = 100_000;

/// Rounds of [`parallel_jobs`] and [`streaming_speedup`].
pub const PARALLEL_ROUNDS: usize = 5;

/// The machine's own two-thread speed-up on a loop that streams through a buffer of
/// `mib` MiB (1: cache-resident, as a job's networks and batches are; 64: memory, as a
/// replay buffer is): the loop on one thread twice, then on two threads at once, the
/// best of [`PARALLEL_ROUNDS`] rounds each. It bounds what two jobs can reach when the
/// cores share more than their names say (a virtual machine's cores, a shared cache or
/// memory bus).
pub fn streaming_speedup(mib: usize) -> f64 {
    let passes = 600 / mib.max(1) + 1;
    let stream = |x: &mut Vec<f32>| {
        for _ in 0..passes {
            for v in x.iter_mut() {
                *v = *v * 0.5 + 1.0;
            }
            std::hint::black_box(&mut *x);
        }
    };
    // The buffers are allocated and touched before any timing.
    let mut buffers = [vec![1.0f32; mib << 18], vec![1.0f32; mib << 18]];
    let (one, two) = best_of_rounds(
        &mut buffers,
        |b| b.iter_mut().for_each(stream),
        |b| {
            std::thread::scope(|s| {
                for x in b.iter_mut() {
                    s.spawn(move || stream(x));
                }
            });
        },
    );
    one / two
}

/// Reads a SkillCorner match and exports its frames as CSV (to nowhere), on the calling
/// thread: seconds for the read and for the export.
pub fn football_read_export(dir: &std::path::Path) -> anyhow::Result<(f64, f64, u64)> {
    let t = Instant::now();
    let m = crate::tasks::football::matches::read_match(dir)?;
    let read = t.elapsed().as_secs_f64();
    let t = Instant::now();
    let rows = crate::tasks::football::frames::write_csv(&m, std::io::sink())?;
    Ok((read, t.elapsed().as_secs_f64(), rows))
}

/// The shapes of a CDS update: the football 4vs8 task (4 agents, obs and state 64) or
/// 2vs2 (2 agents, obs and state 24), 12 actions, 8 episodes of 86 transitions, as the
/// PyTorch anchor (`ref_cds_update.py`) times them.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum CdsShapes {
    /// 4 agents, obs 64, state 64.
    Football4v8,
    /// 2 agents, obs 24, state 24.
    Football2v2,
}

impl CdsShapes {
    /// Both, in the order the anchor reports them.
    pub const ALL: [Self; 2] = [Self::Football4v8, Self::Football2v2];

    /// The anchor's name of the preset (`4v8`, `2v2`).
    pub fn name(self) -> &'static str {
        match self {
            Self::Football4v8 => "4v8",
            Self::Football2v2 => "2v2",
        }
    }

    /// `(agents, obs_dim, state_dim)`.
    pub fn dims(self) -> (usize, usize, usize) {
        match self {
            Self::Football4v8 => (4, 64, 64),
            Self::Football2v2 => (2, 24, 24),
        }
    }
}

/// One CDS update (plain CDS: online and target unrolls, intrinsic reward, QMIX, TD + head
/// loss, backward, clip, RMSprop) on a random batch of 8 episodes of 86 transitions, and
/// the predictors' training on the same batch.
pub struct CdsUpdateWorkload {
    learner: crate::learn::cds::learner::CdsLearner,
    batch: crate::learn::cds::batch::EpisodeBatch,
}

impl CdsUpdateWorkload {
    /// Random episodes of `shapes` (inputs with one-hot previous actions, states, sparse
    /// rewards, terminal at the last step).
    pub fn new(shapes: CdsShapes) -> Self {
        use crate::learn::cds::{batch::EpisodeBatch, config::CdsConfig, learner::CdsLearner};
        use crate::learn::replay::StoredEpisode;
        let ((k, od, sd), a, len) = (shapes.dims(), 12, 86);
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        // One predictor pass per training call: `train_predictors` then times the 11
        // minibatches of 256 of one epoch (25 in the code's full call).
        let cfg = CdsConfig {
            predictor_epochs: 1,
            ..CdsConfig::default()
        };
        let learner = CdsLearner::new(&cfg, k, od, sd, a, &mut rng);
        let eps: Vec<(StoredEpisode, Vec<f32>)> = (0..cfg.batch_episodes)
            .map(|_| {
                let actions: Vec<u8> = (0..len * k).map(|_| rng.random_range(0..a) as u8).collect();
                let mut inputs = Vec::with_capacity((len + 1) * k * (od + a));
                for t in 0..=len {
                    for ag in 0..k {
                        inputs.extend((0..od).map(|_| rng.random_range(-1.0f32..1.0)));
                        let start = inputs.len();
                        inputs.resize(start + a, 0.0);
                        if t > 0 {
                            inputs[start + actions[(t - 1) * k + ag] as usize] = 1.0;
                        }
                    }
                }
                let rewards = (0..len)
                    .flat_map(|_| vec![f32::from(u8::from(rng.random::<f32>() < 0.02)); k])
                    .collect();
                let ep = StoredEpisode {
                    len,
                    inputs,
                    rewards,
                    targets: actions.clone(),
                    actions,
                    terminal: true,
                    demo: false,
                    masks: Vec::new(),
                };
                let states = (0..(len + 1) * sd)
                    .map(|_| rng.random_range(-1.0..1.0))
                    .collect();
                (ep, states)
            })
            .collect();
        let refs: Vec<_> = eps.iter().map(|(e, s)| (e, s.as_slice())).collect();
        let batch = EpisodeBatch::from_episodes(&refs, sd);
        Self { learner, batch }
    }

    /// One update.
    pub fn run(&mut self) {
        self.learner
            .update(&self.batch, None)
            .expect("finite losses");
    }

    /// Median milliseconds of one acting step of `envs` parallel episodes (every agent's
    /// Q-values and the GRU states advanced), over about `seconds`.
    pub fn acting_ms(&self, envs: usize, seconds: f64) -> f64 {
        let (k, d) = (self.batch.agents, self.batch.input_dim);
        let inputs: Vec<f32> = self.batch.inputs[..k * envs * d].to_vec();
        let mut hidden = self.learner.recurrent_state(envs);
        median_ms(seconds, || {
            std::hint::black_box(self.learner.q_values(&inputs, &mut hidden));
            1
        })
    }

    /// One epoch of predictor training (minibatches of 256 over all the batch's agent
    /// transitions); returns the number of minibatches.
    pub fn train_predictors(&mut self) -> usize {
        self.learner.train_predictors(&self.batch);
        let b = &self.batch;
        (b.episodes * b.steps * b.agents).div_ceil(self.learner.config().predictor_batch)
    }
}

/// Milliseconds per CDS update and per predictor minibatch step of `shapes`, the median
/// of calls over about `seconds` each (the statistic `ref_cds_update.py` reports).
pub fn cds_update_ms(shapes: CdsShapes, seconds: f64) -> (f64, f64) {
    let mut w = CdsUpdateWorkload::new(shapes);
    let update = median_ms(seconds, || {
        w.run();
        1
    });
    let predictor = median_ms(seconds, || w.train_predictors());
    (update, predictor)
}

/// Median milliseconds per unit of `f` (which returns how many units a call did), over
/// calls for about `seconds` (at least five) after three warm-up calls.
fn median_ms(seconds: f64, mut f: impl FnMut() -> usize) -> f64 {
    for _ in 0..3 {
        f();
    }
    let t = Instant::now();
    let mut per_unit = Vec::new();
    while t.elapsed().as_secs_f64() < seconds || per_unit.len() < 5 {
        let call = Instant::now();
        let units = f().max(1);
        per_unit.push(call.elapsed().as_secs_f64() * 1e3 / units as f64);
    }
    per_unit.sort_by(f64::total_cmp);
    per_unit[per_unit.len() / 2]
}
