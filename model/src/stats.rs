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
        let mut sums = FeatureSums::default();
        groups.iter().for_each(|g| sums.add(g));
        sums.stats()
    }
}

/// The running sums behind [`FeatureStats::from_groups`], one group at a time: for training
/// sets that are never all in memory. Adding the same groups in the same order gives the same
/// bits as `from_groups`.
#[derive(Debug, Clone, Default)]
pub struct FeatureSums {
    sum: [f64; CONTINUOUS_FEATURES],
    sq: [f64; CONTINUOUS_FEATURES],
    n: f64,
}

impl FeatureSums {
    pub fn add(&mut self, group: &GroupInput) {
        for node in group.history.iter().flatten().filter(|n| n.present) {
            let f = node_features(node);
            for (k, v) in f.iter().take(CONTINUOUS_FEATURES).map(|&v| f64::from(v)).enumerate() {
                self.sum[k] += v;
                self.sq[k] += v * v;
            }
            self.n += 1.0;
        }
    }

    /// The statistics of the groups added so far (the defaults below two present node-steps).
    pub fn stats(&self) -> FeatureStats {
        let mut stats = FeatureStats::default();
        if self.n < 2.0 {
            return stats;
        }
        for k in 0..CONTINUOUS_FEATURES {
            let mean = self.sum[k] / self.n;
            let var = (self.sq[k] / self.n - mean * mean).max(0.0);
            stats.mean[k] = mean as f32;
            stats.std[k] = if var.sqrt() > 1e-3 { var.sqrt() as f32 } else { 1.0 };
        }
        stats
    }
}
