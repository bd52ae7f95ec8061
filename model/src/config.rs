//! Model configuration (`GimtpConfig`) with the paper preset (Table I) and a small preset.

use serde::{Deserialize, Serialize};

use crate::error::{ModelError, Result};

/// Number of base input features per node and step (see [`GimtpConfig::in_features`]).
///
/// `x, y, vx, vy` (target-at-T frame, metres and m/s), the presence flag, and two class flags
/// (`is_truck`, `is_motorcycle`). The class flags are the extra features: the adjacency already
/// uses the class through the mass (eq. 10), and trucks and motorcycles accelerate and change
/// lanes very differently from cars, so the encoder gets to see it too. Cars are (0, 0).
pub const IN_FEATURES: usize = 7;
/// Number of continuous features (x, y, vx, vy) that are normalised with the feature statistics.
pub const CONTINUOUS_FEATURES: usize = 4;
pub use lanecast_vocab::intention::{N_LATERAL, N_LONGITUDINAL, N_MODES};
pub use lanecast_vocab::N_NODES;

/// The architecture of the GIMTP network (candle-transformers style: sizes and switches only;
/// how it is trained lives in the trainer's options). Nodes per group ([`N_NODES`]) and the base
/// input features ([`IN_FEATURES`]) are constants of the model, not settings.
///
/// Weights files written before the loss weights moved out (their `config` carries `alpha`,
/// `beta`, `mse_warmup_epochs`, `n_nodes` and `in_features`) still load: unknown fields are
/// ignored.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GimtpConfig {
    /// History steps T (oldest first, the last one is the current step).
    pub t_hist: usize,
    /// Future steps F.
    pub f_fut: usize,
    /// Sampling period in seconds.
    pub dt: f32,
    /// Chebyshev order K of the diffusion (eq. 13 sums k = 1..K).
    pub cheb_k: usize,
    /// Width of every DGCN layer.
    pub dgcn_hidden: usize,
    /// Width of MLP_V (eq. 20).
    pub mlp_v: usize,
    /// Width of MLP_O (eq. 20).
    pub mlp_o: usize,
    /// Hidden width of LatMLP (eq. 21).
    pub lat_mlp: usize,
    /// Hidden width of LonMLP (eq. 22).
    pub lon_mlp: usize,
    /// GRU hidden size (eq. 29).
    pub gru_hidden: usize,
    /// Width of MLP_D1 (eq. 28).
    pub mlp_d1: usize,
    /// Hidden width of MLP_D2 (eq. 30).
    pub mlp_d2: usize,
    /// Ablation: plain GCN (one symmetric-normalised adjacency) instead of the DGCN.
    pub plain_gcn: bool,
    /// Ablation: drop the future-guided encoder (eq. 18); H~ = H~_T.
    pub no_future_encoder: bool,
    /// Ablation: plain mean over time instead of the W_map feature fusion (eq. 25-26).
    pub no_feature_fusion: bool,
    /// Decode the mean as a residual over the target's constant-velocity extrapolation.
    /// Not in the paper; it makes the network learn deviations from constant velocity.
    pub cv_residual: bool,
    /// Give the encoders each node's history roughness ([`crate::roughness`]) as one more
    /// input feature. Not in the paper. Left out of the JSON when off, so the files and config
    /// hashes written before it existed stay as they were.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub roughness_input: bool,
    /// Mass per vehicle class in kg: car, truck, motorcycle (eq. 10).
    pub mass_kg: [f32; 3],
    /// Smallest gap (m) used in the denominator of the risk force (eq. 9-10).
    pub pr_min_gap: f32,
    /// Clamp range of the decoded log-sigma.
    pub log_sigma_min: f32,
    /// Clamp range of the decoded log-sigma.
    pub log_sigma_max: f32,
}

impl GimtpConfig {
    /// The paper's Table I sizes: DGCN 256, MLP_V/MLP_O/LatMLP/LonMLP 256, GRU 128, MLP_D 128.
    pub fn paper() -> Self {
        Self {
            t_hist: 16,
            f_fut: 25,
            dt: 0.2,
            cheb_k: 2,
            dgcn_hidden: 256,
            mlp_v: 256,
            mlp_o: 256,
            lat_mlp: 256,
            lon_mlp: 256,
            gru_hidden: 128,
            mlp_d1: 128,
            mlp_d2: 128,
            plain_gcn: false,
            no_future_encoder: false,
            no_feature_fusion: false,
            cv_residual: true,
            roughness_input: false,
            mass_kg: [1500.0, 15000.0, 250.0],
            pr_min_gap: 1.0,
            log_sigma_min: -4.0,
            log_sigma_max: 5.0,
        }
    }

    /// A small preset for two-core serving: DGCN 32, MLPs 64, GRU 64, MLP_D 64 (batch-1 predict about 1.5 ms on one core).
    pub fn small() -> Self {
        Self {
            dgcn_hidden: 32,
            mlp_v: 64,
            mlp_o: 64,
            lat_mlp: 64,
            lon_mlp: 64,
            gru_hidden: 64,
            mlp_d1: 64,
            mlp_d2: 64,
            ..Self::paper()
        }
    }

