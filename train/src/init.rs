//! The weights a fine-tuning run starts from (`lanecast train --init`): a weights file's
//! parameters, feature statistics and provenance, its network checked against the requested one.

use std::path::{Path, PathBuf};

use candle_nn::VarMap;
use lanecast_model::config::fnv1a64;
use lanecast_model::weights::read_metadata;
use lanecast_model::{Gimtp, GimtpConfig};

use crate::checkpoint::first_difference_in;
use crate::trainer::TrainError;

/// A weights file read once: the run's network is the file's.
#[derive(Debug)]
pub struct InitWeights {
    path: PathBuf,
    bytes: Vec<u8>,
    pub config: GimtpConfig,
    /// FNV-1a of the file's bytes: the run identity holds it, so a resume notices another file.
    pub fingerprint: String,
}

impl InitWeights {
    /// Reads `path` and checks it holds the `requested` network. The log-sigma clamps are the
    /// file's: a sigma calibration moves them along with the weights it scales. A request for
    /// the roughness input widens a file without it (zero weights: the same predictions).
    pub fn read(path: &Path, requested: &GimtpConfig) -> Result<Self, TrainError> {
        let bytes = std::fs::read(path)
            .map_err(|source| TrainError::Io { path: path.display().to_string(), source })?;
        let named = |e: &dyn std::fmt::Display| TrainError::Setup(format!("--init {}: {e}", path.display()));
        let config = read_metadata(&bytes).map_err(|e| named(&e))?.config;
        let fingerprint = format!("{:016x}", fnv1a64(&bytes));
        if config.roughness_input && !requested.roughness_input {
            return Err(named(
                &"the file's network reads the roughness input: ask for it (--roughness-input)",
            ));
        }
        let widen = requested.roughness_input && !config.roughness_input;
        let want = GimtpConfig {
            log_sigma_min: config.log_sigma_min,
            log_sigma_max: config.log_sigma_max,
            roughness_input: config.roughness_input,
            ..requested.clone()
        };
        if let Some(d) = first_difference_in("the file", &config, &want) {
            return Err(named(&format!("not the network asked for: {d}")));
        }
        if !widen {
            return Ok(Self { path: path.to_path_buf(), fingerprint, bytes, config });
        }
        // The file's network, extended by the roughness input with zero weights.
        let widened = Gimtp::from_safetensors_bytes(&bytes)
            .and_then(|m| m.with_roughness_input())
            .and_then(|m| m.to_safetensors_bytes(&Default::default()))
            .map_err(|e| named(&e))?;
        Ok(Self {
            path: path.to_path_buf(),
            fingerprint,
            bytes: widened,
            config: GimtpConfig { roughness_input: true, ..config },
        })
    }

    /// The file's model with every parameter a `Var` of the (empty) `varmap`.
    pub fn trainable(&self, varmap: &VarMap) -> Result<Gimtp, TrainError> {
        Gimtp::from_safetensors_bytes_trainable(&self.bytes, varmap)
            .map_err(|e| TrainError::Setup(format!("--init {}: {e}", self.path.display())))
    }

    /// What the provenance of the run's checkpoints says about it.
    pub fn describe(&self) -> String {
        format!("{} (fnv1a64 {})", self.path.display(), self.fingerprint)
    }
}
