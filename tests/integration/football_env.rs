//! NFootball against the real match: the demonstrations' own labels replayed open loop
//! follow the real trajectories far more closely than standing still does, and the
//! replay is deterministic.

use dqaas::tasks::football::env::FootballConfig;
use dqaas::tasks::football::task::replay_gap;
use dqaas::tasks::football::{demos, FootballDemoConfig, Formation};

fn dataset(task: Formation) -> dqaas::demo::Dataset {
    demos(&FootballDemoConfig {
        matches: vec![concat!(env!("CARGO_MANIFEST_DIR"), "/data/skillcorner/2417").into()],
        task,
        seed: 0,
        rules: Default::default(),
    })
    .unwrap()
}

fn mean(v: &[f64]) -> f64 {
    v.iter().sum::<f64>() / v.len() as f64
}

#[test]
fn replayed_labels_track_the_real_players() {
    for task in [Formation::TwoVsTwo, Formation::FourVsEight] {
        let data = dataset(task);
        let gap = replay_gap(&data, FootballConfig::default()).unwrap();
        assert_eq!(gap.len(), data.episodes.len());
        assert!(gap.iter().all(|d| d.is_finite() && *d >= 0.0));
        assert_eq!(gap, replay_gap(&data, FootballConfig::default()).unwrap());
        // The same episodes with every player standing still.
        let mut idle = data.clone();
        for ep in &mut idle.episodes {
            ep.actions.iter_mut().for_each(|a| *a = 8);
        }
        let still = replay_gap(&idle, FootballConfig::default()).unwrap();
        // Measured on match 2417: 2vs2 0.87 vs 1.32 (x0.66), 4vs8 0.94 vs 1.20 (x0.78);
        // most of the gap is the first seconds, where every model starts from the data.
        eprintln!(
            "{task:?}: labels {:.3}, standing still {:.3}",
            mean(&gap),
            mean(&still)
        );
        assert!(
            mean(&gap) < 0.85 * mean(&still),
            "{task:?}: labels {:.2} vs standing still {:.2}",
            mean(&gap),
            mean(&still)
        );
    }
}
