//! Training losses (eq. 31-36) and the two-stage schedule.

use candle_core::{Tensor, D};
use candle_nn::ops::log_softmax;

use serde::{Deserialize, Serialize};

use crate::batch::Batch;
use crate::error::{ModelError, Result};
use crate::model::ForwardOutput;

/// ln(2 pi).
const LN_2PI: f64 = 1.837_877_066_409_345_5;

/// The weights and the schedule of eq. 36: how the network is trained, not what it is, so it
/// lives beside the trainer's options rather than in `GimtpConfig`. Missing fields take the
/// paper's values (Table I), so older records still parse.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct LossConfig {
    /// Weight of the intention cross-entropy (alpha of eq. 36).
    pub alpha: f32,
    /// Weight of the future-state MSE (beta of eq. 36).
    pub beta: f32,
    /// Epochs trained with the MSE before switching to the NLL (eq. 36).
    pub mse_warmup_epochs: usize,
    /// Weight of [`horizon_roughness`], the penalty that couples neighbouring future steps'
    /// parameters (not in the paper; 0 turns it off).
    pub horizon_smoothness: f32,
    /// Weights of the lateral classes (keep, left, right) in eq. 34's cross-entropy (not in the
    /// paper; all 1 is the paper's loss). Rare lane changes weighted up give the classifier
    /// their gradient; [`LossConfig::lateral_logit_offset`] then takes the weights back out of
    /// the saved classifier (logit adjustment), so it predicts the data's own prior.
    pub lateral_weights: [f32; 3],
}

impl Default for LossConfig {
    fn default() -> Self {
        Self {
            alpha: 0.2,
            beta: 0.1,
            mse_warmup_epochs: 5,
            horizon_smoothness: 1.0,
            lateral_weights: [1.0; 3],
        }
    }
}

impl LossConfig {
    /// What to add to the lateral logits of a model trained with `lateral_weights`: the
    /// weighted cross-entropy is minimised by q(c | x) proportional to w_c p(c | x), so
    /// subtracting ln w_c from the logits gives back p(c | x). Zeros for unit weights.
    pub fn lateral_logit_offset(&self) -> [f32; 3] {
        self.lateral_weights.map(|w| -w.ln())
    }

    /// The stage of eq. 36 that `epoch` (from 0) trains with.
    pub fn stage(&self, epoch: usize) -> Stage {
        if epoch < self.mse_warmup_epochs {
            Stage::Mse
        } else {
            Stage::Nll
        }
    }
}

/// The two stages of eq. 36.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Stage {
    /// The trajectory term is the MSE of eq. 31.
    Mse,
    /// The trajectory term is the NLL of eq. 35.
    Nll,
}

impl Stage {
    /// `mse` or `nll`.
    pub fn name(self) -> &'static str {
        match self {
            Stage::Mse => "mse",
            Stage::Nll => "nll",
        }
    }
}

/// The loss terms of one batch (scalars).
#[derive(Debug, Clone)]
pub struct LossParts {
    /// Eq. 31: MSE of the target trajectory (mean over steps of dx^2 + dy^2).
    pub mse: Tensor,
    /// Eq. 35: bivariate Gaussian NLL of the target trajectory (mean over steps).
    pub nll: Tensor,
    /// Eq. 34: intention cross-entropy, lateral + longitudinal, mean over steps.
    pub intention_ce: Tensor,
    /// The beta term of eq. 36: masked MSE of the predicted future states of all nodes
    /// (zero without the future-guided encoder).
    pub future_mse: Tensor,
}

fn split(traj: &Tensor, target: &Tensor) -> Result<(Tensor, Tensor, Tensor)> {
    let d = (target - traj.narrow(D::Minus1, 0, 2)?)?;
    Ok((d.narrow(D::Minus1, 0, 1)?, d.narrow(D::Minus1, 1, 1)?, traj.narrow(D::Minus1, 2, 3)?))
}

/// Eq. 31: mean over batch and steps of (mu_x - x)^2 + (mu_y - y)^2.
/// `traj` (B, F, 5), `target` (B, F, 2).
pub fn mse_traj(traj: &Tensor, target: &Tensor) -> Result<Tensor> {
    let (dx, dy, _) = split(traj, target)?;
    Ok((dx.sqr()? + dy.sqr()?)?.mean_all()?)
}

