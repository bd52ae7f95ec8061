//! Inference inputs and outputs, ground truth, and the tensor [`Batch`] built from them.

use candle_core::{Device, Tensor};

use lanecast_vocab::intention::mode_classes;
use lanecast_vocab::VehicleClass;

use crate::config::{
    GimtpConfig, CONTINUOUS_FEATURES, IN_FEATURES, N_LATERAL, N_LONGITUDINAL, N_MODES, N_NODES,
};
use crate::error::{ModelError, Result};
use crate::fusion::M_CHANNELS;
use crate::graph::{build_supports, NodeState};
use crate::roughness::history_roughness;

/// One vehicle group to predict.
#[derive(Debug, Clone)]
pub struct GroupInput {
    /// `cfg.t_hist` steps, oldest first, target-at-T frame.
    pub history: Vec<[NodeState; N_NODES]>,
    /// A what-if intention sequence for the fused trajectory (the paper's manual adjustment).
    pub intention_override: Option<IntentionOverride>,
}

/// Per-step intention probabilities (`cfg.f_fut` steps each; one-hot for a hard choice).
#[derive(Debug, Clone)]
pub struct IntentionOverride {
    /// Lateral: keep, left, right.
    pub lateral: Vec<[f32; 3]>,
    /// Longitudinal: constant, accelerate, decelerate.
    pub longitudinal: Vec<[f32; 3]>,
}

/// A bivariate Gaussian over the target position at one future step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Gaussian2 {
    /// Mean (x, y) in metres.
    pub mu: [f32; 2],
    /// Standard deviations (x, y) in metres, > 0.
    pub sigma: [f32; 2],
    /// Correlation coefficient, |rho| < 1.
    pub rho: f32,
}

/// The trajectory under one (lateral, longitudinal) intention mode.
#[derive(Debug, Clone)]
pub struct ModePrediction {
    /// Lateral class.
    pub lateral: usize,
    /// Longitudinal class.
    pub longitudinal: usize,
    /// Mean over the future steps of P_lat(t) * P_lon(t); sums to 1 over the 9 modes.
    pub probability: f32,
    /// One Gaussian per future step.
    pub trajectory: Vec<Gaussian2>,
}

/// Everything predicted for one group.
#[derive(Debug, Clone)]
pub struct GroupPrediction {
    /// P(lateral) per future step.
    pub lateral: Vec<[f32; 3]>,
    /// P(longitudinal) per future step.
    pub longitudinal: Vec<[f32; 3]>,
    /// The fused trajectory (M = predicted probabilities, or the override).
    pub fused: Vec<Gaussian2>,
    /// 9 modes, index 3 * lat + lon.
    pub modes: Vec<ModePrediction>,
    /// Predicted (x, y, vx, vy) of every node per future step (empty without the future encoder).
    pub future_states: Vec<[[f32; 4]; N_NODES]>,
    /// The adjacency A at the current step T.
    pub interaction_history: [[f32; N_NODES]; N_NODES],
    /// The adjacency of the predicted future states, averaged over the F steps.
    pub interaction_future: [[f32; N_NODES]; N_NODES],
}

/// Ground truth of one group, for training.
#[derive(Debug, Clone)]
pub struct GroupTruth {
    /// Target position per future step.
    pub future_target: Vec<[f32; 2]>,
    /// (x, y, vx, vy) of every node per future step.
    pub future_states: Vec<[[f32; 4]; N_NODES]>,
    /// Which nodes are known per future step.
    pub future_present: Vec<[bool; N_NODES]>,
    /// Lateral class per future step.
    pub lateral: Vec<u8>,
    /// Longitudinal class per future step.
    pub longitudinal: Vec<u8>,
}

/// Tensors of the ground truth (see [`GroupTruth`]).
#[derive(Debug, Clone)]
pub struct BatchTruth {
    /// (B, F, 2).
    pub future_target: Tensor,
    /// (B, F, N, 4).
    pub future_states: Tensor,
    /// (B, F, N) in {0, 1}.
    pub future_mask: Tensor,
    /// (B, F) u32.
    pub lateral: Tensor,
    /// (B, F) u32.
    pub longitudinal: Tensor,
    /// (B, 1, F, 6): the true intentions one-hot, the teacher-forced M.
    pub intentions: Tensor,
}

