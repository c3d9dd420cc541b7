//! The learners on small budgets of the real code paths.

use dqaas::learn::acting::greedy_by_episode;
use dqaas::learn::cds::config::CdsConfig;
use dqaas::learn::cds::family::CdsFamily;
use dqaas::learn::cds::method::{CdsMethod, CdsMethodName};
use dqaas::learn::dq::family::{DqConfig, DqFamily};
use dqaas::learn::dq::method::{DqMethodName, LossWeights, Method};
use dqaas::learn::task::{Score, Task};
use dqaas::learn::train::{TrainConfig, Trainer};
use dqaas::tasks::chase::env::{Chase, ChaseConfig};
use dqaas::tasks::chase::expert::ScriptedChase;
use dqaas::tasks::chase::{record_demos, ChaseSpec};
use std::path::Path;

fn chase_task(data: &dqaas::demo::Dataset) -> Task<'_, Chase> {
    Task {
        env: Chase::new(ChaseConfig::with_ratio(1.1)),
        learners: vec![0, 1],
        fixed: Box::new(ScriptedChase),
        demos: Some(data),
        eval_initials: Vec::new(),
        score: Score::SuccessRate,
    }
}

/// Scripted chase demonstrations, split as the paper does.
fn scripted_demos(episodes: usize, seed: u64) -> dqaas::demo::Dataset {
    record_demos(&ChaseSpec::default(), episodes, seed, &mut |_| {})
        .unwrap()
        .data
}

/// Default learner settings with these training budgets.
fn learner(train: TrainConfig) -> DqConfig {
    DqConfig {
        train,
        ..DqConfig::default()
    }
}

#[test]
fn every_method_runs_both_phases_with_finite_metrics() {
    let data = scripted_demos(60, 4);
    let cfg = learner(TrainConfig {
        pretrain_updates: 20,
        target_steps: 400,
        eval_every: 200,
        ..TrainConfig::default()
    });
    for name in DqMethodName::ALL {
        let method = Method::new(name, LossWeights::default());
        let mut t = DqFamily::trainer(cfg.clone(), method, chase_task(&data), 1);
        let out = t.run(&mut |_, _| {}).unwrap();
        assert_eq!(
            out.checkpoints.iter().map(|c| c.step).collect::<Vec<_>>(),
            vec![0, 200, 400],
            "{name:?}"
        );
        for c in &out.checkpoints {
            assert!(
                c.reward.is_finite() && c.dtw.unwrap().is_finite() && c.length > 0.0,
                "{name:?}: {c:?}"
            );
            assert_eq!(c.episodes, data.split.target_test.len());
        }
    }
}

#[test]
fn same_seed_same_numbers() {
    let data = scripted_demos(60, 4);
    let cfg = learner(TrainConfig {
        pretrain_updates: 10,
        target_steps: 200,
        eval_every: 200,
        ..TrainConfig::default()
    });
    let method = Method::new(DqMethodName::Dqaas, LossWeights::default());
    let run = |seed| {
        DqFamily::trainer(cfg.clone(), method, chase_task(&data), seed)
            .run(&mut |_, _| {})
            .unwrap()
            .checkpoints
    };
    assert_eq!(run(3), run(3));
}

/// A chain of 5 states; action 1 moves right, action 0 left (or stays at 0). Reaching
/// state 4 pays 1 and ends the episode. With gamma 0.9 the optimal values are
/// `Q(s, right) = 0.9^(3 - s)` and `Q(s, left) = 0.9 V(max(s - 1, 0))`.
#[derive(Clone, Debug)]
struct Chain {
    pos: usize,
    t: usize,
}

