//! The network's weights, packed once for the kernels, and the constants that depend only on
//! them (the fusion weights and M-projections of the nine one-hot modes).

use std::collections::HashMap;

use lanecast_model::config::{CONTINUOUS_FEATURES, N_MODES, N_NODES};
use lanecast_model::decoder::GAUSS_PARAMS;
use lanecast_model::fusion::M_CHANNELS;
use lanecast_model::{FeatureStats, Gimtp, GimtpConfig};

use crate::error::{EngineError, Result};
use crate::kernels::{GruPacking, Isa, GRU_UNITS};
use crate::packed::{gru_column, pack_gru_hidden, Buf, Linear};

/// Decode passes: the fused trajectory, then the nine modes 3 * lat + lon.
pub const PASSES: usize = 1 + N_MODES;

/// A learned map of the time axis (eq. 18's T -> F, eq. 20's MLP_O time part): `(out, in)`.
#[derive(Debug, Clone)]
pub(crate) struct TimeMap {
    pub w: Vec<f32>,
    pub b: Vec<f32>,
}

#[derive(Debug, Clone)]
pub(crate) struct FutureWeights {
    pub dgcn: [Linear; 3],
    pub time_map: TimeMap,
    pub state_head: Linear,
}

/// The fusion weights of eq. 25: W_map transposed to (F, 6, L) for the fused pass, and the
/// softmax rows of the nine one-hot modes, which depend on the weights alone: (9 F, L).
#[derive(Debug, Clone)]
pub(crate) struct FusionWeights {
    pub w_map_t: Vec<f32>,
    pub mode_w_hid: Buf,
}

/// The packed GIMTP network (immutable, shared by every session and thread).
#[derive(Debug)]
pub struct Network {
    pub(crate) cfg: GimtpConfig,
    pub(crate) stats: FeatureStats,
    pub(crate) isa: Isa,
    pub(crate) hist: [Linear; 3],
    pub(crate) future: Option<FutureWeights>,
    pub(crate) mlp_v: Linear,
    pub(crate) mlp_o_time: TimeMap,
    pub(crate) mlp_o_proj: Linear,
    pub(crate) lat: [Linear; 2],
    pub(crate) lon: [Linear; 2],
    /// The H~ columns of MLP_D1 (no bias: it goes into the addends).
    pub(crate) d1_h: Linear,
    /// The M columns of MLP_D1, (D1, 6) row-major, and its bias.
    pub(crate) d1_m: Vec<f32>,
    pub(crate) d1_b: Vec<f32>,
    /// M W1_m^T + b of each one-hot mode, (9, D1).
    pub(crate) mode_addend: Vec<f32>,
    pub(crate) fusion: Option<FusionWeights>,
    /// W_ih in GRU blocks, with b_ih and the r, z parts of b_hh folded into its bias.
    pub(crate) gru_ih: Linear,
    /// W_hh in the columns of `gru_ih`, packed for the ISA's [`GruPacking`].
    pub(crate) gru_hh: Buf,
    pub(crate) gru_b_hn: Buf,
    pub(crate) gru_blocks: usize,
    pub(crate) d2: [Linear; 2],
}

struct Params(HashMap<String, (Vec<usize>, Vec<f32>)>);

impl Params {
    fn from_model(model: &Gimtp) -> Result<Self> {
        let mut map = HashMap::new();
        for (name, t) in model.named_parameters() {
            let v: Vec<f32> =
                t.flatten_all().and_then(|t| t.to_vec1()).map_err(lanecast_model::ModelError::from)?;
            map.insert(name.clone(), (t.dims().to_vec(), v));
        }
        Ok(Self(map))
    }

    fn get(&self, name: &str, shape: &[usize]) -> Result<&[f32]> {
        match self.0.get(name) {
            Some((dims, v)) if dims == shape => Ok(v),
            Some((dims, _)) => {
                Err(EngineError::Weights(format!("tensor `{name}` has shape {dims:?}, expected {shape:?}")))
            }
            None => Err(EngineError::Weights(format!("missing tensor `{name}` (expected shape {shape:?})"))),
        }
    }