/// Network inputs as tensors.
#[derive(Debug, Clone)]
pub struct Batch {
    /// Raw features (B, T, N, C): x, y, vx, vy, present, is_truck, is_motorcycle, and the
    /// history's roughness when the config asks for it (`cfg.in_features()` in all).
    pub features: Tensor,
    /// Presence (B, T, N, 1).
    pub mask: Tensor,
    /// Supports (B*T, S*N, N): the S matrices of each step stacked row-wise.
    pub supports: Tensor,
    /// Target velocity at step T (B, 2).
    pub target_vel: Tensor,
    /// Override intentions (B, F, 6) (zeros where none).
    pub override_m: Tensor,
    /// 1 where the group has an override (B, 1, 1).
    pub has_override: Tensor,
    /// Ground truth, when built for training.
    pub truth: Option<BatchTruth>,
}

fn finite(v: &[f32]) -> bool {
    v.iter().all(|x| x.is_finite())
}

/// Checks one group's shapes and values against the config.
pub fn validate_group(cfg: &GimtpConfig, g: &GroupInput) -> Result<()> {
    let err = |m: String| Err(ModelError::Input(m));
    if g.history.len() != cfg.t_hist {
        return err(format!(
            "history has {} steps, the model needs t_hist = {}",
            g.history.len(),
            cfg.t_hist
        ));
    }
    // The frame's origin, the constant-velocity residual and the future encoder's mask all
    // start from the target at T.
    if !g.history[cfg.t_hist - 1][0].present {
        return err(format!(
            "the target (node 0) is absent at the current step (history step {}): a group needs its target at T",
            cfg.t_hist - 1
        ));
    }
    for (t, step) in g.history.iter().enumerate() {
        for (i, n) in step.iter().enumerate() {
            if VehicleClass::from_index(n.class).is_none() {
                return err(format!(
                    "step {t} node {i}: vehicle class {} is not one of {:?} (0..{})",
                    n.class,
                    VehicleClass::NAMES,
                    VehicleClass::ALL.len()
                ));
            }
            if n.present && !finite(&[n.pos.x, n.pos.y, n.vel.x, n.vel.y]) {
                return err(format!("step {t} node {i}: non-finite position or velocity"));
            }
        }
    }
    if let Some(o) = &g.intention_override {
        for (name, v) in [("lateral", &o.lateral), ("longitudinal", &o.longitudinal)] {
            if v.len() != cfg.f_fut {
                return err(format!(
                    "{name} override has {} steps, the model needs f_fut = {}",
                    v.len(),
                    cfg.f_fut
                ));
            }
            if v.iter().any(|p| !finite(p) || p.iter().any(|x| *x < 0.0)) {
                return err(format!("{name} override holds negative or non-finite probabilities"));
            }
        }
    }
    Ok(())
}

/// Node features of one node-step (absent nodes are all zero).
pub fn node_features(n: &NodeState) -> [f32; IN_FEATURES] {
    if !n.present {
        return [0.0; IN_FEATURES];
    }
    let flag = |b: bool| if b { 1.0 } else { 0.0 };
    [n.pos.x, n.pos.y, n.vel.x, n.vel.y, 1.0, flag(n.class == 1), flag(n.class == 2)]
}

fn check_truth(cfg: &GimtpConfig, t: &GroupTruth) -> Result<()> {
    let f = cfg.f_fut;
    let lens = [
        t.future_target.len(),
        t.future_states.len(),
        t.future_present.len(),
        t.lateral.len(),
        t.longitudinal.len(),
    ];
    if lens.iter().any(|l| *l != f) {
        return Err(ModelError::Input(format!(
            "ground truth needs f_fut = {f} steps everywhere, got {lens:?}"
        )));
    }
    if t.lateral.iter().any(|c| usize::from(*c) >= N_LATERAL)
        || t.longitudinal.iter().any(|c| usize::from(*c) >= N_LONGITUDINAL)
    {
        return Err(ModelError::Input(format!(
            "intention labels must be below {N_LATERAL} (lateral) and {N_LONGITUDINAL} (longitudinal)"
        )));
    }
    Ok(())
}

