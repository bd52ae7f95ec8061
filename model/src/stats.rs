//! Feature normalisation statistics (mean / std per input feature); they travel in the weights file.

use serde::{Deserialize, Serialize};

use crate::batch::{node_features, GroupInput};
use crate::config::{CONTINUOUS_FEATURES, IN_FEATURES};
use crate::error::{ModelError, Result};

/// Per-feature mean and standard deviation of the inputs (x, y, vx, vy, present, is_truck,
/// is_motorcycle). Only the four continuous features are estimated from data; the flags keep
/// mean 0 and std 1 so that an absent node stays exactly zero after normalisation and masking.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FeatureStats {
    /// Mean per feature.
    pub mean: Vec<f32>,
    /// Standard deviation per feature (> 0).
    pub std: Vec<f32>,
}

impl Default for FeatureStats {
    fn default() -> Self {
        Self { mean: vec![0.0; IN_FEATURES], std: vec![1.0; IN_FEATURES] }
    }
}

impl FeatureStats {
    /// Checks lengths and values.
    pub fn validate(&self) -> Result<()> {
        if self.mean.len() != IN_FEATURES || self.std.len() != IN_FEATURES {
            return Err(ModelError::Weights(format!(
                "feature stats need {IN_FEATURES} means and stds, found {} and {}",
                self.mean.len(),
                self.std.len()
            )));
        }
        if self.mean.iter().any(|m| !m.is_finite()) || self.std.iter().any(|s| !(s.is_finite() && *s > 0.0)) {
            return Err(ModelError::Weights("feature stats must be finite with std > 0".into()));
        }
        Ok(())
    }

    /// Mean and std of x, y, vx, vy over every present node-step of `groups`.
    pub fn from_groups(groups: &[GroupInput]) -> Self {
        let mut stats = Self::default();
        let mut sum = [0f64; CONTINUOUS_FEATURES];
        let mut sq = [0f64; CONTINUOUS_FEATURES];
        let mut n = 0f64;
        for node in groups.iter().flat_map(|g| g.history.iter().flatten()).filter(|n| n.present) {
            let f = node_features(node);
            for k in 0..CONTINUOUS_FEATURES {
                sum[k] += f64::from(f[k]);
                sq[k] += f64::from(f[k]) * f64::from(f[k]);
            }
            n += 1.0;
        }
        if n < 2.0 {
            return stats;
        }
        for k in 0..CONTINUOUS_FEATURES {
            let mean = sum[k] / n;
            let var = (sq[k] / n - mean * mean).max(0.0);
            stats.mean[k] = mean as f32;
            stats.std[k] = if var.sqrt() > 1e-3 { var.sqrt() as f32 } else { 1.0 };
        }
        stats
    }
}
