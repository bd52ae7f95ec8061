//! lanecast-model: the GIMTP trajectory-prediction network (paper Section II) in candle.
//!
//! Module per component: [`graph`] (eq. 2-12), [`dgcn`] (eq. 13-16), [`encoder`] (eq. 17-19),
//! [`intention`] (eq. 20-22), [`fusion`] (eq. 23-26), [`decoder`] (eq. 27-30), [`loss`]
//! (eq. 31-36), [`model`] (the whole network and `predict`), [`weights`] (safetensors I/O).
//!
//! Threads: candle's CPU matmul (gemm) reads `RAYON_NUM_THREADS` on every call
//! (`candle_core::utils::get_num_threads`, no setter exists); with 1 it runs gemm with
//! `Parallelism::None`. [`force_single_thread`] sets that variable.

pub mod batch;
pub mod config;
pub mod cost;
pub mod decoder;
pub mod dgcn;
pub mod encoder;
pub mod error;
pub mod fusion;
pub mod graph;
pub mod intention;
pub mod loss;
pub mod model;
pub mod predictor;
pub mod roughness;
pub mod stats;
pub mod weights;

pub use batch::{
    build_batch, Batch, BatchTruth, Gaussian2, GroupInput, GroupPrediction, GroupTruth, IntentionOverride,
    ModePrediction,
};
pub use config::GimtpConfig;
pub use error::{ModelError, Result};
pub use graph::NodeState;
pub use loss::LossConfig;
pub use model::{ForwardMode, ForwardOutput, Gimtp};
pub use predictor::Predictor;
pub use stats::{FeatureStats, FeatureSums};

/// Makes candle's CPU matmuls single-threaded for this process by setting `RAYON_NUM_THREADS=1`,
/// which `candle_core::utils::get_num_threads` reads on every matmul. Call it at start-up,
/// before other threads exist (setting the environment is not thread-safe on every platform).
pub fn force_single_thread() {
    std::env::set_var("RAYON_NUM_THREADS", "1");
}
