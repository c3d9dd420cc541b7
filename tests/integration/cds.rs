//! The CDS family: QMIX monotonicity, masking of padded steps and of disallowed actions,
//! the recurrent state (in acting and in evaluation rollouts), the permutation mean of
//! the policy term, every method's update, its parts as a profiler sees them, learning,
//! and the spec's `[cds]` table and methods. (`quick_preset.rs` runs the five CDS
//! methods through pre-training and target training on the quick 4vs8 preset.)

use burn::tensor::activation::softmax;
use burn::tensor::{Device, Tensor, TensorData};
use dqaas::learn::cds::agent::CdsAgent;
use dqaas::learn::cds::batch::EpisodeBatch;
use dqaas::learn::cds::config::{CdsConfig, NewPriority, PredictorSample};
use dqaas::learn::cds::intrinsic::policy_divergence;
use dqaas::learn::cds::learner::{CdsLearner, CdsPass};
use dqaas::learn::cds::method::{CdsMethod, CdsMethodName};
use dqaas::learn::cds::mixer::QMixer;
use dqaas::learn::dq::losses::double_q_next;
use dqaas::learn::dq::method::LossWeights;
use dqaas::learn::eval::rollouts;
use dqaas::learn::replay::{StoredEpisode, NO_TARGET};
use dqaas::learn::task::{Score, Task};
use dqaas::tasks::chase::env::{Chase, ChaseConfig, N_ACTIONS, OBS_DIM, STATE_DIM};
use dqaas::tasks::chase::expert::ScriptedChase;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn host<const D: usize>(t: Tensor<D>) -> Vec<f32> {
    t.into_data().try_into_vec::<f32>().unwrap()
}

fn tensor<const D: usize>(v: Vec<f32>, shape: [usize; D], device: &Device) -> Tensor<D> {
    Tensor::from_data(TensorData::new(v, shape), device)
}

fn random(rng: &mut ChaCha8Rng, n: usize, scale: f32) -> Vec<f32> {
    (0..n).map(|_| rng.random_range(-scale..scale)).collect()
}

/// A random episode of `len` steps: inputs with a consistent one-hot previous action,
/// random states, rewards and expert actions (`NO_TARGET` on some steps).
fn episode(
    rng: &mut ChaCha8Rng,
    len: usize,
    k: usize,
    obs: usize,
    a: usize,
    sd: usize,
) -> (StoredEpisode, Vec<f32>) {
    let actions: Vec<u8> = (0..len * k).map(|_| rng.random_range(0..a) as u8).collect();
    let mut inputs = Vec::new();
    for t in 0..=len {
        for ag in 0..k {
            inputs.extend(random(rng, obs, 1.0));
            let start = inputs.len();
            inputs.resize(start + a, 0.0);
            if t > 0 {
                inputs[start + actions[(t - 1) * k + ag] as usize] = 1.0;
            }
        }
    }
    let targets = (0..len * k)
        .map(|i| {
            if i % 5 == 3 {
                NO_TARGET
            } else {
                rng.random_range(0..a) as u8
            }
        })
        .collect();
    let team: Vec<f32> = (0..len)
        .map(|_| f32::from(u8::from(rng.random::<f32>() < 0.1)))
        .collect();
    let ep = StoredEpisode {
        len,
        inputs,
        rewards: team.iter().flat_map(|&r| vec![r; k]).collect(),
        actions,
        targets,
        terminal: true,
        demo: false,
        masks: Vec::new(),
    };
    let states = random(rng, (len + 1) * sd, 1.0);
    (ep, states)
}

fn batch(
    rng: &mut ChaCha8Rng,
    lens: &[usize],
    k: usize,
    obs: usize,
    a: usize,
    sd: usize,
) -> EpisodeBatch {
    let eps: Vec<(StoredEpisode, Vec<f32>)> = lens
        .iter()
        .map(|&l| episode(rng, l, k, obs, a, sd))
        .collect();
    let refs: Vec<(&StoredEpisode, &[f32])> = eps.iter().map(|(e, s)| (e, s.as_slice())).collect();
    EpisodeBatch::from_episodes(&refs, sd)
}