    fn linear(&self, prefix: &str, d_out: usize, d_in: usize, bias: bool) -> Result<Linear> {
        let w = self.get(&format!("{prefix}.weight"), &[d_out, d_in])?;
        let b = if bias { Some(self.get(&format!("{prefix}.bias"), &[d_out])?) } else { None };
        Ok(Linear::plain(w, d_out, d_in, b))
    }

    fn time_map(&self, prefix: &str, d_out: usize, d_in: usize) -> Result<TimeMap> {
        Ok(TimeMap {
            w: self.get(&format!("{prefix}.weight"), &[d_out, d_in])?.to_vec(),
            b: self.get(&format!("{prefix}.bias"), &[d_out])?.to_vec(),
        })
    }

    fn dgcn(&self, prefix: &str, cfg: &GimtpConfig) -> Result<[Linear; 3]> {
        let (s, ch) = (cfg.n_supports(), cfg.dgcn_hidden);
        let layer =
            |i: usize, c_in: usize| self.linear(&format!("{prefix}.layers.{i}.theta"), ch, s * c_in, false);
        Ok([layer(0, cfg.in_features())?, layer(1, ch)?, layer(2, ch)?])
    }
}

/// Row-wise softmax of `x` (`rows` x `width`) in place, in the order candle computes it.
pub(crate) fn softmax_in_place(x: &mut [f32], width: usize) {
    for row in x.chunks_exact_mut(width) {
        let m = row.iter().copied().fold(f32::NEG_INFINITY, f32::max);
        let mut sum = 0.0;
        for v in row.iter_mut() {
            *v = (*v - m).exp();
            sum += *v;
        }
        row.iter_mut().for_each(|v| *v /= sum);
    }
}

impl Network {
    /// Packs a loaded candle model for the kernels of `isa` (see [`Isa::detect`]).
    pub fn from_model(model: &Gimtp, isa: Isa) -> Result<Self> {
        if !isa.is_supported() {
            return Err(EngineError::Unsupported(format!("this CPU cannot run the {isa} kernels")));
        }
        let cfg = model.config().clone();
        cfg.validate()?;
        let p = Params::from_model(model)?;
        let (t, f, l) = (cfg.t_hist, cfg.f_fut, cfg.encoded_len());
        let (ch, nch) = (cfg.dgcn_hidden, N_NODES * cfg.dgcn_hidden);
        let future = if cfg.no_future_encoder {
            None
        } else {
            Some(FutureWeights {
                dgcn: p.dgcn("future_encoder", &cfg)?,
                time_map: p.time_map("future_encoder.time_map", f, t)?,
                state_head: p.linear("future_encoder.state_head", CONTINUOUS_FEATURES, ch, true)?,
            })
        };
        let head = |name: &str, hidden: usize| -> Result<[Linear; 2]> {
            Ok([
                p.linear(&format!("intention.{name}.0"), hidden, cfg.mlp_o, true)?,
                p.linear(&format!("intention.{name}.2"), 3, hidden, true)?,
            ])
        };
        let d1 = cfg.mlp_d1;
        let w1 = p.get("decoder.mlp_d1.weight", &[d1, nch + M_CHANNELS])?;
        let d1_b = p.get("decoder.mlp_d1.bias", &[d1])?.to_vec();
        let row = nch + M_CHANNELS;
        let w1_h: Vec<f32> = (0..d1).flat_map(|o| w1[o * row..o * row + nch].iter().copied()).collect();
        let d1_h = Linear::plain(&w1_h, d1, nch, None);
        let d1_m: Vec<f32> = (0..d1).flat_map(|o| w1[o * row + nch..(o + 1) * row].iter().copied()).collect();
        let mode_addend = (0..N_MODES)
            .flat_map(|mode| {
                let (lat, lon) = (mode / 3, 3 + mode % 3);
                (0..d1)
                    .map(|o| (d1_m[o * M_CHANNELS + lat] + d1_m[o * M_CHANNELS + lon]) + d1_b[o])
                    .collect::<Vec<_>>()
            })
            .collect();
        let fusion = if cfg.no_feature_fusion { None } else { Some(fusion_weights(&p, &cfg)?) };
        let (g, gd) = (cfg.gru_hidden, cfg.mlp_d1);
        let blocks = g.div_ceil(GRU_UNITS);
        let w_ih = p.get("decoder.gru.weight_ih_l0", &[3 * g, gd])?;
        let w_hh = p.get("decoder.gru.weight_hh_l0", &[3 * g, g])?;
        let b_ih = p.get("decoder.gru.bias_ih_l0", &[3 * g])?;
        let b_hh = p.get("decoder.gru.bias_hh_l0", &[3 * g])?;
        let b_fold: Vec<f32> = (0..3 * g).map(|r| b_ih[r] + if r < 2 * g { b_hh[r] } else { 0.0 }).collect();
        let gru_ih =
            Linear::new(w_ih, 3 * g, gd, Some(&b_fold), blocks * 3 * GRU_UNITS, |c| gru_column(c, g));
        let mut gru_b_hn = Buf::zeros(blocks * GRU_UNITS);
        gru_b_hn.as_mut_slice()[..g].copy_from_slice(&b_hh[2 * g..]);
        Ok(Self {
            hist: p.dgcn("hist_encoder", &cfg)?,
            future,
            mlp_v: p.linear("intention.mlp_v", cfg.mlp_v, nch, true)?,
            mlp_o_time: p.time_map("intention.mlp_o.time", f, l)?,
            mlp_o_proj: p.linear("intention.mlp_o.proj", cfg.mlp_o, cfg.mlp_v, true)?,
            lat: head("lat_mlp", cfg.lat_mlp)?,
            lon: head("lon_mlp", cfg.lon_mlp)?,
            d1_h,
            d1_m,
            d1_b,
            mode_addend,
            fusion,
            gru_ih,
            gru_hh: match isa.gru_packing() {
                GruPacking::Blocks => pack_gru_hidden(w_hh, g),
                GruPacking::Panels => {
                    Linear::new(w_hh, 3 * g, g, None, blocks * 3 * GRU_UNITS, |c| gru_column(c, g)).w
                }
            },
            gru_b_hn,
            gru_blocks: blocks,
            d2: [
                p.linear("decoder.mlp_d2.0", cfg.mlp_d2, g, true)?,
                p.linear("decoder.mlp_d2.2", GAUSS_PARAMS, cfg.mlp_d2, true)?,
            ],
            stats: model.feature_stats().clone(),
            isa,
            cfg,
        })
    }

