//! History encoder (eq. 17) and future-guided encoder (eq. 18) of the graph interaction encoder.

use candle_core::{Module, Tensor};
use candle_nn::{linear, Linear, VarBuilder};

use crate::config::GimtpConfig;
use crate::dgcn::DgcnStack;
use crate::error::Result;

/// Eq. 17: H~_T = DGCNEnc_H(X), the history graph embedding (B, T, N, C_h).
#[derive(Debug, Clone)]
pub struct HistoryEncoder {
    dgcn: DgcnStack,
}

impl HistoryEncoder {
    /// Creates `hist_encoder.layers.*`.
    pub fn new(cfg: &GimtpConfig, vb: VarBuilder) -> Result<Self> {
        Ok(Self { dgcn: DgcnStack::new(cfg.in_features(), cfg.dgcn_hidden, cfg.n_supports(), vb)? })
    }

    /// Eq. 17 on normalised, masked features `x` (B, T, N, C).
    pub fn forward(&self, x: &Tensor, supports: &Tensor) -> Result<Tensor> {
        self.dgcn.forward(x, supports)
    }
}

/// Eq. 18: H~_F = DGCNEnc_F(X): a DGCN stack, then a learned map of the time axis T -> F.
/// A head reads the future states (x, y, vx, vy, normalised units) of every node from H~_F;
/// it is supervised by the beta * MSE term of eq. 36.
#[derive(Debug, Clone)]
pub struct FutureEncoder {
    dgcn: DgcnStack,
    time_map: Linear,
    state_head: Linear,
}

impl FutureEncoder {
    /// Creates `future_encoder.{layers.*, time_map, state_head}`.
    pub fn new(cfg: &GimtpConfig, vb: VarBuilder) -> Result<Self> {
        Ok(Self {
            dgcn: DgcnStack::new(cfg.in_features(), cfg.dgcn_hidden, cfg.n_supports(), vb.clone())?,
            time_map: linear(cfg.t_hist, cfg.f_fut, vb.pp("time_map"))?,
            state_head: linear(cfg.dgcn_hidden, 4, vb.pp("state_head"))?,
        })
    }

    /// Eq. 18. `present_now` (B, 1, N, 1) zeroes the nodes absent at step T. Returns H~_F
    /// (B, F, N, C_h) and the predicted future states (B, F, N, 4) in normalised units.
    pub fn forward(&self, x: &Tensor, supports: &Tensor, present_now: &Tensor) -> Result<(Tensor, Tensor)> {
        let h = self.dgcn.forward(x, supports)?; // (B, T, N, C)
        let h = h.permute((0, 2, 3, 1))?.contiguous()?; // (B, N, C, T)
        let h = self.time_map.forward(&h)?; // (B, N, C, F)
        let h_f = h.permute((0, 3, 1, 2))?.broadcast_mul(present_now)?; // (B, F, N, C)
        let states = self.state_head.forward(&h_f.contiguous()?)?;
        Ok((h_f, states))
    }
}

/// Eq. 19: H~ = [H~_T, H~_F] concatenated along the time axis.
pub fn concat_time(h_t: &Tensor, h_f: Option<&Tensor>) -> Result<Tensor> {
    Ok(match h_f {
        Some(h_f) => Tensor::cat(&[h_t, h_f], 1)?,
        None => h_t.clone(),
    })
}
