//! Training and evaluation of GIMTP on `lanecast-data` samples: the glue between the
//! candle-free data crate and the model.

pub mod calibrate;
pub mod checkpoint;
pub mod convert;
pub mod eval;
pub mod init;
pub mod metrics;
pub mod optim;
pub mod source;
pub mod suite;
pub mod trainer;

pub use eval::{evaluate, evaluate_recordings, EvalOptions};
pub use metrics::{EvalReport, Evaluator};
pub use source::{CacheView, SampleSource};
pub use suite::{run_suite, simulated_sets, EvalSet, SetSource, SuiteReport};
pub use trainer::{train, TrainError, TrainEvent, TrainOptions, TrainSummary};
