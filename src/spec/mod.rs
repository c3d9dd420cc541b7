//! Experiment specs: the TOML schema ([`Spec`]), layered loading with located errors
//! ([`load`]) and the expansion of sweeps ([`sweep`]).
//!
//! A spec names an experiment, the task, the demonstrations, the methods, the loss
//! weights, the network, replay and training settings, the seeds, per-method overrides
//! and a sweep grid. Every key has a default, so a spec only says what differs.

pub mod error;
pub mod load;
pub mod reference;
pub mod sweep;
mod warnings;

use crate::learn::cds::config::CdsConfig;
use crate::learn::dq::method::DqMethodName;
use crate::learn::dq::method::LossWeights;
use crate::learn::dq::qnet::QNetConfig;
use crate::learn::eval::EvalConfig;
use crate::learn::method::MethodName;
use crate::learn::replay::ReplayConfig;
use crate::learn::train::TrainConfig;
pub use crate::tasks::{DemoSpec, TaskSpec};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// `extends`: one base spec, or several layered in order (e.g. a task base and a method
/// base, like pymarl's `config/envs` + `config/algs`), each path relative to its file.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(untagged, expecting = "a spec file path or a list of them")]
pub enum Extends {
    /// One base spec.
    One(String),
    /// Base specs, the later ones overriding the earlier.
    Many(Vec<String>),
}

impl Extends {
    /// The base spec paths in layering order.
    pub fn paths(&self) -> Vec<&str> {
        match self {
            Extends::One(p) => vec![p.as_str()],
            Extends::Many(v) => v.iter().map(String::as_str).collect(),
        }
    }
}

/// `seeds`: a count (`5` = seed indices 0..5) or an explicit list.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(
    untagged,
    expecting = "a seed count (a whole number >= 1) or a list of seed indices (whole numbers >= 0)"
)]
pub enum Seeds {
    /// Seed indices `0..n`.
    Count(usize),
    /// These seed indices.
    List(Vec<u64>),
}

impl Seeds {
    /// The seed indices.
    pub fn indices(&self) -> Vec<u64> {
        match self {
            Seeds::Count(n) => (0..*n as u64).collect(),
            Seeds::List(v) => v.clone(),
        }
    }
}

/// Settings that make up one job (everything but the method and the seed).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Settings {
    /// `[task]`.
    pub task: TaskSpec,
    /// `[demos]`.
    pub demos: DemoSpec,
    /// `[loss]`: weights of Eq. 7 and the margin of Eq. 3.
    pub loss: LossWeights,
    /// `[network]`.
    pub network: QNetConfig,
    /// `[replay]`.
    pub replay: ReplayConfig,
    /// `[train]`.
    pub train: TrainConfig,
    /// `[eval]`: how evaluations act (absent when the defaults, so that earlier jobs keep
    /// their ids).
    #[serde(default, skip_serializing_if = "EvalConfig::is_default")]
    pub eval: EvalConfig,
    /// `[cds]`: the CDS family's settings, for CDS jobs only (absent from the DQN family's
    /// settings, so their job ids do not depend on it).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub cds: Option<CdsConfig>,
}

/// A whole spec file (after layering).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Spec {
    /// Experiment name: results go to `<out>/<name>/`.
    pub name: String,
    /// Base specs this one extends (paths relative to this file), layered in order.
    pub extends: Option<Extends>,
    /// Methods to run, by the paper's names.
    pub methods: Vec<String>,
    /// Seeds per method and sweep point.
    pub seeds: Seeds,
    /// Base seed mixed into every job's seed.
    pub seed: u64,
    // The sections below repeat `Settings` field by field: `#[serde(flatten)]` would
    // silently disable `deny_unknown_fields`, and unknown keys must stay errors.
    /// `[task]`.
    pub task: TaskSpec,
    /// `[demos]`.
    pub demos: DemoSpec,
    /// `[loss]`: weights of Eq. 7 and the margin of Eq. 3.
    pub loss: LossWeights,
    /// `[network]`.
    pub network: QNetConfig,
    /// `[replay]`.
    pub replay: ReplayConfig,
    /// `[train]`.
    pub train: TrainConfig,
    /// `[eval]`: how evaluations act.
    pub eval: EvalConfig,
    /// `[cds]`: the CDS family's settings (used by the CDS methods only).
    pub cds: CdsConfig,
    /// Per-method overrides, e.g. `[overrides.DQAS] loss.sup = 5.0`.
    pub overrides: BTreeMap<String, toml::Table>,
    /// Sweep grid: `key.path = [values]` (cartesian product) and `[[sweep.zip]]`
    /// groups of equally long lists varied together.
    pub sweep: toml::Table,
}

