//! The CDS family's settings, with the public code's defaults (lich14/CDS, `CDS_GRF`:
//! `CDS_QMIX.yaml`, pymarl's `default.yaml`, the football scenarios' `batch_size: 8`, and
//! `run.py`'s buffers).

pub use crate::learn::replay::NewPriority;
use serde::{Deserialize, Serialize};

/// Which episodes the observation predictors train on between updates.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PredictorSample {
    /// `batch_episodes` episodes drawn uniformly from replay (the code's `ifon_sample:
    /// False`, `buffer.sample(batch_size)`).
    #[default]
    Uniform,
    /// The `predictor_every` latest agent episodes (the code's `ifon_sample: True`).
    Latest,
}

/// Every setting of a CDS learner. Missing keys take the public code's values.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CdsConfig {
    /// GRU width of the agent network (`rnn_hidden_dim`), also the width of `fc1`.
    pub hidden: usize,
    /// QMIX mixing embedding (`mixing_embed_dim`).
    pub mixer_embed: usize,
    /// Hidden width of the two-layer hypernetworks (`hypernet_embed`).
    pub hypernet_embed: usize,
    /// Hidden width of the observation predictors (`predict_net_dim`).
    pub predictor_hidden: usize,
    /// Discount.
    pub gamma: f32,
    /// Weight of the intrinsic reward in the TD target (`beta`).
    pub beta: f32,
    /// Weight of `log q(o'|., id)` in the observation term and inverse temperature of the
    /// agent's own policy in the policy term (`beta1`).
    pub beta1: f32,
    /// Weight of the policy (KL) term (`beta2`).
    pub beta2: f32,
    /// Weight of the mean absolute per-agent head output in the loss.
    pub head_l1: f32,
    /// RMSprop learning rate of the agent network and the mixer.
    pub lr: f64,
    /// RMSprop smoothing constant (`optim_alpha`).
    pub rms_alpha: f32,
    /// RMSprop epsilon (`optim_eps`).
    pub rms_eps: f32,
    /// Global gradient-norm clip of the agent network and the mixer together.
    pub grad_clip: f32,
    /// Target networks (agent, mixer, predictors) are copied every this many updates
    /// (pymarl's episodes, see [`Self::update_every`]).
    pub target_update_episodes: usize,
    /// Adam learning rate of each predictor.
    pub predictor_lr: f64,
    /// Gradient-norm clip of each predictor.
    pub predictor_clip: f32,
    /// Transitions per predictor minibatch.
    pub predictor_batch: usize,
    /// Passes over a batch's transitions per predictor training call (`predict_epoch`).
    pub predictor_epochs: usize,
    /// Predictors are trained every this many updates (`on_policy_batch` episodes), on
    /// as many of the latest episodes (on the update's batch in pre-training).
    pub predictor_every: usize,
    /// Episodes per update (`batch_size`).
    pub batch_episodes: usize,
    /// Target steps per update. pymarl trains once per episode; here an update stands
    /// for an episode (the target copy and the predictors count updates), made every
    /// this many steps so that the cost does not follow the episodes' lengths.
    pub update_every: usize,
    /// Agent episodes kept in replay (`buffer_size`); demonstrations are kept in addition.
    pub buffer_episodes: usize,
    /// Priority exponent of the episode replay: episodes are drawn with probability
    /// proportional to their mean squared TD error to this power (the code's `alpha`).
    pub priority_alpha: f64,
    /// Priority of a newly stored agent episode.
    pub new_priority: NewPriority,
    /// No update before replay holds this many agent episodes (`burn_in_period`).
    pub burn_in_episodes: usize,
    /// Which episodes the predictors train on in target training.
    pub predictor_sample: PredictorSample,
    /// Exploration of target training: epsilon from `epsilon_start` to `epsilon_end`
    /// over `epsilon_decay_steps` target steps (the code's `epsilon_start`,
    /// `epsilon_finish`, `epsilon_anneal_time`); `[train]`'s apply to the DQN family.
    pub epsilon_start: f64,
    /// Final epsilon.
    pub epsilon_end: f64,
    /// Target steps of the linear decay.
    pub epsilon_decay_steps: usize,
    /// RMSprop learning rate in target training when the method was pre-trained on
    /// demonstrations (`lr` when unset; the public code has no pre-training).
    pub finetune_lr: Option<f64>,
}

impl Default for CdsConfig {
    fn default() -> Self {
        Self {
            hidden: 64,
            mixer_embed: 32,
            hypernet_embed: 64,
            predictor_hidden: 128,
            gamma: 0.99,
            beta: 0.05,
            beta1: 0.5,
            beta2: 1.0,
            head_l1: 0.1,
            lr: 5e-4,
            rms_alpha: 0.99,
            rms_eps: 1e-5,
            grad_clip: 10.0,
            target_update_episodes: 200,
            predictor_lr: 3e-4,
            predictor_clip: 1.0,
            predictor_batch: 256,
            predictor_epochs: 25,
            predictor_every: 16,
            batch_episodes: 8,
            update_every: 85,
            buffer_episodes: 5000,
            priority_alpha: 0.3,
            new_priority: NewPriority::One,
            burn_in_episodes: 32,
            predictor_sample: PredictorSample::Uniform,
            epsilon_start: 1.0,
            epsilon_end: 0.05,
            epsilon_decay_steps: 50_000,
            finetune_lr: None,
        }
    }
}
