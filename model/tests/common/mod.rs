//! Synthetic vehicle groups for the model tests (deterministic, no simulator needed).
#![allow(dead_code)]

use glam::Vec2;
use lanecast_model::{GimtpConfig, GroupInput, GroupTruth, NodeState};

pub type TestResult = Result<(), Box<dyn std::error::Error>>;

/// A 16-wide network: every path of the small preset, a fraction of the cost.
#[allow(dead_code)]
pub fn tiny() -> GimtpConfig {
    GimtpConfig {
        dgcn_hidden: 16,
        mlp_v: 16,
        mlp_o: 16,
        lat_mlp: 16,
        lon_mlp: 16,
        gru_hidden: 16,
        mlp_d1: 16,
        mlp_d2: 16,
        ..GimtpConfig::small()
    }
}

/// Slots used by the synthetic scenes: (slot, lateral offset m, longitudinal offset m, speed delta).
const NEIGHBOURS: [(usize, f32, f32, f32); 5] = [
    (2, 0.0, 25.0, -3.0),
    (4, 3.5, 2.0, 1.0),
    (5, -3.5, -4.0, 2.0),
    (7, 0.0, -22.0, 1.5),
    (1, 3.5, 30.0, 0.5),
];

/// Scene `k`: the target drives 25 + k m/s; lateral intention `k % 3` (keep, left, right) and
/// longitudinal intention `(k / 3) % 3` (constant, accelerate, decelerate) shape its future.
/// Neighbours drive at constant velocity. Slot 1 is absent for odd k, and slot 7 is missing for
/// the first half of the history when k % 4 == 0.
pub fn scene(cfg: &GimtpConfig, k: usize) -> (GroupInput, GroupTruth) {
    let (t, f, dt) = (cfg.t_hist, cfg.f_fut, cfg.dt);
    let v0 = 25.0 + k as f32;
    let lat = (k % 3) as u8;
    let lon = ((k / 3) % 3) as u8;
    let lat_sign = [0.0, 1.0, -1.0][lat as usize];
    let acc = [0.0, 1.5, -2.0][lon as usize];
    let node = |dx: f32, dy: f32, dv: f32, tau: f32, class: u8| NodeState {
        pos: Vec2::new(dx + (v0 + dv) * tau, dy),
        vel: Vec2::new(v0 + dv, 0.0),
        class,
        present: true,
    };
    let mut history = Vec::with_capacity(t);
    for step in 0..t {
        let tau = (step as f32 - (t - 1) as f32) * dt;
        let mut g = [NodeState::default(); 9];
        g[0] = node(0.0, 0.0, 0.0, tau, 0);
        for (i, (slot, dy, dx, dv)) in NEIGHBOURS.iter().enumerate() {
            if *slot == 1 && k % 2 == 1 {
                continue;
            }
            if *slot == 7 && k.is_multiple_of(4) && step < t / 2 {
                continue;
            }
            g[*slot] = node(*dx, *dy, *dv, tau, if i == 1 { 1 } else { 0 });
        }
        history.push(g);
    }
    let mut truth = GroupTruth {
        future_target: Vec::with_capacity(f),
        future_states: Vec::with_capacity(f),
        future_present: Vec::with_capacity(f),
        lateral: vec![lat; f],
        longitudinal: vec![lon; f],
    };
    for s in 1..=f {
        let tau = s as f32 * dt;
        let progress = (tau / 4.0).min(1.0);
        let y = lat_sign * 3.5 * (3.0 * progress * progress - 2.0 * progress.powi(3));
        let x = v0 * tau + 0.5 * acc * tau * tau;
        truth.future_target.push([x, y]);
        let mut states = [[0.0f32; 4]; 9];
        let mut present = [false; 9];
        states[0] = [x, y, v0 + acc * tau, 0.0];
        present[0] = true;
        for (slot, dy, dx, dv) in NEIGHBOURS {
            if history[t - 1][slot].present {
                states[slot] = [dx + (v0 + dv) * tau, dy, v0 + dv, 0.0];
                present[slot] = true;
            }
        }
        truth.future_states.push(states);
        truth.future_present.push(present);
    }
    (GroupInput { history, intention_override: None }, truth)
}

pub fn scenes(cfg: &GimtpConfig, n: usize) -> (Vec<GroupInput>, Vec<GroupTruth>) {
    (0..n).map(|k| scene(cfg, k)).unzip()
}
