//! Training and evaluation of GIMTP on `lanecast-data` samples: the glue between the
//! candle-free data crate and the model.

pub mod convert;
pub mod eval;
pub mod metrics;
pub mod trainer;

pub use eval::evaluate;
pub use metrics::{EvalReport, Evaluator};
pub use trainer::{train, TrainError, TrainOptions, TrainSummary};
