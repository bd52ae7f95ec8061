//! The default weights that `lanecastd` and `lanecast eval` use when given none.
//! How they were made (data, commands, seeds, evaluation) is in `weights/MODEL_CARD.md`.

use lanecast_model::{Gimtp, ModelError};

/// The shipped weights file, embedded in every binary that links this crate.
pub const DEFAULT_SAFETENSORS: &[u8] = include_bytes!("../default.safetensors");

/// The shipped model, ready for inference.
pub fn default_model() -> Result<Gimtp, ModelError> {
    Gimtp::from_safetensors_bytes(DEFAULT_SAFETENSORS)
}
