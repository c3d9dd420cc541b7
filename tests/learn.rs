//! The learners on small budgets of the real code paths.

use dqaas::demo::expert::ScriptedChase;
use dqaas::demo::record::{record_chase, SplitSizes};
use dqaas::env::chase::{Chase, ChaseConfig};
use dqaas::learn::method::{LossWeights, Method, MethodName};
use dqaas::learn::train::{LearnerConfig, Task, TrainConfig, Trainer};

fn chase_task(data: &dqaas::demo::Dataset) -> Task<'_, Chase> {
    Task {
        env: Chase::new(ChaseConfig::with_ratio(1.1)),
        learners: vec![0, 1],
        fixed: Box::new(ScriptedChase),
        demos: Some(data),
        eval_initials: Vec::new(),
    }
}

#[test]
fn every_method_runs_both_phases_with_finite_metrics() {
    let data = record_chase(
        ChaseConfig::default(),
        &mut ScriptedChase,
        "scripted",
        60,
        SplitSizes::paper(60),
        4,
    )
    .unwrap();
    let cfg = LearnerConfig {
        train: TrainConfig {
            pretrain_updates: 20,
            target_steps: 400,
            eval_every: 200,
            ..TrainConfig::default()
        },
        ..LearnerConfig::default()
    };
    for name in MethodName::ALL {
        let method = Method::new(name, LossWeights::default());
        let mut t = Trainer::new(cfg.clone(), method, chase_task(&data), 1);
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
    let data = record_chase(
        ChaseConfig::default(),
        &mut ScriptedChase,
        "scripted",
        60,
        SplitSizes::paper(60),
        4,
    )
    .unwrap();
    let cfg = LearnerConfig {
        train: TrainConfig {
            pretrain_updates: 10,
            target_steps: 200,
            eval_every: 200,
            ..TrainConfig::default()
        },
        ..LearnerConfig::default()
    };
    let method = Method::new(MethodName::Dqaas, LossWeights::default());
    let run = |seed| {
        Trainer::new(cfg.clone(), method, chase_task(&data), seed)
            .run(&mut |_, _| {})
            .unwrap()
            .checkpoints
    };
    assert_eq!(run(3), run(3));
}
