//! The GIMTP network: encoders, intention predictor and multi-modal decoder, plus `predict`.

use std::collections::{BTreeMap, HashMap};
use std::sync::{Arc, Mutex};

use candle_core::{DType, Device, Shape, Tensor, D};
use candle_nn::{ops::softmax, var_builder::SimpleBackend, Init, VarBuilder};
use glam::Vec2;
use lanecast_vocab::intention::mode_classes;

use crate::batch::{
    build_batch, mode_intentions, Batch, Gaussian2, GroupInput, GroupPrediction, ModePrediction,
};
use crate::config::{GimtpConfig, N_MODES, N_NODES};
use crate::decoder::MultiModalDecoder;
use crate::encoder::{concat_time, FutureEncoder, HistoryEncoder};
use crate::error::{ModelError, Result};
use crate::graph::{dynamic_adjacency, Adj, NodeState};
use crate::intention::IntentionPredictor;
use crate::stats::FeatureStats;

/// Which intentions the decoder is run with.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ForwardMode {
    /// Teacher forcing: one pass with M = the true per-step intentions (needs `batch.truth`).
    Train,
    /// Inference: pass 0 is the fused trajectory (M = predicted probabilities, or the group's
    /// override), passes 1..=9 the one-hot modes 3*lat+lon.
    Predict,
}

/// Tensors produced by [`Gimtp::forward`].
#[derive(Debug, Clone)]
pub struct ForwardOutput {
    /// Lateral logits (B, F, 3).
    pub lat_logits: Tensor,
    /// Longitudinal logits (B, F, 3).
    pub lon_logits: Tensor,
    /// Softmax of the lateral logits (B, F, 3).
    pub lat_probs: Tensor,
    /// Softmax of the longitudinal logits (B, F, 3).
    pub lon_probs: Tensor,
    /// Decoded passes (B, P, F, 5): mu_x, mu_y, sigma_x, sigma_y, rho (P = 1 or 10).
    pub traj: Tensor,
    /// Predicted future states (B, F, N, 4) in metres and m/s (None without the future encoder).
    pub future_states: Option<Tensor>,
}

/// The layers, built from a `VarBuilder`.
#[derive(Debug, Clone)]
struct Layers {
    hist_encoder: HistoryEncoder,
    future_encoder: Option<FutureEncoder>,
    intention: IntentionPredictor,
    decoder: MultiModalDecoder,
}

impl Layers {
    fn new(cfg: &GimtpConfig, vb: &VarBuilder) -> Result<Self> {
        Ok(Self {
            hist_encoder: HistoryEncoder::new(cfg, vb.pp("hist_encoder"))?,
            future_encoder: if cfg.no_future_encoder {
                None
            } else {
                Some(FutureEncoder::new(cfg, vb.pp("future_encoder"))?)
            },
            intention: IntentionPredictor::new(cfg, vb.pp("intention"))?,
            decoder: MultiModalDecoder::new(cfg, vb.pp("decoder"), vb.pp("fusion"))?,
        })
    }
}

/// A `VarBuilder` backend that hands every request on to `inner` and remembers the tensor it
/// got, so the model knows its parameters by name whatever backend built it.
struct Recorder<'a> {
    inner: VarBuilder<'a>,
    seen: Arc<Mutex<Vec<(String, Tensor)>>>,
}

impl SimpleBackend for Recorder<'_> {
    fn get(&self, s: Shape, name: &str, h: Init, dtype: DType, dev: &Device) -> candle_core::Result<Tensor> {
        let t = self.inner.get_with_hints_dtype(s, name, h, dtype)?.to_device(dev)?;
        self.seen
            .lock()
            .map_err(|_| candle_core::Error::Msg("poisoned recorder".into()))?
            .push((name.to_string(), t.clone()));
        Ok(t)
    }

    fn get_unchecked(&self, name: &str, dtype: DType, dev: &Device) -> candle_core::Result<Tensor> {
        self.inner.get_unchecked_dtype(name, dtype)?.to_device(dev)
    }

    fn contains_tensor(&self, name: &str) -> bool {
        self.inner.contains_tensor(name)
    }
}

/// The GIMTP model.
///
/// Built once from a `VarBuilder` (candle-transformers style). Built from trainable `Var`s
/// (see [`Gimtp::init_trainable`]), every forward pass records the backprop graph; run
/// inference on [`Gimtp::detached`], which shares the storage, so optimiser steps show at once.
pub struct Gimtp {
    cfg: GimtpConfig,
    device: Device,
    layers: Layers,
    stats: FeatureStats,
    stats_mean: Tensor,
    stats_inv_std: Tensor,
    params: Vec<(String, Tensor)>,
    provenance: BTreeMap<String, String>,
    modes_m: Tensor,
    cv_times: Tensor,
}