    /// A mid-size preset between the two: DGCN 64, MLPs 128, GRU 128, MLP_D 128 (about four
    /// times the small preset's compute).
    pub fn mid() -> Self {
        Self {
            dgcn_hidden: 64,
            mlp_v: 128,
            mlp_o: 128,
            lat_mlp: 128,
            lon_mlp: 128,
            gru_hidden: 128,
            mlp_d1: 128,
            mlp_d2: 128,
            ..Self::paper()
        }
    }

    /// The preset called `name`: `small`, `mid` or `paper`.
    pub fn preset(name: &str) -> Option<Self> {
        match name {
            "small" => Some(Self::small()),
            "mid" => Some(Self::mid()),
            "paper" => Some(Self::paper()),
            _ => None,
        }
    }

    /// Input features per node and step: [`IN_FEATURES`], plus the roughness when enabled.
    pub fn in_features(&self) -> usize {
        IN_FEATURES + usize::from(self.roughness_input)
    }

    /// Number of adjacency supports per step: 2K for the DGCN, 1 for the plain GCN.
    pub fn n_supports(&self) -> usize {
        if self.plain_gcn {
            1
        } else {
            2 * self.cheb_k
        }
    }

    /// Length of the encoded time axis of H~ (eq. 19): T + F, or T without the future encoder.
    pub fn encoded_len(&self) -> usize {
        if self.no_future_encoder {
            self.t_hist
        } else {
            self.t_hist + self.f_fut
        }
    }

    /// Checks that the sizes are usable.
    pub fn validate(&self) -> Result<()> {
        let bad = |m: &str| Err(ModelError::Config(m.to_string()));
        if self.t_hist == 0 || self.f_fut == 0 || self.cheb_k == 0 {
            return bad("t_hist, f_fut and cheb_k must be positive");
        }
        let dims = [
            self.dgcn_hidden,
            self.mlp_v,
            self.mlp_o,
            self.lat_mlp,
            self.lon_mlp,
            self.gru_hidden,
            self.mlp_d1,
            self.mlp_d2,
        ];
        if dims.contains(&0) {
            return bad("every hidden size must be positive");
        }
        if !(self.dt.is_finite() && self.dt > 0.0) {
            return bad("dt must be positive");
        }
        if self.mass_kg.iter().any(|m| !(m.is_finite() && *m > 0.0)) {
            return bad("masses must be positive");
        }
        if !(self.pr_min_gap.is_finite() && self.pr_min_gap > 0.0) {
            return bad("pr_min_gap must be positive");
        }
        if self.log_sigma_min >= self.log_sigma_max
            || self.log_sigma_min.is_nan()
            || self.log_sigma_max.is_nan()
        {
            return bad("log_sigma_min must be below log_sigma_max");
        }
        Ok(())
    }

    /// The config as JSON (field order is the declaration order, so the text is stable).
    pub fn to_json(&self) -> String {
        serde_json::to_string(self).unwrap_or_default()
    }

    /// Stable 64-bit FNV-1a hash of the JSON text, for version reporting.
    pub fn config_hash(&self) -> u64 {
        fnv1a64(self.to_json().as_bytes())
    }
}

impl Default for GimtpConfig {
    fn default() -> Self {
        Self::small()
    }
}

/// 64-bit FNV-1a.
pub fn fnv1a64(bytes: &[u8]) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for b in bytes {
        h ^= u64::from(*b);
        h = h.wrapping_mul(0x0000_0100_0000_01b3);
    }
    h
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn presets_validate_and_hash_is_stable() {
        assert!(GimtpConfig::paper().validate().is_ok());
        assert!(GimtpConfig::small().validate().is_ok());
        assert_eq!(GimtpConfig::small().config_hash(), GimtpConfig::small().config_hash());
        assert_ne!(GimtpConfig::small().config_hash(), GimtpConfig::paper().config_hash());
        // FNV-1a reference value of the empty string.
        assert_eq!(fnv1a64(b""), 0xcbf2_9ce4_8422_2325);
        assert_eq!(fnv1a64(b"a"), 0xaf63_dc4c_8601_ec8c);
    }

    /// The `config` of weights written before the loss weights moved to the trainer.
    #[test]
    fn configs_with_the_old_training_fields_still_load() {
        let old = r#"{"t_hist":16,"f_fut":25,"dt":0.2,"n_nodes":9,"in_features":7,"cheb_k":2,
            "dgcn_hidden":32,"mlp_v":64,"mlp_o":64,"lat_mlp":64,"lon_mlp":64,"gru_hidden":64,
            "mlp_d1":64,"mlp_d2":64,"plain_gcn":false,"no_future_encoder":false,
            "no_feature_fusion":false,"cv_residual":true,"mass_kg":[1500.0,15000.0,250.0],
            "pr_min_gap":1.0,"log_sigma_min":-4.0,"log_sigma_max":5.0,"alpha":0.2,"beta":0.1,
            "mse_warmup_epochs":5}"#;
        let cfg: GimtpConfig = serde_json::from_str(old).expect("old config parses");
        assert_eq!(cfg, GimtpConfig::small());
    }
}