#[test]
fn qmix_is_monotone_in_every_agent_q() {
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let (k, sd, rows) = (4, 6, 64);
    let mixer = QMixer::init(k, sd, 8, 16, &mut rng, &Device::flex());
    let qs = random(&mut rng, rows * k, 5.0);
    let states = random(&mut rng, rows * sd, 2.0);
    let (_, tape) = mixer.forward_rows(&qs, &states, true);
    let mut params = burn::optim::GradientsParams::new();
    let g = mixer.backward_rows(&tape, &states, &vec![1.0; rows], &mut params);
    assert!(g.iter().all(|&v| v >= 0.0), "negative dQ_tot/dQ_i: {g:?}");
    assert!(g.iter().any(|&v| v > 0.0));
}

#[test]
fn padded_steps_change_no_gradient() {
    let (k, obs, a, sd) = (2, 5, 4, 3);
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    let clean = batch(&mut rng, &[6, 3, 4], k, obs, a, sd);
    // Garbage (finite) everywhere a step or state is past an episode's end.
    let mut dirty = clean.clone();
    let (t_max, l) = (clean.steps, clean.steps + 1);
    for e in 0..clean.episodes {
        let len = (0..t_max)
            .filter(|&t| clean.mask[e * t_max + t] > 0.0)
            .count();
        for t in len + 1..l {
            for v in &mut dirty.inputs[(e * l + t) * k * (obs + a)..(e * l + t + 1) * k * (obs + a)]
            {
                *v = rng.random_range(-50.0..50.0);
            }
            for v in &mut dirty.states[(e * l + t) * sd..(e * l + t + 1) * sd] {
                *v = rng.random_range(-50.0..50.0);
            }
        }
        for t in len..t_max {
            dirty.rewards[e * t_max + t] = rng.random_range(-9.0..9.0);
            dirty.terminated[e * t_max + t] = 1.0;
            for ag in 0..k {
                dirty.actions[(e * t_max + t) * k + ag] = rng.random_range(0..a) as u8;
                dirty.targets[(e * t_max + t) * k + ag] = rng.random_range(0..a) as u8;
            }
        }
    }
    assert_ne!(clean, dirty);
    let cfg = CdsConfig {
        hidden: 8,
        mixer_embed: 4,
        hypernet_embed: 8,
        predictor_hidden: 8,
        ..CdsConfig::default()
    };
    let learner = CdsLearner::new(&cfg, k, obs, sd, a, &mut ChaCha8Rng::seed_from_u64(1));
    for name in [
        CdsMethodName::Cds,
        CdsMethodName::CdsFd,
        CdsMethodName::CdsAs,
    ] {
        let sup = CdsMethod::new(name, weights()).supervised();
        let g0 = learner.flat_gradients(&clean, sup.as_ref()).unwrap();
        let g1 = learner.flat_gradients(&dirty, sup.as_ref()).unwrap();
        assert_eq!(g0.len(), g1.len());
        assert!(g0.iter().any(|&g| g != 0.0));
        for (i, (x, y)) in g0.iter().zip(&g1).enumerate() {
            assert!(
                (x - y).abs() <= 1e-5 * (1.0 + x.abs()),
                "{name:?} gradient {i}: {x} vs {y}"
            );
        }
    }
}

#[test]
fn the_recurrent_state_is_reset_between_episodes() {
    let (k, obs, a, sd, envs) = (3, 4, 5, 2, 2);
    let learner = CdsLearner::new(
        &CdsConfig::default(),
        k,
        obs,
        sd,
        a,
        &mut ChaCha8Rng::seed_from_u64(4),
    );
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let steps = |rng: &mut ChaCha8Rng| -> Vec<Vec<f32>> {
        (0..4)
            .map(|_| random(rng, k * envs * (obs + a), 1.0))
            .collect()
    };
    let (first, second) = (steps(&mut rng), steps(&mut rng));
    let play = |h: &mut _, ep: &[Vec<f32>]| -> Vec<Vec<f32>> {
        ep.iter().map(|x| learner.q_values(x, h)).collect()
    };
    let mut fresh = learner.recurrent_state(envs);
    let alone = play(&mut fresh, &second);
    let mut h = learner.recurrent_state(envs);
    play(&mut h, &first);
    let carried = play(&mut h.clone(), &second);
    assert_ne!(carried, alone, "the state carries over without a reset");
    h.reset_all();
    assert_eq!(play(&mut h, &second), alone);
    // Resetting one episode's rows restarts that episode only.
    let mut h = learner.recurrent_state(envs);
    play(&mut h, &first);
    h.reset(1);
    let q = learner.q_values(&second[0], &mut h);
    let per = envs * a;
    for ag in 0..k {
        let row = |v: &[f32], e: usize| v[ag * per + e * a..ag * per + (e + 1) * a].to_vec();
        assert_eq!(row(&q, 1), row(&alone[0], 1));
        assert_ne!(row(&q, 0), row(&alone[0], 0));
    }
}