impl std::fmt::Debug for Gimtp {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Gimtp")
            .field("cfg", &self.cfg)
            .field("parameters", &self.parameter_count())
            .field("provenance", &self.provenance)
            .finish_non_exhaustive()
    }
}

impl Gimtp {
    /// Builds the network from `vb` (candle-transformers style), with identity feature stats.
    pub fn new(cfg: &GimtpConfig, vb: VarBuilder) -> Result<Self> {
        cfg.validate()?;
        let device = vb.device().clone();
        let seen = Arc::new(Mutex::new(Vec::new()));
        let prefix = vb.prefix();
        let mut recording = VarBuilder::from_backend(
            Box::new(Recorder { inner: vb.root(), seen: seen.clone() }),
            vb.dtype(),
            device.clone(),
        );
        if !prefix.is_empty() {
            recording = recording.set_prefix(prefix);
        }
        let layers = Layers::new(cfg, &recording)?;
        drop(recording);
        let mut params = std::mem::take(
            &mut *seen.lock().map_err(|_| ModelError::Config("poisoned parameter recorder".into()))?,
        );
        params.sort_by(|a, b| a.0.cmp(&b.0));
        let stats = FeatureStats::default();
        let times: Vec<f32> = (1..=cfg.f_fut).map(|k| k as f32 * cfg.dt).collect();
        let (stats_mean, stats_inv_std) = stats_tensors(cfg, &stats, &device)?;
        Ok(Self {
            stats_mean,
            stats_inv_std,
            stats,
            modes_m: mode_intentions(cfg.f_fut, &device)?,
            cv_times: Tensor::from_vec(times, (1, 1, cfg.f_fut, 1), &device)?,
            cfg: cfg.clone(),
            layers,
            params,
            provenance: BTreeMap::new(),
            device,
        })
    }

    /// The same network on detached views of the parameters (shared storage, no backprop
    /// graph): what inference on a model under training should run on.
    pub fn detached(&self) -> Result<Self> {
        self.rebuilt(&self.cfg, |_, t| Ok(t))
    }

    /// [`Gimtp::detached`] with `offset` added to the lateral intention logits (the bias of
    /// LatMLP's output layer): the logit adjustment after training with lateral class weights
    /// ([`crate::LossConfig::lateral_logit_offset`]).
    pub fn with_lateral_logit_offset(&self, offset: [f32; 3]) -> Result<Self> {
        let shift = Tensor::new(&offset, &self.device)?;
        self.rebuilt(
            &self.cfg,
            |name, t| if name == "intention.lat_mlp.2.bias" { Ok((t + &shift)?) } else { Ok(t) },
        )
    }

    /// The network of `cfg` (this one's, or one it was edited into) on detached views of the
    /// parameters, each passed through `edit`, with this one's statistics and provenance.
    pub(crate) fn rebuilt(
        &self,
        cfg: &GimtpConfig,
        edit: impl Fn(&str, Tensor) -> Result<Tensor>,
    ) -> Result<Self> {
        let mut tensors = HashMap::with_capacity(self.params.len());
        for (k, t) in &self.params {
            tensors.insert(k.clone(), edit(k, t.detach())?);
        }
        let model = Self::new(cfg, VarBuilder::from_tensors(tensors, DType::F32, &self.device))?;
        Ok(model.with_feature_stats(self.stats.clone())?.with_provenance(self.provenance.clone()))
    }

    /// Replaces the feature normalisation statistics.
    pub fn with_feature_stats(mut self, stats: FeatureStats) -> Result<Self> {
        stats.validate()?;
        (self.stats_mean, self.stats_inv_std) = stats_tensors(&self.cfg, &stats, &self.device)?;
        self.stats = stats;
        Ok(self)
    }

    /// Sets the provenance recorded in the weights file.
    pub fn with_provenance(mut self, provenance: BTreeMap<String, String>) -> Self {
        self.provenance = provenance;
        self
    }

    /// The configuration.
    pub fn config(&self) -> &GimtpConfig {
        &self.cfg
    }

    /// The feature statistics.
    pub fn feature_stats(&self) -> &FeatureStats {
        &self.stats
    }

    /// The provenance loaded from (or to be saved to) the weights file.
    pub fn provenance(&self) -> &BTreeMap<String, String> {
        &self.provenance
    }

    /// The device the model runs on.
    pub fn device(&self) -> &Device {
        &self.device
    }

    /// Every parameter by name, sorted.
    pub fn named_parameters(&self) -> &[(String, Tensor)] {
        &self.params
    }