/// Eq. 35 per step, (B, F): the full bivariate Gaussian negative log-likelihood
/// `ln(2 pi sx sy sqrt(1 - rho^2)) + (dx^2/sx^2 + dy^2/sy^2 - 2 rho dx dy/(sx sy)) / (2 (1 - rho^2))`.
/// (The paper's typeset cross term, `dx dy / sx^2` without 2 rho, is a typo; this is the density.)
pub fn nll_per_step(traj: &Tensor, target: &Tensor) -> Result<Tensor> {
    let (dx, dy, rest) = split(traj, target)?;
    let sx = rest.narrow(D::Minus1, 0, 1)?;
    let sy = rest.narrow(D::Minus1, 1, 1)?;
    let rho = rest.narrow(D::Minus1, 2, 1)?;
    let one_m = (1.0 - rho.sqr()?)?;
    let zx = (&dx / &sx)?;
    let zy = (&dy / &sy)?;
    let quad = ((zx.sqr()? + zy.sqr()?)? - ((&rho * 2.0)? * (zx * zy)?)?)?;
    let log_norm = ((sx.log()? + sy.log()?)? + (one_m.log()? * 0.5)?)?;
    let nll = ((log_norm + LN_2PI)? + (quad / (one_m * 2.0)?)?)?;
    Ok(nll.squeeze(D::Minus1)?)
}

/// Eq. 35 reduced by the mean over batch and steps. (The paper sums over steps; the mean only
/// rescales the term by 1/F relative to alpha and beta and matches eq. 31's 1/F.)
pub fn nll_traj(traj: &Tensor, target: &Tensor) -> Result<Tensor> {
    Ok(nll_per_step(traj, target)?.mean_all()?)
}

/// Eq. 34 per step: cross-entropy of the logits (B, F, 3) against one-hot labels (B, F, 3),
/// averaged over batch and steps.
pub fn cross_entropy(logits: &Tensor, onehot: &Tensor) -> Result<Tensor> {
    let lp = log_softmax(logits, D::Minus1)?;
    Ok((lp * onehot)?.sum(D::Minus1)?.neg()?.mean_all()?)
}

/// [`cross_entropy`] with every step's term multiplied by the weight of its true class.
pub fn weighted_cross_entropy(logits: &Tensor, onehot: &Tensor, weights: &[f32; 3]) -> Result<Tensor> {
    if weights.iter().all(|&w| w == 1.0) {
        return cross_entropy(logits, onehot);
    }
    let lp = log_softmax(logits, D::Minus1)?;
    let per_step = (lp * onehot)?.sum(D::Minus1)?.neg()?;
    let w = onehot.broadcast_mul(&Tensor::new(weights, onehot.device())?)?.sum(D::Minus1)?;
    Ok((per_step * w)?.mean_all()?)
}

/// Masked MSE of future states: `pred`, `truth` (B, F, N, 4), `mask` (B, F, N); the mean over
/// the present node-steps and the 4 features.
pub fn future_state_mse(pred: &Tensor, truth: &Tensor, mask: &Tensor) -> Result<Tensor> {
    let sq = (pred - truth)?.sqr()?.sum(D::Minus1)?; // (B, F, N)
    let count = (mask.sum_all()?.to_scalar::<f32>()? * 4.0).max(1.0);
    Ok(((sq * mask)?.sum_all()? / f64::from(count))?)
}

/// All loss terms of a `ForwardMode::Train` output (pass 0 is the teacher-forced trajectory).
pub fn loss_parts(out: &ForwardOutput, batch: &Batch) -> Result<LossParts> {
    loss_parts_weighted(out, batch, &[1.0; 3])
}

/// [`loss_parts`] with the lateral cross-entropy weighted by class ([`LossConfig::lateral_weights`]).
pub fn loss_parts_weighted(
    out: &ForwardOutput,
    batch: &Batch,
    lateral_weights: &[f32; 3],
) -> Result<LossParts> {
    let truth = batch.truth.as_ref().ok_or_else(|| ModelError::Input("losses need ground truth".into()))?;
    let traj = out.traj.narrow(1, 0, 1)?.squeeze(1)?; // (B, F, 5)
    let m = truth.intentions.squeeze(1)?; // (B, F, 6)
    let ce = (weighted_cross_entropy(&out.lat_logits, &m.narrow(D::Minus1, 0, 3)?, lateral_weights)?
        + cross_entropy(&out.lon_logits, &m.narrow(D::Minus1, 3, 3)?)?)?;
    let future_mse = match &out.future_states {
        Some(p) => future_state_mse(p, &truth.future_states, &truth.future_mask)?,
        None => Tensor::zeros((), candle_core::DType::F32, out.traj.device())?,
    };
    Ok(LossParts {
        mse: mse_traj(&traj, &truth.future_target)?,
        nll: nll_traj(&traj, &truth.future_target)?,
        intention_ce: ce,
        future_mse,
    })
}