impl dqaas::env::MultiAgentEnv for Chain {
    fn spec(&self) -> dqaas::env::EnvSpec {
        dqaas::env::EnvSpec {
            n_agents: 1,
            n_actions: 2,
            obs_dim: 5,
            pos_dim: 1,
            n_objects: 0,
            state_dim: 1,
            max_steps: 30,
        }
    }
    fn sample_initial<R: rand::Rng + ?Sized>(&self, rng: &mut R) -> Vec<f64> {
        vec![rng.random_range(0..4) as f64]
    }
    fn reset(&mut self, initial: &[f64]) {
        self.pos = initial[0] as usize;
        self.t = 0;
    }
    fn step(&mut self, actions: &[usize], rewards: &mut [f32]) -> dqaas::env::Status {
        self.pos = if actions[0] == 1 {
            self.pos + 1
        } else {
            self.pos.saturating_sub(1)
        };
        self.t += 1;
        rewards[0] = if self.pos == 4 { 1.0 } else { 0.0 };
        if self.pos == 4 {
            dqaas::env::Status::Terminal
        } else if self.t >= 30 {
            dqaas::env::Status::TimeLimit
        } else {
            dqaas::env::Status::Running
        }
    }
    fn success(&self) -> bool {
        self.pos == 4
    }
    fn observe(&self, _: usize, out: &mut [f32]) {
        out[..5].fill(0.0);
        out[self.pos] = 1.0;
    }
    fn positions(&self, out: &mut [f64]) {
        out[0] = self.pos as f64;
    }
    fn state(&self, out: &mut [f32]) {
        out[0] = self.pos as f32;
    }
    fn recorded_state(&self, rec: &dqaas::env::Recording<'_>, t: usize, out: &mut [f32]) {
        out[0] = rec.positions[t];
    }
    fn velocities(&self, out: &mut [f64]) {
        out[0] = 0.0;
    }
}

struct Nobody;
impl dqaas::env::Policy<Chain> for Nobody {
    fn act(&mut self, _: &[&Chain], _: &[Vec<Option<usize>>], _: &mut [usize]) {}
}

#[test]
fn dqn_converges_to_the_optimal_q_values_of_a_chain() {
    let task = Task {
        env: Chain { pos: 0, t: 0 },
        learners: vec![0],
        fixed: Box::new(Nobody),
        demos: None,
        eval_initials: vec![vec![0.0]],
        score: Score::SuccessRate,
    };
    let cfg = learner(TrainConfig {
        gamma: 0.9,
        lr: 2e-3,
        target_steps: 12_000,
        eval_every: 12_000,
        update_every: 2,
        target_update: 100,
        parallel_envs: 4,
        epsilon_start: 1.0,
        epsilon_end: 0.3,
        epsilon_decay_steps: 6000,
        ..TrainConfig::default()
    });
    let mut t = DqFamily::trainer(
        cfg,
        Method::new(
            DqMethodName::Dqn,
            LossWeights {
                l2: 0.0,
                ..LossWeights::default()
            },
        ),
        task,
        0,
    );
    let out = t.run(&mut |_, _| {}).unwrap();
    assert_eq!(
        out.checkpoints.last().unwrap().reward,
        1.0,
        "the greedy policy walks to the end"
    );
    let nets = t.networks();
    for s in 0..4 {
        // Input: one-hot state, then the one-hot last action (moved right).
        let mut input = vec![0.0f32; 7];
        input[s] = 1.0;
        input[5 + 1] = 1.0;
        let q = nets.q_values(&input);
        let right = 0.9f32.powi(3 - s as i32);
        assert!(
            (q[1] - right).abs() < 0.1,
            "Q({s}, right) = {} vs {right}",
            q[1]
        );
        assert!(q[1] > q[0], "right is better than left in state {s}: {q:?}");
    }
}

#[test]
fn dqas_pretraining_reproduces_the_demonstrated_actions() {
    let data = scripted_demos(300, 2);
    let cfg = DqConfig {
        train: TrainConfig {
            pretrain_updates: 3000,
            target_steps: 0,
            lr: 1e-3,
            ..TrainConfig::default()
        },
        replay: dqaas::learn::replay::ReplayConfig {
            batch_size: 128,
            ..Default::default()
        },
        ..DqConfig::default()
    };
    let method = Method::new(DqMethodName::Dqas, LossWeights::default());
    let mut t = DqFamily::trainer(cfg, method, chase_task(&data), 0);
    t.run(&mut |_, _| {}).unwrap();
    let spec = data.meta.spec;
    let (mut agree, mut total) = (0usize, 0usize);
    for &i in &data.split.pretrain_train {
        let stored = dqaas::learn::task::stored_demo(&data.episodes[i], &spec, &[0, 1]);
        let d = spec.obs_dim + spec.n_actions;
        // Both agents' inputs, agent-major.
        let inputs: Vec<f32> = (0..2)
            .flat_map(|k| {
                (0..stored.len)
                    .flat_map(move |s| (s * 2 + k) * d..(s * 2 + k + 1) * d)
                    .map(|i| stored.inputs[i])
            })
            .collect();
        let all = vec![true; 2 * stored.len * spec.n_actions];
        // Greedy actions come back step-major, the layout of the stored actions.
        let greedy = greedy_by_episode(t.networks(), &inputs, &all, &mut (), stored.len);
        for (a, &e) in greedy.iter().zip(&stored.actions) {
            agree += usize::from(*a == e as usize);
            total += 1;
        }
    }
    let share = agree as f64 / total as f64;
    assert!(
        share >= 0.8,
        "DQAS reproduces {:.1}% of {total} demonstrated actions",
        100.0 * share
    );
}