impl Default for Spec {
    fn default() -> Self {
        Self {
            name: "experiment".into(),
            extends: None,
            methods: DqMethodName::PAPER
                .iter()
                .map(|m| m.as_str().to_string())
                .collect(),
            seeds: Seeds::Count(5),
            seed: 0,
            task: TaskSpec::default(),
            demos: DemoSpec::default(),
            loss: LossWeights::default(),
            network: QNetConfig::default(),
            replay: ReplayConfig::default(),
            train: TrainConfig::default(),
            eval: EvalConfig::default(),
            cds: CdsConfig::default(),
            overrides: BTreeMap::new(),
            sweep: toml::Table::new(),
        }
    }
}

impl Spec {
    /// The job settings of this spec for `method` (the `[cds]` table only for CDS).
    pub fn settings(&self, method: MethodName) -> Settings {
        Settings {
            task: self.task.resolved(),
            demos: self.demos.clone(),
            loss: self.loss,
            network: self.network,
            replay: self.replay,
            train: self.train.clone(),
            eval: self.eval,
            cds: matches!(method, MethodName::Cds(_)).then_some(self.cds),
        }
    }
}

impl Settings {
    /// Checks values that parse but make no sense; returns `(key, expected, found)`, one
    /// section at a time.
    pub fn check(&self) -> Vec<(String, String, String)> {
        let mut p = Problems::default();
        task_and_demos(self, &mut p);
        loss(&self.loss, &mut p);
        network(&self.network, &mut p);
        replay(&self.replay, &mut p);
        train(&self.train, &mut p);
        eval(self, &mut p);
        if let Some(c) = &self.cds {
            cds(c, &mut p);
        }
        p.bad
    }
}

/// "a positive number".
const POSITIVE: &str = "a positive number";

/// The problems [`Settings::check`] finds: `(key, expected, found)`.
#[derive(Default)]
struct Problems {
    bad: Vec<(String, String, String)>,
}

impl Problems {
    /// Records `key` unless `ok`.
    fn need(&mut self, ok: bool, key: &str, expected: &str, found: String) {
        if !ok {
            self.bad
                .push((key.to_string(), expected.to_string(), found));
        }
    }
}

/// `[task]` and `[demos]`.
fn task_and_demos(s: &Settings, p: &mut Problems) {
    for (key, expected, found) in s.task.check() {
        p.need(false, &key, &expected, found);
    }
    p.need(
        s.demos.episodes >= 10,
        "demos.episodes",
        "at least 10 episodes",
        s.demos.episodes.to_string(),
    );
}

/// `[loss]`.
fn loss(l: &LossWeights, p: &mut Problems) {
    for (k, v) in [
        ("loss.td", l.td),
        ("loss.sup", l.sup),
        ("loss.finetune_sup", l.finetune_sup.unwrap_or(0.0)),
        ("loss.l2", l.l2),
        ("loss.margin", l.margin),
    ] {
        p.need(v.is_finite() && v >= 0.0, k, "a number >= 0", v.to_string());
    }
}

/// `[network]`.
fn network(n: &QNetConfig, p: &mut Problems) {
    for (k, v) in [
        ("network.hidden", n.hidden),
        ("network.head_hidden", n.head_hidden),
    ] {
        p.need(v > 0, k, "at least 1", v.to_string());
    }
}

/// `[replay]`.
fn replay(r: &ReplayConfig, p: &mut Problems) {
    for (k, v) in [
        ("replay.capacity", r.capacity),
        ("replay.batch_size", r.batch_size),
    ] {
        p.need(v > 0, k, "at least 1", v.to_string());
    }
    p.need(
        (0.0..=1.0).contains(&r.alpha),
        "replay.alpha",
        "a number in [0, 1]",
        r.alpha.to_string(),
    );
    p.need(
        (0.0..=1.0).contains(&r.beta0),
        "replay.beta0",
        "a number in [0, 1]",
        r.beta0.to_string(),
    );
    p.need(
        r.eps_demo >= 0.0,
        "replay.eps_demo",
        "a number >= 0",
        r.eps_demo.to_string(),
    );
    p.need(
        r.eps_agent > 0.0,
        "replay.eps_agent",
        POSITIVE,
        r.eps_agent.to_string(),
    );
}

