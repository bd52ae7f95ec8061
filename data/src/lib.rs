//! lanecast-data: the highway simulator, the highD and NGSIM readers, vehicle-group
//! samples (CS-LSTM protocol) with per-step intention labels, the train/val/test split
//! and the binary sample cache (read whole, streamed or memory-mapped).
//!
//! Every crate of lanecast shares the conventions of ARCHITECTURE.md: positions in metres
//! in the target-at-T frame (x driving direction, y positive to the left), node order,
//! intention and vehicle classes and the neighbour rule of `lanecast-vocab`.

pub mod cache;
mod csvutil;
pub mod error;
pub mod highd;
pub mod labels;
pub mod mapped;
pub mod ngsim;
pub mod preprocess;
pub mod samples;
pub mod sim;
pub mod split;
pub mod stats;
pub mod track;

pub use cache::{CacheHeader, CacheWriter, SampleCache, SampleCacheReader};
pub use error::DataError;
pub use labels::{LabelConfig, Lateral, Longitudinal};
pub use lanecast_vocab::{self as vocab, slot, N_NODES};
pub use mapped::MappedCache;
pub use samples::{extract_samples, for_each_sample, Sample, SampleConfig, FEATURES};
pub use split::Split;
pub use track::{Recording, Track, TrackPoint, VehicleClass};

/// Result type of this crate.
pub type Result<T, E = DataError> = std::result::Result<T, E>;