    /// Number of scalar parameters.
    pub fn parameter_count(&self) -> usize {
        self.params.iter().map(|(_, t)| t.elem_count()).sum()
    }

    /// Builds a [`Batch`] on the model's device (see [`build_batch`]).
    pub fn batch(&self, groups: &[GroupInput], truths: Option<&[crate::batch::GroupTruth]>) -> Result<Batch> {
        build_batch(&self.cfg, groups, truths, &self.device)
    }

    /// Normalised, masked input features (B, T, N, C).
    fn normalise(&self, batch: &Batch) -> Result<Tensor> {
        Ok(batch
            .features
            .broadcast_sub(&self.stats_mean)?
            .broadcast_mul(&self.stats_inv_std)?
            .broadcast_mul(&batch.mask)?)
    }

    /// The full network on tensors (eq. 13-30). See [`ForwardMode`].
    pub fn forward(&self, batch: &Batch, mode: ForwardMode) -> Result<ForwardOutput> {
        let cfg = &self.cfg;
        let layers = &self.layers;
        let x = self.normalise(batch)?;
        let (b, t, n, _) = x.dims4()?;
        let h_t = layers.hist_encoder.forward(&x, &batch.supports)?;
        let present_now = batch.mask.narrow(1, t - 1, 1)?; // (B, 1, N, 1)
        let (h_f, future_states) = match &layers.future_encoder {
            Some(enc) => {
                let (h_f, s) = enc.forward(&x, &batch.supports, &present_now)?;
                (Some(h_f), Some(self.denormalise_states(&s)?))
            }
            None => (None, None),
        };
        let h = concat_time(&h_t, h_f.as_ref())?;
        let h_flat = h.reshape((b, cfg.encoded_len(), n * cfg.dgcn_hidden))?;
        let (lat_logits, lon_logits) = layers.intention.forward(&h_flat)?;
        let lat_probs = softmax(&lat_logits, D::Minus1)?;
        let lon_probs = softmax(&lon_logits, D::Minus1)?;
        let m = match mode {
            ForwardMode::Train => match &batch.truth {
                Some(truth) => truth.intentions.clone(),
                None => return Err(ModelError::Input("ForwardMode::Train needs ground truth".into())),
            },
            ForwardMode::Predict => self.predict_intentions(batch, &lat_probs, &lon_probs)?,
        };
        let cv = if cfg.cv_residual {
            batch.target_vel.reshape((b, 1, 1, 2))?.broadcast_mul(&self.cv_times)?
        } else {
            Tensor::zeros((b, 1, cfg.f_fut, 2), DType::F32, &self.device)?
        };
        let traj = layers.decoder.forward(&h_flat, &m, &cv)?;
        Ok(ForwardOutput { lat_logits, lon_logits, lat_probs, lon_probs, traj, future_states })
    }

    /// (B, F, N, 4) normalised -> metres and m/s.
    fn denormalise_states(&self, s: &Tensor) -> Result<Tensor> {
        let std = (self.stats_inv_std.narrow(0, 0, 4)?.recip())?;
        let mean = self.stats_mean.narrow(0, 0, 4)?;
        Ok(s.broadcast_mul(&std)?.broadcast_add(&mean)?)
    }

    /// M of the 10 inference passes (B, 10, F, 6): fused (predicted or override), then 9 modes.
    fn predict_intentions(&self, batch: &Batch, lat: &Tensor, lon: &Tensor) -> Result<Tensor> {
        let pred = Tensor::cat(&[lat, lon], D::Minus1)?; // (B, F, 6)
        let fused = (&pred + (batch.override_m.sub(&pred)?.broadcast_mul(&batch.has_override))?)?;
        let (b, f, c) = pred.dims3()?;
        let modes = self.modes_m.unsqueeze(0)?.broadcast_as((b, N_MODES, f, c))?;
        Ok(Tensor::cat(&[&fused.unsqueeze(1)?, &modes.contiguous()?], 1)?)
    }