/// `[train]`.
fn train(tr: &TrainConfig, p: &mut Problems) {
    p.need(
        tr.gamma > 0.0 && tr.gamma <= 1.0,
        "train.gamma",
        "a number in (0, 1]",
        tr.gamma.to_string(),
    );
    p.need(
        tr.lr > 0.0 && tr.lr.is_finite(),
        "train.lr",
        POSITIVE,
        tr.lr.to_string(),
    );
    if let Some(lr) = tr.finetune_lr {
        p.need(
            lr > 0.0 && lr.is_finite(),
            "train.finetune_lr",
            POSITIVE,
            lr.to_string(),
        );
    }
    for (k, v) in [
        ("train.eval_every", tr.eval_every),
        ("train.update_every", tr.update_every),
        ("train.target_update", tr.target_update),
        ("train.parallel_envs", tr.parallel_envs),
    ] {
        p.need(v > 0, k, "at least 1", v.to_string());
    }
    for (k, v) in [
        ("train.epsilon_start", tr.epsilon_start),
        ("train.epsilon_end", tr.epsilon_end),
    ] {
        p.need(
            (0.0..=1.0).contains(&v),
            k,
            "a probability in [0, 1]",
            v.to_string(),
        );
    }
}

/// `[eval]`, which depends on the task.
fn eval(s: &Settings, p: &mut Problems) {
    p.need(
        (0.0..=1.0).contains(&s.eval.epsilon),
        "eval.epsilon",
        "a probability in [0, 1]",
        s.eval.epsilon.to_string(),
    );
    p.need(
        s.eval.states.is_target_test() || s.task.is_football(),
        "eval.states",
        "\"target_test\" for this task (chase's pre-training test split overlaps its target states)",
        "\"held_out\"".into(),
    );
    p.need(
        !s.eval.mirror || s.task.is_football(),
        "eval.mirror",
        "false for this task (only football's pitch is mirrored)",
        "true".into(),
    );
    p.need(
        s.eval.repeats > 0,
        "eval.repeats",
        "at least 1",
        s.eval.repeats.to_string(),
    );
}

/// `[cds]`.
fn cds(c: &CdsConfig, p: &mut Problems) {
    for (k, v) in [
        ("cds.hidden", c.hidden),
        ("cds.mixer_embed", c.mixer_embed),
        ("cds.hypernet_embed", c.hypernet_embed),
        ("cds.predictor_hidden", c.predictor_hidden),
        ("cds.target_update_episodes", c.target_update_episodes),
        ("cds.predictor_batch", c.predictor_batch),
        ("cds.predictor_every", c.predictor_every),
        ("cds.batch_episodes", c.batch_episodes),
        ("cds.update_every", c.update_every),
        ("cds.buffer_episodes", c.buffer_episodes),
    ] {
        p.need(v > 0, k, "at least 1", v.to_string());
    }
    p.need(
        c.gamma > 0.0 && c.gamma <= 1.0,
        "cds.gamma",
        "a number in (0, 1]",
        c.gamma.to_string(),
    );
    for (k, v) in [("cds.lr", c.lr), ("cds.predictor_lr", c.predictor_lr)] {
        p.need(v > 0.0 && v.is_finite(), k, POSITIVE, v.to_string());
    }
    for (k, v) in [
        ("cds.beta", c.beta),
        ("cds.beta1", c.beta1),
        ("cds.beta2", c.beta2),
        ("cds.head_l1", c.head_l1),
    ] {
        p.need(v.is_finite() && v >= 0.0, k, "a number >= 0", v.to_string());
    }
    for (k, v) in [
        ("cds.rms_eps", c.rms_eps),
        ("cds.grad_clip", c.grad_clip),
        ("cds.predictor_clip", c.predictor_clip),
    ] {
        p.need(v.is_finite() && v > 0.0, k, POSITIVE, v.to_string());
    }
    p.need(
        (0.0..1.0).contains(&c.rms_alpha),
        "cds.rms_alpha",
        "a number in [0, 1)",
        c.rms_alpha.to_string(),
    );
    p.need(
        (0.0..=1.0).contains(&c.priority_alpha),
        "cds.priority_alpha",
        "a number in [0, 1]",
        c.priority_alpha.to_string(),
    );
    for (k, v) in [
        ("cds.epsilon_start", c.epsilon_start),
        ("cds.epsilon_end", c.epsilon_end),
    ] {
        p.need(
            (0.0..=1.0).contains(&v),
            k,
            "a probability in [0, 1]",
            v.to_string(),
        );
    }
    if let Some(lr) = c.finetune_lr {
        p.need(
            lr > 0.0 && lr.is_finite(),
            "cds.finetune_lr",
            POSITIVE,
            lr.to_string(),
        );
    }
}