#[test]
fn a_diverging_loss_stops_the_job_naming_phase_step_and_term() {
    let data = scripted_demos(60, 4);
    let cfg = learner(TrainConfig {
        pretrain_updates: 50,
        target_steps: 0,
        lr: 1e38,
        ..TrainConfig::default()
    });
    let mut t = DqFamily::trainer(
        cfg,
        Method::new(DqMethodName::Dqfd, LossWeights::default()),
        chase_task(&data),
        0,
    );
    let err = t.run(&mut |_, _| {}).unwrap_err();
    let msg = err.to_string();
    assert!(
        msg.starts_with("pre-training, after 0 target steps: non-finite"),
        "{msg}"
    );
    assert!(
        msg.contains("loss") && msg.contains("agent") && msg.contains("update"),
        "{msg}"
    );
}

#[test]
fn learning_from_scratch_waits_for_the_first_finished_episode() {
    // No demonstrations: the replay is empty until an episode ends, whatever the seed.
    for seed in 0..6 {
        let (_, out) = dqaas::tasks::chase::training::train_chase_expert(
            ChaseConfig::default(),
            64,
            seed,
            None,
            &mut |_| {},
        )
        .unwrap();
        assert_eq!(out.eval.episodes, 100, "seed {seed}");
    }
}

#[test]
fn the_papers_dqn_starts_untrained_and_dqn_td_pretrains() {
    let data = scripted_demos(60, 4);
    let cfg = learner(TrainConfig {
        pretrain_updates: 50,
        target_steps: 200,
        eval_every: 200,
        ..TrainConfig::default()
    });
    let first_q = |name| {
        let method = Method::new(name, LossWeights::default());
        let mut t = DqFamily::trainer(cfg.clone(), method, chase_task(&data), 2);
        let mut q = Vec::new();
        let out = t
            .run(&mut |m, nets| {
                if m.step == 0 {
                    q = nets.q_values(&vec![0.1; 2 * 31]);
                }
            })
            .unwrap();
        (q, out)
    };
    let (dqn, dqn_out) = first_q(DqMethodName::Dqn);
    let (dqn_td, _) = first_q(DqMethodName::DqnTd);
    // The untrained network of seed 2 (no update before the first checkpoint).
    let untrained = {
        let method = Method::new(DqMethodName::Dqn, LossWeights::default());
        let t = DqFamily::trainer(cfg.clone(), method, chase_task(&data), 2);
        t.networks().q_values(&vec![0.1; 2 * 31])
    };
    assert_eq!(
        dqn, untrained,
        "DQN's pre-trained checkpoint is the untrained network"
    );
    assert_ne!(dqn_td, untrained, "DQN+TD pre-trains on the demonstrations");
    assert!(
        dqn_out.checkpoints[0].diagnostics.is_none(),
        "no update before step 0"
    );
    let d = dqn_out.checkpoints[1]
        .diagnostics
        .expect("target-training updates");
    assert!(d.updates > 0 && (0.0..=1.0).contains(&d.td_outside) && d.q_gap >= 0.0);
    assert_eq!(d.label_agreement, None, "DQN has no labels");
}

#[test]
fn supervision_keys_change_which_rows_are_labelled() {
    use dqaas::learn::supervision::{Coverage, SupervisedRows};
    let data = scripted_demos(60, 4);
    let cfg = learner(TrainConfig {
        pretrain_updates: 20,
        target_steps: 400,
        eval_every: 400,
        ..TrainConfig::default()
    });
    let agreement = |weights: LossWeights| {
        let method = Method::new(DqMethodName::Dqaas, weights);
        let mut t = DqFamily::trainer(cfg.clone(), method, chase_task(&data), 5);
        let out = t.run(&mut |_, _| {}).unwrap();
        let pre = out.checkpoints[0].diagnostics.unwrap();
        let post = out.checkpoints[1].diagnostics.unwrap();
        assert!(pre.label_agreement.is_some(), "demonstrations are labelled");
        (out.checkpoints[1].clone(), post)
    };
    let (all, _) = agreement(LossWeights::default());
    let (demos_only, _) = agreement(LossWeights {
        rows: SupervisedRows::Demonstrations,
        ..LossWeights::default()
    });
    let (short, _) = agreement(LossWeights {
        coverage: Coverage::DemoLength,
        ..LossWeights::default()
    });
    // Each key changes the training, so the networks (and evaluations) differ.
    assert_ne!(all.diagnostics, demos_only.diagnostics);
    assert_ne!(all.diagnostics, short.diagnostics);
}