#[test]
fn the_policy_term_averages_over_the_cyclic_permutations() {
    // The public code: for each cyclic permutation i, feed agent (k + i) % n's inputs to
    // slot k, run the whole network, and average softmax of slot k's Q over i.
    let device = Device::flex();
    let mut rng = ChaCha8Rng::seed_from_u64(8);
    let (n, d, hd, a, l, b) = (3, 6, 8, 4, 5, 2);
    let agent = CdsAgent::init(n, d, hd, a, &mut rng, &device);
    let x = random(&mut rng, l * n * b * d, 1.0);
    let per_agent = |h: Vec<f32>| {
        tensor(h, [l, n * b, hd], &device)
            .reshape([l, n, b, hd])
            .swap_dims(0, 1)
            .reshape([n, l * b, hd])
    };
    let h = per_agent(agent.unroll(&x, l, n * b, None));
    let (q, _) = agent.q_values(h.clone());
    let beta1 = 0.5;
    let got = host(policy_divergence(q.clone(), agent.cross_q(h), beta1));

    let mut mean = vec![0.0f64; n * l * b * a];
    for i in 0..n {
        let mut xp = vec![0.0f32; x.len()];
        for t in 0..l {
            for slot in 0..n {
                for e in 0..b {
                    let src = ((t * n + (slot + i) % n) * b + e) * d;
                    let dst = ((t * n + slot) * b + e) * d;
                    xp[dst..dst + d].copy_from_slice(&x[src..src + d]);
                }
            }
        }
        let hp = per_agent(agent.unroll(&xp, l, n * b, None));
        let p = host(softmax(agent.q_values(hp).0, 2));
        for (m, v) in mean.iter_mut().zip(p) {
            *m += f64::from(v) / n as f64;
        }
    }
    let q = host(q);
    for r in 0..n * l * b {
        let z: Vec<f64> = q[r * a..(r + 1) * a]
            .iter()
            .map(|&v| f64::from(v) * f64::from(beta1))
            .collect();
        let mx = z.iter().cloned().fold(f64::MIN, f64::max);
        let s: f64 = z.iter().map(|v| (v - mx).exp()).sum();
        let kl: f64 = (0..a)
            .map(|j| {
                let p = (z[j] - mx).exp() / s;
                p * (p / mean[r * a + j]).ln()
            })
            .sum();
        assert!(
            (f64::from(got[r]) - kl).abs() < 1e-5,
            "row {r}: {} vs {kl}",
            got[r]
        );
    }
}

/// Supervised weight 1, margin 0.8.
fn weights() -> LossWeights {
    LossWeights {
        sup: 1.0,
        margin: 0.8,
        ..LossWeights::default()
    }
}

fn small_cfg() -> CdsConfig {
    CdsConfig {
        hidden: 16,
        mixer_embed: 8,
        hypernet_embed: 16,
        predictor_hidden: 16,
        ..CdsConfig::default()
    }
}

#[test]
fn every_method_updates_with_finite_losses() {
    let (k, obs, a, sd) = (4, 10, 12, 10);
    let mut rng = ChaCha8Rng::seed_from_u64(21);
    for name in CdsMethodName::ALL {
        let method = CdsMethod::new(name, weights());
        let mut learner = CdsLearner::new(
            &small_cfg(),
            k,
            obs,
            sd,
            a,
            &mut ChaCha8Rng::seed_from_u64(2),
        );
        for u in 0..4 {
            let b = batch(&mut rng, &[7, 12, 3], k, obs, a, sd);
            let s = learner.update(&b, method.supervised().as_ref()).unwrap();
            assert!(s.td.is_finite() && s.head_l1.is_finite() && s.r_int_max.is_finite());
            assert!(s.grad_norm.is_finite() && s.grad_norm > 0.0);
            assert_eq!(s.priorities.len(), 3);
            assert!(
                (s.sup != 0.0) == !matches!(name, CdsMethodName::Cds | CdsMethodName::CdsTd),
                "{name:?}: {s:?}"
            );
            if u == 1 {
                learner.sync_target();
                learner.train_predictors(&b);
            }
        }
    }
}