/// Eq. 36, the two-stage loss. `epoch` counts from 0: epochs `0..loss.mse_warmup_epochs` (the
/// paper's "epoch <= 5") use the MSE, later epochs the NLL; both add alpha * NLL_m + beta * MSE_F.
pub fn loss_for_epoch(loss: &LossConfig, parts: &LossParts, epoch: usize) -> Result<Tensor> {
    let traj = match loss.stage(epoch) {
        Stage::Mse => &parts.mse,
        Stage::Nll => &parts.nll,
    };
    let rest =
        ((&parts.intention_ce * f64::from(loss.alpha))? + (&parts.future_mse * f64::from(loss.beta))?)?;
    Ok((traj + rest)?)
}

/// The parameters with one slice per future step t', and the axis of t': the fusion weights
/// W_map (eq. 25), MLP_O's time map (eq. 20) and the future-guided encoder's time map (eq. 18).
pub const HORIZON_AXES: [(&str, usize); 5] = [
    ("fusion.w_map", 1),
    ("intention.mlp_o.time.weight", 0),
    ("intention.mlp_o.time.bias", 0),
    ("future_encoder.time_map.weight", 0),
    ("future_encoder.time_map.bias", 0),
];

/// How much the per-step parameters bend along the horizon: for each of [`HORIZON_AXES`] that
/// `params` holds, the squared second differences along t' summed over t' and averaged over
/// the other axes; the sum of those. Eq. 25 gives every future step its own fusion weights
/// with nothing tying neighbours together, so steps that the teacher-forced passes rarely
/// train drift apart and the mode trajectories jump; penalising this in the loss keeps the
/// inference graph as it is (the engine needs no change).
pub fn horizon_roughness(params: &[(String, Tensor)]) -> Result<Option<Tensor>> {
    let mut total: Option<Tensor> = None;
    for (name, t) in params {
        let Some(&(_, axis)) = HORIZON_AXES.iter().find(|(n, _)| n == name) else { continue };
        let f = t.dim(axis)?;
        if f < 3 {
            continue;
        }
        let d2 = ((t.narrow(axis, 2, f - 2)? - (t.narrow(axis, 1, f - 2)? * 2.0)?)?
            + t.narrow(axis, 0, f - 2)?)?;
        let per_line = (d2.sqr()?.sum_all()? / (t.elem_count() / f) as f64)?;
        total = Some(match total {
            Some(acc) => (acc + per_line)?,
            None => per_line,
        });
    }
    Ok(total)
}