#[test]
fn fine_tuning_takes_its_own_learning_rate_and_weight() {
    let data = scripted_demos(60, 4);
    let drift = |finetune_lr: Option<f64>| {
        let cfg = learner(TrainConfig {
            pretrain_updates: 30,
            target_steps: 400,
            eval_every: 400,
            finetune_lr,
            ..TrainConfig::default()
        });
        let weights = LossWeights {
            sup: 50.0,
            finetune_sup: Some(10.0),
            ..LossWeights::default()
        };
        let mut t = DqFamily::trainer(
            cfg,
            Method::new(DqMethodName::Dqas, weights),
            chase_task(&data),
            1,
        );
        let mut q = Vec::new();
        t.run(&mut |_, nets| q.push(nets.q_values(&vec![0.1; 2 * 31])))
            .unwrap();
        q[0].iter()
            .zip(&q[1])
            .map(|(a, b)| (a - b).abs())
            .fold(0.0f32, f32::max)
    };
    assert!(
        drift(Some(1e-12)) < 1e-6,
        "a tiny fine-tuning rate freezes the networks"
    );
    assert!(drift(None) > 1e-3, "the pre-training rate goes on");
    let w = LossWeights {
        sup: 50.0,
        finetune_sup: Some(10.0),
        ..LossWeights::default()
    };
    assert_eq!(w.finetuning().sup, 10.0);
    assert_eq!(LossWeights::default().finetuning(), LossWeights::default());
}

/// Every float parameter's values, in the module's order.
struct Values(Vec<f32>);

impl burn::module::ModuleVisitor for Values {
    fn visit_float<const D: usize>(&mut self, param: &burn::module::Param<burn::Tensor<D>>) {
        self.0.extend(dqaas::learn::linalg::values(&param.val()));
    }
}

/// The values of the networks `trainer` ends with, pre-trained from the cache `dir` if
/// given ([`Trainer::pretrain_cached`]).
fn last_networks<E, F>(mut trainer: Trainer<'_, E, F>, dir: Option<&Path>) -> Vec<f32>
where
    E: dqaas::env::MultiAgentEnv + Clone,
    F: dqaas::learn::family::Resumable,
{
    if let Some(dir) = dir {
        assert_eq!(trainer.pretrain_cached(dir).unwrap(), None);
    }
    trainer.run(&mut |_, _| {}).unwrap();
    let mut values = Values(Vec::new());
    burn::module::Module::visit(trainer.networks(), &mut values);
    values.0
}

/// Twin methods (DQfD/DQfAD, CDS+AS/CDS+AAS) pre-train the same, then part: the second
/// reading the first's cached pre-training ends with the networks it gets pre-training
/// itself, not the first's, in both families.
#[test]
fn a_twin_reading_the_others_pretraining_ends_with_its_own_networks() {
    let data = scripted_demos(60, 4);
    let train = TrainConfig {
        pretrain_updates: 20,
        target_steps: 8000,
        eval_every: 8000,
        ..TrainConfig::default()
    };
    let dq = |name| {
        let method = Method::new(name, LossWeights::default());
        DqFamily::trainer(learner(train.clone()), method, chase_task(&data), 1)
    };
    let cds = |name| {
        let method = CdsMethod::new(name, LossWeights::default());
        let cfg = CdsConfig::default();
        CdsFamily::trainer(train.clone(), cfg, method, chase_task(&data), 1)
    };
    let dir = tempfile::tempdir().unwrap();
    let (a, b) = (dir.path().join("dq"), dir.path().join("cds"));
    let first = last_networks(dq(DqMethodName::Dqfd), Some(&a));
    let second = last_networks(dq(DqMethodName::Dqfad), Some(&a));
    assert_eq!(first, last_networks(dq(DqMethodName::Dqfd), None));
    assert_eq!(second, last_networks(dq(DqMethodName::Dqfad), None));
    assert_ne!(first, second);
    let first = last_networks(cds(CdsMethodName::CdsAs), Some(&b));
    let second = last_networks(cds(CdsMethodName::CdsAas), Some(&b));
    assert_eq!(first, last_networks(cds(CdsMethodName::CdsAs), None));
    assert_eq!(second, last_networks(cds(CdsMethodName::CdsAas), None));
    assert_ne!(first, second);
}