/// Builds the tensors of the ground truth.
pub fn build_truth(cfg: &GimtpConfig, truths: &[GroupTruth], dev: &Device) -> Result<BatchTruth> {
    let (b, f) = (truths.len(), cfg.f_fut);
    let mut target = Vec::with_capacity(b * f * 2);
    let mut states = Vec::with_capacity(b * f * N_NODES * 4);
    let mut mask = Vec::with_capacity(b * f * N_NODES);
    let (mut lat, mut lon) = (Vec::with_capacity(b * f), Vec::with_capacity(b * f));
    let mut onehot = vec![0f32; b * f * M_CHANNELS];
    for (gi, t) in truths.iter().enumerate() {
        check_truth(cfg, t)?;
        for s in 0..f {
            target.extend(t.future_target[s]);
            for n in 0..N_NODES {
                let on = t.future_present[s][n];
                states.extend(if on { t.future_states[s][n] } else { [0.0; 4] });
                mask.push(if on { 1.0f32 } else { 0.0 });
            }
            lat.push(u32::from(t.lateral[s]));
            lon.push(u32::from(t.longitudinal[s]));
            let base = (gi * f + s) * M_CHANNELS;
            onehot[base + usize::from(t.lateral[s])] = 1.0;
            onehot[base + N_LATERAL + usize::from(t.longitudinal[s])] = 1.0;
        }
    }
    Ok(BatchTruth {
        future_target: Tensor::from_vec(target, (b, f, 2), dev)?,
        future_states: Tensor::from_vec(states, (b, f, N_NODES, 4), dev)?,
        future_mask: Tensor::from_vec(mask, (b, f, N_NODES), dev)?,
        lateral: Tensor::from_vec(lat, (b, f), dev)?,
        longitudinal: Tensor::from_vec(lon, (b, f), dev)?,
        intentions: Tensor::from_vec(onehot, (b, 1, f, M_CHANNELS), dev)?,
    })
}

/// Builds the network inputs of `groups` (validated), with the ground truth when given.
pub fn build_batch(
    cfg: &GimtpConfig,
    groups: &[GroupInput],
    truths: Option<&[GroupTruth]>,
    dev: &Device,
) -> Result<Batch> {
    if groups.is_empty() {
        return Err(ModelError::Input("empty batch".into()));
    }
    let (b, t, f, s) = (groups.len(), cfg.t_hist, cfg.f_fut, cfg.n_supports());
    let c = cfg.in_features();
    let mut feats = Vec::with_capacity(b * t * N_NODES * c);
    let mut mask = Vec::with_capacity(b * t * N_NODES);
    let mut sup = Vec::with_capacity(b * t * s * N_NODES * N_NODES);
    let mut vel = Vec::with_capacity(b * 2);
    let mut over = vec![0f32; b * f * M_CHANNELS];
    let mut has = vec![0f32; b];
    for (gi, g) in groups.iter().enumerate() {
        validate_group(cfg, g)?;
        let rough = cfg.roughness_input.then(|| history_roughness(&g.history));
        for step in &g.history {
            for (i, n) in step.iter().enumerate() {
                feats.extend(node_features(n));
                if let Some(r) = rough {
                    feats.push(if n.present { r[i] } else { 0.0 });
                }
                mask.push(if n.present { 1.0f32 } else { 0.0 });
            }
        }
        sup.extend(build_supports(cfg, &g.history));
        let now = g.history[t - 1][0];
        vel.extend([now.vel.x, now.vel.y]);
        if let Some(o) = &g.intention_override {
            has[gi] = 1.0;
            for k in 0..f {
                let base = (gi * f + k) * M_CHANNELS;
                over[base..base + N_LATERAL].copy_from_slice(&o.lateral[k]);
                over[base + N_LATERAL..base + M_CHANNELS].copy_from_slice(&o.longitudinal[k]);
            }
        }
    }
    let truth = match truths {
        Some(tr) if tr.len() != b => {
            return Err(ModelError::Input(format!("{} ground truths for {b} groups", tr.len())))
        }
        Some(tr) => Some(build_truth(cfg, tr, dev)?),
        None => None,
    };
    debug_assert_eq!(CONTINUOUS_FEATURES, 4);
    Ok(Batch {
        features: Tensor::from_vec(feats, (b, t, N_NODES, c), dev)?,
        mask: Tensor::from_vec(mask, (b, t, N_NODES, 1), dev)?,
        supports: Tensor::from_vec(sup, (b * t, s * N_NODES, N_NODES), dev)?,
        target_vel: Tensor::from_vec(vel, (b, 2), dev)?,
        override_m: Tensor::from_vec(over, (b, f, M_CHANNELS), dev)?,
        has_override: Tensor::from_vec(has, (b, 1, 1), dev)?,
        truth,
    })
}

/// One-hot M of the 9 modes, (9, F, 6): mode `intention::mode(lat, lon)` has lat and
/// `N_LATERAL + lon` set at every step.
pub fn mode_intentions(f_fut: usize, dev: &Device) -> Result<Tensor> {
    let mut v = vec![0f32; N_MODES * f_fut * M_CHANNELS];
    for mode in 0..N_MODES {
        let (lat, lon) = mode_classes(mode);
        for k in 0..f_fut {
            let base = (mode * f_fut + k) * M_CHANNELS;
            v[base + lat] = 1.0;
            v[base + N_LATERAL + lon] = 1.0;
        }
    }
    Ok(Tensor::from_vec(v, (N_MODES, f_fut, M_CHANNELS), dev)?)
}