#[test]
fn the_marked_update_reports_every_part_in_order_and_changes_no_number() {
    let (k, obs, a, sd) = (3, 6, 5, 4);
    let method = CdsMethod::new(CdsMethodName::CdsAas, weights());
    let sup = method.supervised();
    let b = batch(&mut ChaCha8Rng::seed_from_u64(4), &[9, 5], k, obs, a, sd);
    let fresh = || {
        CdsLearner::new(
            &small_cfg(),
            k,
            obs,
            sd,
            a,
            &mut ChaCha8Rng::seed_from_u64(3),
        )
    };
    let (mut plain, mut marked) = (fresh(), fresh());
    let mut seen = Vec::new();
    for _ in 0..2 {
        let s = plain.update(&b, sup.as_ref()).unwrap();
        let m = marked
            .update_marked(&b, sup.as_ref(), &mut |pass| seen.push(pass))
            .unwrap();
        assert_eq!(s, m);
    }
    assert_eq!(seen, [CdsPass::ALL, CdsPass::ALL].concat());
    let bits = |l: &CdsLearner| -> Vec<u32> {
        let g = l.flat_gradients(&b, sup.as_ref()).unwrap();
        g.iter().map(|x| x.to_bits()).collect()
    };
    assert_eq!(bits(&plain), bits(&marked));
}

#[test]
fn q_tot_moves_toward_the_target_on_a_two_agent_bandit() {
    // One-step episodes: the team gets 1 when both agents take action 0, else 0.
    let (k, obs, a, sd) = (2, 3, 3, 2);
    let mut rng = ChaCha8Rng::seed_from_u64(9);
    let mut eps = Vec::new();
    for i in 0..20 {
        let (mut ep, s) = episode(&mut rng, 1, k, obs, a, sd);
        if i >= 16 {
            ep.actions = vec![0; k];
        }
        let r = f32::from(u8::from(ep.actions.iter().all(|&x| x == 0)));
        ep.rewards = vec![r; k];
        eps.push((ep, s));
    }
    let refs: Vec<(&StoredEpisode, &[f32])> = eps.iter().map(|(e, s)| (e, s.as_slice())).collect();
    let b = EpisodeBatch::from_episodes(&refs, sd);
    let cfg = CdsConfig {
        beta: 0.0,
        lr: 3e-3,
        ..small_cfg()
    };
    let mut learner = CdsLearner::new(&cfg, k, obs, sd, a, &mut ChaCha8Rng::seed_from_u64(6));
    let first = learner.update(&b, None).unwrap().td;
    let mut last = first;
    for _ in 0..300 {
        last = learner.update(&b, None).unwrap().td;
    }
    assert!(last < 0.1 * first, "TD loss {first} -> {last}");
}

#[test]
fn action_supervision_makes_the_expert_action_greedy() {
    let (k, obs, a, sd) = (2, 4, 5, 3);
    let mut rng = ChaCha8Rng::seed_from_u64(13);
    let b = batch(&mut rng, &[5, 5], k, obs, a, sd);
    let sup = CdsMethod::new(CdsMethodName::CdsAs, weights()).supervised();
    let mut learner = CdsLearner::new(
        &small_cfg(),
        k,
        obs,
        sd,
        a,
        &mut ChaCha8Rng::seed_from_u64(7),
    );
    let first = learner.update(&b, sup.as_ref()).unwrap().sup;
    let mut last = first;
    for _ in 0..200 {
        last = learner.update(&b, sup.as_ref()).unwrap().sup;
    }
    assert!(last < 0.5 * first, "cross-entropy {first} -> {last}");
}