    /// Loads a weights file's bytes (parsed and checked by lanecast-model) for `isa`.
    pub fn from_safetensors_bytes(bytes: &[u8], isa: Isa) -> Result<Self> {
        Self::from_model(&Gimtp::from_safetensors_bytes(bytes)?, isa)
    }

    /// The configuration.
    pub fn config(&self) -> &GimtpConfig {
        &self.cfg
    }

    /// The feature statistics.
    pub fn feature_stats(&self) -> &FeatureStats {
        &self.stats
    }

    /// The instruction set the kernels run with.
    pub fn isa(&self) -> Isa {
        self.isa
    }
}

fn fusion_weights(p: &Params, cfg: &GimtpConfig) -> Result<FusionWeights> {
    let (l, f) = (cfg.encoded_len(), cfg.f_fut);
    let w_map = p.get("fusion.w_map", &[l, f, M_CHANNELS])?;
    let at = |t: usize, fs: usize, m: usize| w_map[(t * f + fs) * M_CHANNELS + m];
    let mut w_map_t = vec![0f32; f * M_CHANNELS * l];
    for fs in 0..f {
        for m in 0..M_CHANNELS {
            for t in 0..l {
                w_map_t[(fs * M_CHANNELS + m) * l + t] = at(t, fs, m);
            }
        }
    }
    let mut mode_w_hid = Buf::zeros(N_MODES * f * l);
    let rows = mode_w_hid.as_mut_slice();
    for mode in 0..N_MODES {
        for fs in 0..f {
            let row = &mut rows[(mode * f + fs) * l..(mode * f + fs + 1) * l];
            for (t, v) in row.iter_mut().enumerate() {
                *v = at(t, fs, mode / 3) + at(t, fs, 3 + mode % 3);
            }
        }
    }
    softmax_in_place(rows, l);
    Ok(FusionWeights { w_map_t, mode_w_hid })
}
