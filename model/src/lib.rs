//! lanecast-model: the GIMTP trajectory-prediction network (paper Section II) in candle.

pub mod config;
pub mod error;
pub mod graph;

pub use config::GimtpConfig;
pub use error::{ModelError, Result};
pub use graph::NodeState;
