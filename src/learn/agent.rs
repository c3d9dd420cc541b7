//! One learning agent: online and target Q-networks, the optimiser, greedy action
//! selection and the update that applies a method's losses.

use super::losses::{action_supervision_loss, double_dqn_target, margin_loss, td_loss, total_loss};
use super::method::{Method, Supervision};
use super::qnet::{QNet, QNetConfig};
use super::replay::{Batch, NO_TARGET};
use burn::grad_clipping::GradientClippingConfig;
use burn::module::Module;
use burn::optim::{AdamConfig, GradientsParams, ModuleOptimizer};
use burn::tensor::{Device, Int, Tensor, TensorData};
use rand::Rng;

/// A loss or Q-value that is not finite: the job stops with this error.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("non-finite {term} ({value}) for agent {agent} at update {update}")]
pub struct NumericError {
    /// Which term: `td loss`, `supervised loss`, `l2 loss`, `Q-values`.
    pub term: &'static str,
    /// The offending value.
    pub value: f32,
    /// Learning agent index.
    pub agent: usize,
    /// Update counter of that agent.
    pub update: usize,
}

/// What one update measured.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct UpdateStats {
    /// TD loss (Eq. 2).
    pub td: f32,
    /// Supervised loss (Eq. 3 or 4/6), 0 without supervision.
    pub sup: f32,
    /// L2 term.
    pub l2: f32,
}

/// A learning agent.
pub struct Agent {
    index: usize,
    online: QNet,
    /// `online.valid()` as of the last update: acting and Double-DQN action selection.
    acting: QNet,
    target: QNet,
    optim: ModuleOptimizer,
    lr: f64,
    n_actions: usize,
    input_dim: usize,
    updates: usize,
    device: Device,
}

impl Agent {
    /// A new agent with freshly initialised networks (target = online).
    pub fn new<R: Rng>(
        index: usize,
        cfg: &QNetConfig,
        input_dim: usize,
        n_actions: usize,
        lr: f64,
        rng: &mut R,
    ) -> Self {
        let device = Device::flex();
        let online = QNet::new(cfg, input_dim, n_actions, rng, &device.clone().autodiff());
        let acting = online.valid();
        let optim = AdamConfig::new()
            .with_grad_clipping(Some(GradientClippingConfig::Norm(10.0)))
            .init();
        Self {
            index,
            target: acting.clone(),
            acting,
            online,
            optim,
            lr,
            n_actions,
            input_dim,
            updates: 0,
            device,
        }
    }

    /// Copies the online network into the target network (hard update).
    pub fn sync_target(&mut self) {
        self.target = self.acting.clone();
    }

    /// Q-values `[n, A]` (row-major) of the current online network for `n` inputs.
    pub fn q_values(&self, inputs: &[f32]) -> Vec<f32> {
        self.acting.q_values(inputs, self.input_dim)
    }

    /// Greedy actions (lowest index on ties) for `n` inputs.
    pub fn greedy(&self, inputs: &[f32]) -> Vec<usize> {
        self.acting.greedy(inputs, self.input_dim)
    }

    /// The network, for saving.
    pub fn network(&self) -> &QNet {
        &self.acting
    }

    /// One gradient step of `method`'s losses on agent `self.index`'s part of `batch`
    /// (row layout, see [`Batch`]). Returns the loss terms and, per row, the absolute TD
    /// error (for priorities; 0 on rows without a transition).
    pub fn update(
        &mut self,
        batch: &Batch,
        method: &Method,
        gamma: f32,
    ) -> Result<(UpdateStats, Vec<f32>), NumericError> {
        let k = self.index;
        let (m, d, a) = (batch.rows(), self.input_dim, self.n_actions);
        let rows = m - 1; // rows that can carry a transition (to the next row)
        let n = batch.transitions as f32;
        let ad = self.device.clone().autodiff();
        let plain = &self.device;
        let float =
            |v: &[f32]| Tensor::<1>::from_data(TensorData::new(v[..rows].to_vec(), [rows]), &ad);
        let int_col = |v: Vec<i64>| Tensor::<2, Int>::from_data(TensorData::new(v, [rows, 1]), &ad);

        // One pass of each network over all rows: Q(s_t) is row t, Q(s_{t+1}) row t + 1.
        let x = Tensor::<2>::from_data(TensorData::new(batch.inputs[k].clone(), [m, d]), &ad);
        let q_all = self.online.forward(x);
        let x_plain =
            Tensor::<2>::from_data(TensorData::new(batch.inputs[k].clone(), [m, d]), plain);
        let target_all = self.target.forward(x_plain).narrow(0, 1, rows);
        let target_next = Tensor::<2>::from_data(target_all.into_data(), &ad);
        let online_next = q_all.clone().detach().narrow(0, 1, rows);
        let y = double_dqn_target(
            online_next,
            target_next,
            float(&batch.rewards[k]),
            float(&batch.not_done),
            gamma,
        );

        let q = q_all.narrow(0, 0, rows);
        let actions = int_col(batch.actions[k][..rows].to_vec());
        let (td, td_err) = td_loss(q.clone(), actions, y, float(&batch.weights), n);
        let sup = match method.supervision {
            Supervision::None => None,
            kind => {
                let targets = &batch.targets[k][..rows];
                let has: Vec<f32> = targets
                    .iter()
                    .map(|&t| f32::from(u8::from(t != NO_TARGET)))
                    .collect();
                let n_expert: f32 = has.iter().sum();
                let idx: Vec<i64> = targets
                    .iter()
                    .map(|&t| if t == NO_TARGET { 0 } else { i64::from(t) })
                    .collect();
                let has = float(&has);
                Some(match kind {
                    Supervision::Margin => {
                        let mut onehot = vec![0.0f32; rows * a];
                        for (i, &t) in idx.iter().enumerate() {
                            onehot[i * a + t as usize] = 1.0;
                        }
                        let onehot =
                            Tensor::<2>::from_data(TensorData::new(onehot, [rows, a]), &ad);
                        margin_loss(
                            q.clone(),
                            int_col(idx),
                            onehot,
                            has,
                            n_expert,
                            method.weights.margin,
                        )
                    }
                    _ => action_supervision_loss(q.clone(), int_col(idx), has, n_expert),
                })
            }
        };
        let l2 = method.l2.then(|| self.online.squared_norm());
        let stats = UpdateStats {
            td: scalar(&td),
            sup: sup.as_ref().map_or(0.0, scalar),
            l2: l2.as_ref().map_or(0.0, scalar),
        };
        self.updates += 1;
        for (term, value) in [
            ("td loss", stats.td),
            ("supervised loss", stats.sup),
            ("l2 loss", stats.l2),
        ] {
            if !value.is_finite() {
                return Err(NumericError {
                    term,
                    value,
                    agent: k,
                    update: self.updates,
                });
            }
        }
        let loss = total_loss(td, sup, l2, &method.weights);
        let grads = GradientsParams::from_grads(loss.backward(), &self.online);
        self.online = self.optim.step(self.lr, self.online.clone(), grads);
        self.acting = self.online.valid();
        let abs_td = td_err
            .into_data()
            .try_into_vec::<f32>()
            .expect("f32")
            .iter()
            .map(|v| v.abs())
            .collect();
        Ok((stats, abs_td))
    }
}

fn scalar(t: &Tensor<1>) -> f32 {
    t.clone().into_scalar::<f32>()
}