/// The loss a training step minimises: eq. 36 for `epoch` plus `loss.horizon_smoothness`
/// times [`horizon_roughness`] of the model's parameters.
pub fn training_loss(
    loss: &LossConfig,
    parts: &LossParts,
    params: &[(String, Tensor)],
    epoch: usize,
) -> Result<Tensor> {
    let eq36 = loss_for_epoch(loss, parts, epoch)?;
    if loss.horizon_smoothness <= 0.0 {
        return Ok(eq36);
    }
    match horizon_roughness(params)? {
        Some(r) => Ok((eq36 + (r * f64::from(loss.horizon_smoothness))?)?),
        None => Ok(eq36),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use candle_core::Device;

    /// mu = (0, 0), target (1, 2), sx = 1, sy = 2, rho = 0.5:
    ///   dx = 1, dy = 2; dx^2/sx^2 = 1, dy^2/sy^2 = 1, 2 rho dx dy/(sx sy) = 2*0.5*2/2 = 1
    ///   quad = 1 + 1 - 1 = 1; 1 - rho^2 = 0.75; quad / (2 * 0.75) = 0.666667
    ///   ln(2 pi) = 1.837877, ln sx = 0, ln sy = 0.693147, 0.5 ln 0.75 = -0.143841
    ///   NLL = 1.837877 + 0.693147 - 0.143841 + 0.666667 = 3.053850
    #[test]
    fn nll_matches_hand_value() -> Result<()> {
        let dev = Device::Cpu;
        let traj = Tensor::new(&[[[0f32, 0.0, 1.0, 2.0, 0.5]]], &dev)?;
        let target = Tensor::new(&[[[1f32, 2.0]]], &dev)?;
        let v = nll_traj(&traj, &target)?.to_scalar::<f32>()?;
        assert!((v - 3.05385).abs() < 1e-5, "{v}");
        // Negative rho flips the cross term: quad = 3, 3/1.5 = 2 -> 1.837877+0.693147-0.143841+2 = 4.387183.
        let traj = Tensor::new(&[[[0f32, 0.0, 1.0, 2.0, -0.5]]], &dev)?;
        let v = nll_traj(&traj, &target)?.to_scalar::<f32>()?;
        assert!((v - 4.387183).abs() < 1e-5, "{v}");
        // MSE: (1 + 4) = 5.
        assert!((mse_traj(&traj, &target)?.to_scalar::<f32>()? - 5.0).abs() < 1e-6);
        Ok(())
    }

    /// A straight line along t' costs nothing; a step of height 1 in one of the 12 lines along
    /// t' of a (2, 5, 6) W_map costs (1^2 + 1^2) / 12: the step enters two second differences.
    #[test]
    fn roughness_sees_kinks_not_lines() -> Result<()> {
        let dev = Device::Cpu;
        let line: Vec<f32> = (0..60).map(|i| ((i / 6) % 5) as f32 * 0.3).collect();
        let line = Tensor::from_vec(line, (2, 5, 6), &dev)?;
        let r = horizon_roughness(&[("fusion.w_map".to_string(), line)])?.expect("w_map is horizon-indexed");
        assert!(r.to_scalar::<f32>()?.abs() < 1e-6);
        let mut step = vec![0f32; 60];
        for tp in 3..5 {
            step[tp * 6] = 1.0;
        }
        let step = Tensor::from_vec(step, (2, 5, 6), &dev)?;
        let r = horizon_roughness(&[("fusion.w_map".to_string(), step.clone())])?.expect("w_map");
        assert!((r.to_scalar::<f32>()? - 2.0 / 12.0).abs() < 1e-6, "{r}");
        assert!(horizon_roughness(&[("decoder.mlp_d1.weight".to_string(), step)])?.is_none());
        Ok(())
    }

    /// Weighted: every step's term times its class weight; the logit offset undoes the tilt
    /// that the weights give the minimiser.
    #[test]
    fn weighted_cross_entropy_weighs_each_step_by_its_class() -> Result<()> {
        let dev = Device::Cpu;
        let logits = Tensor::zeros((1, 2, 3), candle_core::DType::F32, &dev)?;
        let onehot = Tensor::new(&[[[1f32, 0.0, 0.0], [0.0, 1.0, 0.0]]], &dev)?;
        let w = [1.0, 4.0, 2.0];
        let v = weighted_cross_entropy(&logits, &onehot, &w)?.to_scalar::<f32>()?;
        assert!((v - 1.098612 * (1.0 + 4.0) / 2.0).abs() < 1e-5, "{v}");
        assert_eq!(weighted_cross_entropy(&logits, &onehot, &[1.0; 3])?.to_scalar::<f32>()?, {
            cross_entropy(&logits, &onehot)?.to_scalar::<f32>()?
        });
        // The weighted minimiser for p = (0.9, 0.08, 0.02) is proportional to w p; adding the
        // offset to its logits gives p back.
        let p = [0.9f32, 0.08, 0.02];
        let q: Vec<f32> = p.iter().zip(w).map(|(p, w)| p * w).collect();
        let cfg = LossConfig { lateral_weights: w, ..LossConfig::default() };
        let adjusted: Vec<f32> = q.iter().zip(cfg.lateral_logit_offset()).map(|(q, o)| q.ln() + o).collect();
        let z: f32 = adjusted.iter().map(|a| a.exp()).sum();
        for (a, p) in adjusted.iter().zip(p) {
            assert!((a.exp() / z - p).abs() < 1e-6);
        }
        Ok(())
    }

    /// Uniform logits: CE = ln 3 = 1.098612 per axis.
    #[test]
    fn cross_entropy_uniform() -> Result<()> {
        let dev = Device::Cpu;
        let logits = Tensor::zeros((2, 4, 3), candle_core::DType::F32, &dev)?;
        let onehot = Tensor::new(&[1f32, 0.0, 0.0], &dev)?.broadcast_as((2, 4, 3))?.contiguous()?;
        let v = cross_entropy(&logits, &onehot)?.to_scalar::<f32>()?;
        assert!((v - 1.098612).abs() < 1e-5);
        Ok(())
    }
}
