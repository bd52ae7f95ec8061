//! Intention-specific feature fusion (eq. 23-26).

use candle_core::Tensor;
use candle_nn::{ops::softmax, Init, VarBuilder};

use crate::config::GimtpConfig;
use crate::error::Result;

/// Number of intention channels of M: 3 lateral + 3 longitudinal.
pub const M_CHANNELS: usize = 6;

/// W_map in R^{(T+F) x F x 6} (eq. 24-25): the fusion weights u^m_{t,t'} of the six intentions.
#[derive(Debug, Clone)]
pub struct FeatureFusion {
    w_map: Tensor,
}

impl FeatureFusion {
    /// Creates `fusion.w_map` of shape (L, F, 6), L = T+F (or T without the future encoder).
    pub fn new(cfg: &GimtpConfig, vb: VarBuilder) -> Result<Self> {
        let shape = (cfg.encoded_len(), cfg.f_fut, M_CHANNELS);
        Ok(Self { w_map: vb.get_with_hints(shape, "w_map", Init::Uniform { lo: -0.1, up: 0.1 })? })
    }

    /// Eq. 25: W_hid = softmax over the source-time axis of W_map . M.
    ///
    /// `m` is (B, P, F, 6): for each group and decode pass the intention vector of each target
    /// step t'. W_hid[t, t'] = softmax_t(sum_m W_map[t, t', m] M[m, t']), computed as one batched
    /// matmul over t'. Returns (B, P*F, L): row (p, t') holds the weights over source steps t.
    pub fn weights(&self, m: &Tensor) -> Result<Tensor> {
        let (b, p, f, c) = m.dims4()?;
        let w = self.w_map.permute((1, 0, 2))?.contiguous()?; // (F, L, 6)
        let mm = m.permute((2, 3, 0, 1))?.contiguous()?.reshape((f, c, b * p))?; // (F, 6, B*P)
        let logits = w.matmul(&mm)?; // (F, L, B*P)
        let w_hid = softmax(&logits, 1)?;
        let l = w_hid.dim(1)?;
        Ok(w_hid.permute((2, 0, 1))?.contiguous()?.reshape((b, p * f, l))?)
    }

    /// Eq. 26: H_dec = W_hid . H~, applied to `h` (B, L, D): returns (B, P*F, D).
    ///
    /// The decoder hands in H~ already multiplied by the H~-columns of MLP_D1 (D = MLP_D1 width
    /// instead of N*C_h): since the W_hid rows sum to 1 and MLP_D1 starts with a linear map, the
    /// result is exactly MLP_D1's pre-activation of eq. 28, at a fraction of the cost.
    pub fn forward(&self, m: &Tensor, h: &Tensor) -> Result<Tensor> {
        Ok(self.weights(m)?.matmul(h)?)
    }
}

/// The `no_feature_fusion` ablation: a plain mean of `h` (B, L, D) over time, repeated for every
/// pass and step: (B, P*F, D).
pub fn mean_over_time(h: &Tensor, passes: usize, f_fut: usize) -> Result<Tensor> {
    let (b, _, d) = h.dims3()?;
    Ok(h.mean_keepdim(1)?.broadcast_as((b, passes * f_fut, d))?.contiguous()?)
}
