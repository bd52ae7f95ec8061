//! Shared pieces of lanecast's benchmarks: deterministic vehicle groups and a raw sgemm.

use glam::Vec2;
use lanecast_model::config::N_NODES;
use lanecast_model::{FeatureStats, Gimtp, GimtpConfig, GroupInput, GroupTruth, NodeState};

/// Slots of the synthetic scenes: (slot, lateral offset m, longitudinal offset m, speed delta).
const NEIGHBOURS: [(usize, f32, f32, f32); 5] = [
    (2, 0.0, 25.0, -3.0),
    (4, 3.5, 2.0, 1.0),
    (5, -3.5, -4.0, 2.0),
    (7, 0.0, -22.0, 1.5),
    (1, 3.5, 30.0, 0.5),
];

/// The target's speed in scene `k`, m/s.
fn target_speed(k: usize) -> f32 {
    25.0 + (k % 13) as f32
}

/// Scene `k`: a target at 25 + (k mod 13) m/s with five neighbours at constant velocity (slot 1 absent for
/// odd k, slot 7 missing for the first half of the history when k % 4 == 0); one in three a truck.
pub fn scene(cfg: &GimtpConfig, k: usize) -> GroupInput {
    let v0 = target_speed(k);
    let t = cfg.t_hist;
    let history = (0..t)
        .map(|step| {
            let tau = (step as f32 - (t - 1) as f32) * cfg.dt;
            let mut g = [NodeState::default(); N_NODES];
            g[0] =
                NodeState { pos: Vec2::new(v0 * tau, 0.0), vel: Vec2::new(v0, 0.0), class: 0, present: true };
            for (i, (slot, dy, dx, dv)) in NEIGHBOURS.iter().enumerate() {
                if (*slot == 1 && k % 2 == 1) || (*slot == 7 && k.is_multiple_of(4) && step < t / 2) {
                    continue;
                }
                let v = v0 + dv;
                g[*slot] = NodeState {
                    pos: Vec2::new(dx + v * tau, *dy),
                    vel: Vec2::new(v, 0.0),
                    class: u8::from((i + k).is_multiple_of(3)),
                    present: true,
                };
            }
            g
        })
        .collect();
    GroupInput { history, intention_override: None }
}

/// Scene `k` with all eight neighbour slots present for the whole history: the dense case, in
/// which the engine finds no absent node to skip.
pub fn full_scene(cfg: &GimtpConfig, k: usize) -> GroupInput {
    let mut g = scene(cfg, k);
    let v0 = target_speed(k);
    let t = cfg.t_hist;
    for (step, nodes) in g.history.iter_mut().enumerate() {
        let tau = (step as f32 - (t - 1) as f32) * cfg.dt;
        for (slot, &(lane, order)) in lanecast_vocab::slot::GRID.iter().enumerate().skip(1) {
            let (lane, order) = (f32::from(lane), f32::from(order));
            let v = v0 + 0.8 * order - 0.5 * lane;
            let dx = if order == 0.0 { 2.0 * lane } else { order * (16.0 + ((slot + k) % 7) as f32) };
            nodes[slot] = NodeState {
                pos: Vec2::new(dx + v * tau, -3.5 * lane),
                vel: Vec2::new(v, 0.0),
                class: u8::from((slot + k).is_multiple_of(3)),
                present: true,
            };
        }
    }
    g
}

/// `n` scenes with every slot present.
pub fn full_scenes(cfg: &GimtpConfig, n: usize) -> Vec<GroupInput> {
    (0..n).map(|k| full_scene(cfg, k)).collect()
}

/// `n` scenes.
pub fn scenes(cfg: &GimtpConfig, n: usize) -> Vec<GroupInput> {
    (0..n).map(|k| scene(cfg, k)).collect()
}

/// The future of scene `k`: every node keeps its speed; intentions keep lane and speed.
pub fn truth(cfg: &GimtpConfig, k: usize) -> GroupTruth {
    let now = scene(cfg, k).history[cfg.t_hist - 1];
    let f = cfg.f_fut;
    let at = |s: usize| {
        now.map(|n| {
            let tau = (s + 1) as f32 * cfg.dt;
            [n.pos.x + n.vel.x * tau, n.pos.y + n.vel.y * tau, n.vel.x, n.vel.y]
        })
    };
    GroupTruth {
        future_target: (0..f).map(|s| [at(s)[0][0], at(s)[0][1]]).collect(),
        future_states: (0..f).map(at).collect(),
        future_present: vec![now.map(|n| n.present); f],
        lateral: vec![0; f],
        longitudinal: vec![0; f],
    }
}

/// The futures of `n` scenes.
pub fn truths(cfg: &GimtpConfig, n: usize) -> Vec<GroupTruth> {
    (0..n).map(|k| truth(cfg, k)).collect()
}

/// A preset by name (`small`, `mid`, `paper`); anything else is the shipped-size `small`.
pub fn preset(name: &str) -> GimtpConfig {
    GimtpConfig::preset(name).unwrap_or_else(GimtpConfig::small)
}

/// A model of `cfg` with seeded weights and feature statistics of the bench scenes (the ONNX
/// reference also uses seeded weights for the paper preset).
pub fn seeded_model(cfg: &GimtpConfig) -> Result<Gimtp, lanecast_model::ModelError> {
    Gimtp::init_seeded(cfg, 1)?.with_feature_stats(FeatureStats::from_groups(&scenes(cfg, 64)))
}

/// A square-ish single-threaded sgemm (the `gemm` crate with its AVX-512 kernels) of about
/// `flops` FLOPs: the peak any kernel here can hope for. Returns the matrices and (m, n, k).
#[derive(Debug)]
pub struct Sgemm {
    a: Vec<f32>,
    b: Vec<f32>,
    c: Vec<f32>,
    /// Rows of A and C.
    pub m: usize,
    /// Columns of B and C.
    pub n: usize,
    /// Inner dimension.
    pub k: usize,
}

impl Sgemm {
    /// An (m x k) (k x n) product with k = n = 256 and m chosen for `flops`.
    pub fn with_flops(flops: u64) -> Self {
        let (n, k) = (256, 256);
        let m = ((flops as f64 / (2.0 * n as f64 * k as f64)).round() as usize).max(1);
        let a = (0..m * k).map(|i| (i % 17) as f32 * 0.01).collect();
        let b = (0..k * n).map(|i| (i % 13) as f32 * 0.01).collect();
        Self { a, b, c: vec![0.0; m * n], m, n, k }
    }

    /// FLOPs of one product.
    pub fn flops(&self) -> u64 {
        2 * (self.m * self.n * self.k) as u64
    }

    /// C = A B, one thread.
    pub fn run(&mut self) {
        let (m, n, k) = (self.m, self.n, self.k);
        // SAFETY: row-major A (m x k), B (k x n), C (m x n) of exactly those sizes.
        unsafe {
            gemm::gemm(
                m,
                n,
                k,
                self.c.as_mut_ptr(),
                1,
                n as isize,
                false,
                self.a.as_ptr(),
                1,
                k as isize,
                self.b.as_ptr(),
                1,
                n as isize,
                0.0,
                1.0,
                false,
                false,
                false,
                gemm::Parallelism::None,
            );
        }
    }
}
