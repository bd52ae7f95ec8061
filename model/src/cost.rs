//! Analytic cost of one forward pass.

use crate::config::{GimtpConfig, N_MODES, N_NODES};
use crate::decoder::GAUSS_PARAMS;
use crate::fusion::M_CHANNELS;

/// Matmul FLOPs per group of [`crate::Gimtp::predict`] (fused pass + 9 modes), counting each
/// multiply-add of every matrix product as 2 FLOPs: the DGCN diffusions and Theta products of
/// both encoders, the future time map and state head, MLP_V/MLP_O/LatMLP/LonMLP, the decoder's
/// H~ projection, fusion weights (W_map . M), H_dec, the M projection, the GRU input and hidden
/// products and MLP_D2. Element-wise work (activations, softmax, GRU gates, normalisation) and
/// the adjacency construction in plain Rust are not counted.
pub fn predict_flops_per_group(cfg: &GimtpConfig) -> u64 {
    let u = |v: usize| v as u64;
    let (t, f, n, s) = (u(cfg.t_hist), u(cfg.f_fut), u(N_NODES), u(cfg.n_supports()));
    let (c_in, ch) = (u(cfg.in_features()), u(cfg.dgcn_hidden));
    let l = u(cfg.encoded_len());
    let p = 1 + u(N_MODES);
    let layer = |ci: u64, co: u64| 2 * t * s * n * n * ci + 2 * t * n * s * ci * co;
    let stack = layer(c_in, ch) + 2 * layer(ch, ch);
    let mut total = stack;
    if !cfg.no_future_encoder {
        total += stack + 2 * n * ch * t * f + 2 * f * n * ch * 4;
    }
    let (dv, d_o, dl, dlo) = (u(cfg.mlp_v), u(cfg.mlp_o), u(cfg.lat_mlp), u(cfg.lon_mlp));
    total += 2 * l * n * ch * dv + 2 * dv * l * f + 2 * f * dv * d_o;
    total += 2 * f * (d_o * dl + dl * 3) + 2 * f * (d_o * dlo + dlo * 3);
    let (d1, g, d2, mc) = (u(cfg.mlp_d1), u(cfg.gru_hidden), u(cfg.mlp_d2), u(M_CHANNELS));
    total += 2 * l * n * ch * d1 + 2 * p * f * mc * d1;
    if !cfg.no_feature_fusion {
        total += 2 * f * l * mc * p + 2 * p * f * l * d1;
    }
    total += 2 * p * f * d1 * 3 * g + 2 * p * f * g * 3 * g;
    total += 2 * p * f * (g * d2 + d2 * u(GAUSS_PARAMS));
    total
}
