//! The CDS family (Li et al., NeurIPS 2021, "Celebrating Diversity in Shared Multi-Agent
//! RL"; public code lich14/CDS, its `CDS_GRF` QMIX variant): a recurrent agent network
//! shared by all agents with one linear head per agent ([`agent`]) around a GRU ([`gru`]), a QMIX mixer
//! ([`mixer`]), the two observation predictors ([`predictor`]), the intrinsic reward
//! ([`intrinsic`]), its losses ([`losses`]), the learner ([`learner`]), its settings
//! ([`config`]), its episode batches ([`batch`]) and its place in the training loop
//! ([`family`]). The paper's demonstration variants (CDS+fD, +fAD, +AS, +AAS) add the DQN
//! family's supervised losses to each agent's Q-values ([`method`]).

pub mod agent;
pub mod batch;
pub mod config;
pub mod dense;
pub mod family;
pub mod gru;
pub mod intrinsic;
pub mod learner;
pub mod losses;
pub mod method;
pub mod mixer;
pub mod predictor;
pub mod predictor_fit;