    /// The inference API: fused trajectory, 9 modes, intentions, future states and interactions.
    pub fn predict(&self, groups: &[GroupInput]) -> Result<Vec<GroupPrediction>> {
        if groups.is_empty() {
            return Ok(Vec::new());
        }
        let batch = self.batch(groups, None)?;
        let out = self.forward(&batch, ForwardMode::Predict)?;
        let lat: Vec<Vec<Vec<f32>>> = out.lat_probs.to_vec3()?;
        let lon: Vec<Vec<Vec<f32>>> = out.lon_probs.to_vec3()?;
        let traj: Vec<f32> = out.traj.flatten_all()?.to_vec1()?;
        let fut: Option<Vec<f32>> = match &out.future_states {
            Some(s) => Some(s.flatten_all()?.to_vec1()?),
            None => None,
        };
        let f = self.cfg.f_fut;
        let per_group = (1 + N_MODES) * f * 5;
        let mut preds = Vec::with_capacity(groups.len());
        for (gi, g) in groups.iter().enumerate() {
            let tr = &traj[gi * per_group..(gi + 1) * per_group];
            let lat_g: Vec<[f32; 3]> = lat[gi].iter().map(|v| to3(v)).collect();
            let lon_g: Vec<[f32; 3]> = lon[gi].iter().map(|v| to3(v)).collect();
            let modes = (0..N_MODES)
                .map(|mi| {
                    let (lateral, longitudinal) = mode_classes(mi);
                    ModePrediction {
                        lateral,
                        longitudinal,
                        probability: mode_probability(&lat_g, &lon_g, lateral, longitudinal),
                        trajectory: gaussians(&tr[(mi + 1) * f * 5..(mi + 2) * f * 5]),
                    }
                })
                .collect();
            let future_states = match &fut {
                Some(v) => unpack_states(&v[gi * f * N_NODES * 4..(gi + 1) * f * N_NODES * 4]),
                None => Vec::new(),
            };
            let now = &g.history[self.cfg.t_hist - 1];
            preds.push(GroupPrediction {
                interaction_history: dynamic_adjacency(&self.cfg, now),
                interaction_future: self.future_interaction(now, &future_states),
                lateral: lat_g,
                longitudinal: lon_g,
                fused: gaussians(&tr[..f * 5]),
                modes,
                future_states,
            });
        }
        Ok(preds)
    }

    /// The adjacency of eq. 12 applied to the predicted future states (presence and class from
    /// step T), averaged over the future steps (the paper's Fig. 11). Zero without them.
    fn future_interaction(&self, now: &[NodeState; N_NODES], states: &[[[f32; 4]; N_NODES]]) -> Adj {
        let mut acc = [[0f32; N_NODES]; N_NODES];
        if states.is_empty() {
            return acc;
        }
        for step in states {
            let mut nodes = *now;
            for (node, s) in nodes.iter_mut().zip(step) {
                node.pos = Vec2::new(s[0], s[1]);
                node.vel = Vec2::new(s[2], s[3]);
            }
            let a = dynamic_adjacency(&self.cfg, &nodes);
            for (ra, rb) in acc.iter_mut().zip(a.iter()) {
                for (x, y) in ra.iter_mut().zip(rb) {
                    *x += y / states.len() as f32;
                }
            }
        }
        acc
    }
}

fn to3(v: &[f32]) -> [f32; 3] {
    [v.first().copied().unwrap_or(0.0), v.get(1).copied().unwrap_or(0.0), v.get(2).copied().unwrap_or(0.0)]
}

/// The normalisation's mean and 1 / std per input feature. The roughness is on its own fixed
/// scale ([`crate::roughness`]) and passes through (mean 0, std 1), as the flags do.
fn stats_tensors(cfg: &GimtpConfig, stats: &FeatureStats, dev: &Device) -> Result<(Tensor, Tensor)> {
    let pad = cfg.in_features() - stats.mean.len();
    let mean: Vec<f32> = stats.mean.iter().copied().chain(std::iter::repeat_n(0.0, pad)).collect();
    let inv: Vec<f32> = stats.std.iter().map(|s| 1.0 / s).chain(std::iter::repeat_n(1.0, pad)).collect();
    Ok((Tensor::new(mean.as_slice(), dev)?, Tensor::new(inv.as_slice(), dev)?))
}

/// Mode probability: the mean over the future steps of P_lat(t) * P_lon(t).
pub fn mode_probability(lat: &[[f32; 3]], lon: &[[f32; 3]], l: usize, o: usize) -> f32 {
    let n = lat.len().max(1) as f32;
    lat.iter().zip(lon).map(|(a, b)| a[l] * b[o]).sum::<f32>() / n
}

fn gaussians(v: &[f32]) -> Vec<Gaussian2> {
    v.chunks_exact(5).map(|c| Gaussian2 { mu: [c[0], c[1]], sigma: [c[2], c[3]], rho: c[4] }).collect()
}

fn unpack_states(v: &[f32]) -> Vec<[[f32; 4]; N_NODES]> {
    v.chunks_exact(N_NODES * 4)
        .map(|step| {
            let mut out = [[0f32; 4]; N_NODES];
            for (o, c) in out.iter_mut().zip(step.chunks_exact(4)) {
                o.copy_from_slice(c);
            }
            out
        })
        .collect()
}