#[test]
fn config_defaults_and_unknown_keys() {
    let cfg: CdsConfig = toml::from_str("beta = 0.1").unwrap();
    assert_eq!(
        cfg,
        CdsConfig {
            beta: 0.1,
            ..CdsConfig::default()
        }
    );
    let d = CdsConfig::default();
    assert_eq!(
        (
            d.hidden,
            d.mixer_embed,
            d.hypernet_embed,
            d.predictor_hidden
        ),
        (64, 32, 64, 128)
    );
    assert_eq!(
        (d.beta, d.beta1, d.beta2, d.lr, d.grad_clip),
        (0.05, 0.5, 1.0, 5e-4, 10.0)
    );
    // lich14/CDS: CDS_QMIX.yaml (alpha, epsilon), default.yaml (burn_in_period), run.py
    // and episode_buffer.py (new episodes at priority 1, predictors on a uniform sample).
    assert_eq!(
        (
            d.priority_alpha,
            d.burn_in_episodes,
            d.new_priority,
            d.predictor_sample
        ),
        (0.3, 32, NewPriority::One, PredictorSample::Uniform)
    );
    assert_eq!(
        (d.epsilon_start, d.epsilon_end, d.epsilon_decay_steps),
        (1.0, 0.05, 50_000)
    );
    assert!(toml::from_str::<CdsConfig>("betta = 0.1").is_err());
    // Plain CDS learns without demonstrations; every other CDS method from them.
    for name in CdsMethodName::ALL {
        let demos = CdsMethod::new(name, weights()).demos;
        assert_eq!(demos, name != CdsMethodName::Cds, "{name:?}");
    }
    for name in CdsMethodName::ALL {
        assert_eq!(CdsMethodName::parse(name.as_str()), Some(name));
    }
}

#[test]
fn the_double_q_argmax_takes_only_allowed_actions() {
    let dev = Device::flex();
    // One agent, one row: the online net prefers action 2, which is not allowed.
    let online = tensor(vec![0.0, 1.0, 5.0], [1, 1, 3], &dev);
    let target = tensor(vec![10.0, 20.0, 30.0], [1, 1, 3], &dev);
    let free = host(double_q_next(online.clone(), target.clone(), None));
    assert_eq!(free, vec![30.0]);
    let penalty = tensor(vec![0.0, 0.0, -1e9], [1, 1, 3], &dev);
    assert_eq!(
        host(double_q_next(online, target, Some(penalty))),
        vec![20.0]
    );
}

/// Evaluation rollouts with recurrent networks: every episode starts from a zero state,
/// and when an episode ends the others keep their own states (the rows are re-packed),
/// so an episode plays the same whether or not others ran beside it.
#[test]
fn rollouts_keep_each_episodes_recurrent_state_as_others_end() {
    let learner = CdsLearner::new(
        &CdsConfig::default(),
        2,
        OBS_DIM,
        STATE_DIM,
        N_ACTIONS,
        &mut ChaCha8Rng::seed_from_u64(9),
    );
    let nets = learner.networks();
    let mut task = Task {
        env: Chase::new(ChaseConfig::default()),
        learners: vec![0, 1],
        fixed: Box::new(ScriptedChase),
        demos: None,
        eval_initials: Vec::new(),
        score: Score::SuccessRate,
    };
    // A predator on the prey: captured at the first step. The other one runs long.
    let quick = vec![0.5, 0.5, 0.0, 0.0, 0.5, 0.5];
    let long = vec![-0.3, 0.2, 0.3, -0.2, 0.0, 0.0];
    let both = rollouts(nets, &mut task, &[quick.clone(), long.clone(), quick], None);
    let alone = rollouts(nets, &mut task, std::slice::from_ref(&long), None);
    assert_eq!(both[0].len, 1, "the capture ends the first episode at once");
    assert!(both[1].len > 3, "the other episode goes on");
    assert_eq!(both[1], alone[0]);
}

#[test]
fn spec_cds_table_and_methods_give_located_errors() {
    let dir = tempfile::tempdir().unwrap();
    let load = |text: &str| {
        let file = dir.path().join("spec.toml");
        std::fs::write(&file, text).unwrap();
        // The message is what a user reads.
        dqaas::spec::load::load(Some(&file), &[])
            .map(|_| ())
            .map_err(|e| e.to_string())
    };
    let msg = load("methods = [\"CDS\"]\n[cds]\nbetta = 0.1\n").unwrap_err();
    assert!(
        msg.contains("spec.toml:3:1") && msg.contains("key `cds.betta`"),
        "{msg}"
    );
    assert!(msg.contains("did you mean `beta`?"), "{msg}");
    let e = load("methods = [\"CDS+XAS\"]\n").unwrap_err();
    assert!(e.contains("CDS+fD") && e.contains("DQAAS"), "{e}");
    let e = load("methods = [\"CDS\"]\n[cds]\nbatch_episodes = 0\n").unwrap_err();
    assert!(
        e.contains("key `cds.batch_episodes`") && e.contains("at least 1"),
        "{e}"
    );
    load("methods = [\"DQN\", \"CDS+AAS\"]\n[cds]\nbeta = 0.1\n").unwrap();
}
