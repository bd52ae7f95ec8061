//! Groups for the engine tests: real simulated samples and hand-made edge cases.
#![allow(dead_code)]

use std::sync::OnceLock;

use glam::Vec2;
use lanecast_data::samples::feature;
use lanecast_data::sim::{simulate, SimConfig};
use lanecast_data::{extract_samples, highd, SampleConfig};
use lanecast_model::config::N_NODES;
use lanecast_model::{GimtpConfig, GroupInput, GroupPrediction, IntentionOverride, NodeState};

pub type TestResult = Result<(), Box<dyn std::error::Error>>;

/// A 16-wide network: every path of the small preset at a fraction of the cost.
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

/// Samples of a simulated highway (two minutes, written in the highD format and read back).
pub fn simulated(n: usize) -> Vec<GroupInput> {
    static CACHE: OnceLock<Vec<GroupInput>> = OnceLock::new();
    let all = CACHE.get_or_init(|| {
        let dir = std::env::temp_dir().join(format!("lanecast-engine-sim-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).expect("scratch dir");
        let sim =
            SimConfig { minutes: 2.0, seed: 11, warmup_s: 60.0, truck_share: 0.2, ..SimConfig::default() };
        simulate(&sim, &dir, &mut |_, _| {}).expect("simulate");
        let recordings = highd::read_dir(&dir, 0.2).expect("read back");
        let _ = std::fs::remove_dir_all(&dir);
        recordings
            .iter()
            .flat_map(|r| extract_samples(r, &SampleConfig::default()))
            .map(|s| GroupInput {
                history: s
                    .history
                    .iter()
                    .map(|step| {
                        std::array::from_fn(|n| {
                            let f = &step[n];
                            NodeState {
                                pos: Vec2::new(f[feature::X], f[feature::Y]),
                                vel: Vec2::new(f[feature::VX], f[feature::VY]),
                                class: f[feature::CLASS] as u8,
                                present: f[feature::PRESENT] > 0.5,
                            }
                        })
                    })
                    .collect(),
                intention_override: None,
            })
            .collect()
    });
    assert!(all.len() >= n, "the simulation gave {} samples, {n} wanted", all.len());
    // Spread the picks over the whole recording.
    let step = all.len() / n;
    (0..n).map(|i| all[i * step].clone()).collect()
}

fn node(x: f32, y: f32, vx: f32, vy: f32, class: u8) -> NodeState {
    NodeState { pos: Vec2::new(x, y), vel: Vec2::new(vx, vy), class, present: true }
}

/// A constant-velocity history of `nodes` (positions at T), `t` steps of `dt`.
fn history(cfg: &GimtpConfig, nodes: &[(usize, NodeState)]) -> Vec<[NodeState; N_NODES]> {
    (0..cfg.t_hist)
        .map(|step| {
            let tau = (step as f32 - (cfg.t_hist - 1) as f32) * cfg.dt;
            let mut g = [NodeState::default(); N_NODES];
            for (slot, n) in nodes {
                g[*slot] = NodeState { pos: n.pos + n.vel * tau, ..*n };
            }
            g
        })
        .collect()
}

fn one_hot(f: usize, class: usize) -> Vec<[f32; 3]> {
    let mut v = [0.0; 3];
    v[class] = 1.0;
    vec![v; f]
}

/// Hand-made edge cases: target alone, coincident positions, a stationary jam, trucks and a
/// motorcycle, a neighbour that appears mid-history, far and fast (but valid) neighbours, and
/// overrides (one-hot, soft, all zero).
pub fn edge_cases(cfg: &GimtpConfig) -> Vec<GroupInput> {
    let f = cfg.f_fut;
    let plain = |h| GroupInput { history: h, intention_override: None };
    let mut out = vec![
        plain(history(cfg, &[(0, node(0.0, 0.0, 30.0, 0.0, 0))])),
        plain(history(cfg, &[(0, node(0.0, 0.0, 30.0, 0.0, 0)), (2, node(0.0, 0.0, 30.0, 0.0, 0))])),
        plain(history(cfg, &[(0, node(0.0, 0.0, 25.0, 0.3, 0)), (4, node(0.0, 0.0, 20.0, -0.5, 1))])),
        plain(history(
            cfg,
            &[
                (0, node(0.0, 0.0, 0.0, 0.0, 0)),
                (2, node(7.0, 0.0, 0.0, 0.0, 0)),
                (7, node(-7.5, 0.0, 0.0, 0.0, 1)),
                (4, node(1.0, 3.5, 0.0, 0.0, 0)),
                (5, node(-1.0, -3.5, 0.0, 0.0, 2)),
            ],
        )),
        plain(history(
            cfg,
            &[
                (0, node(0.0, 0.0, 22.0, 0.0, 1)),
                (1, node(30.0, 3.6, 31.0, -0.2, 0)),
                (3, node(18.0, -3.4, 24.0, 0.0, 1)),
                (6, node(-25.0, 3.5, 33.0, 0.0, 2)),
                (8, node(-12.0, -3.5, 20.0, 0.4, 0)),
            ],
        )),
        plain(history(
            cfg,
            &[
                (0, node(0.0, 0.0, 99.0, 0.0, 0)),
                (2, node(990.0, 0.0, 0.0, 0.0, 1)),
                (7, node(-995.0, 0.0, 99.0, 0.0, 0)),
                (4, node(500.0, 900.0, 99.0, -99.0, 2)),
            ],
        )),
    ];
    // A neighbour present only in the second half, and one that leaves.
    let mut h = history(
        cfg,
        &[
            (0, node(0.0, 0.0, 28.0, 0.0, 0)),
            (2, node(20.0, 0.0, 26.0, 0.0, 0)),
            (5, node(-3.0, -3.5, 30.0, 0.5, 0)),
        ],
    );
    for (step, nodes) in h.iter_mut().enumerate() {
        if step < cfg.t_hist / 2 {
            nodes[5] = NodeState::default();
        } else {
            nodes[2] = NodeState::default();
        }
    }
    out.push(plain(h));
    let base = history(
        cfg,
        &[
            (0, node(0.0, 0.0, 30.0, 0.0, 0)),
            (2, node(25.0, 0.0, 27.0, 0.0, 0)),
            (4, node(2.0, 3.5, 31.0, 0.0, 0)),
        ],
    );
    for (lat, lon) in [(1, 0), (2, 2), (0, 1)] {
        out.push(GroupInput {
            history: base.clone(),
            intention_override: Some(IntentionOverride {
                lateral: one_hot(f, lat),
                longitudinal: one_hot(f, lon),
            }),
        });
    }
    out.push(GroupInput {
        history: base.clone(),
        intention_override: Some(IntentionOverride {
            lateral: vec![[0.2, 0.5, 0.3]; f],
            longitudinal: vec![[0.6, 0.1, 0.3]; f],
        }),
    });
    out.push(GroupInput {
        history: base,
        intention_override: Some(IntentionOverride {
            lateral: vec![[0.0; 3]; f],
            longitudinal: vec![[0.0; 3]; f],
        }),
    });
    out
}

/// Simulated samples with overrides on every fifth, plus the edge cases.
pub fn parity_groups(cfg: &GimtpConfig, n_simulated: usize) -> Vec<GroupInput> {
    let mut groups = simulated(n_simulated);
    for (i, g) in groups.iter_mut().enumerate().filter(|(i, _)| i % 5 == 3) {
        let f = cfg.f_fut;
        g.intention_override =
            Some(IntentionOverride { lateral: one_hot(f, i % 3), longitudinal: one_hot(f, (i / 3) % 3) });
    }
    groups.extend(edge_cases(cfg));
    groups
}

/// Whether two nodes present at step T are predicted within 1 mm of each other longitudinally
/// at some future step. Eq. 9-10 take the closing speed as sign(gap) (v_i - v_j): the risk
/// force jumps when a gap crosses zero, so there float noise of 1e-6 m in the predicted states
/// (summation order) may flip it, and the future interaction weights with it. (Lateral gaps
/// cross zero all the time between vehicles of one lane, but the lateral force is scaled by
/// lateral speeds of cm/s: its jump stays far below the tolerance, which the test checks.)
pub fn near_zero_gap(input: &GroupInput, p: &GroupPrediction) -> bool {
    let now = &input.history[input.history.len() - 1];
    p.future_states.iter().any(|s| {
        (0..N_NODES)
            .any(|i| (0..i).any(|j| now[i].present && now[j].present && (s[i][0] - s[j][0]).abs() < 1e-3))
    })
}

/// Largest difference beyond the tolerance of each output and where, over every output of two
/// predictions (`with_future_interaction`: compare the future interaction weights too).
///
/// One ulp of the larger value is allowed beyond 1e-5: at |x| > 128 (a mean 5 s ahead at
/// highway speed) one f32 ulp is already 1.5e-5. The predicted future states (an intermediate,
/// in metres) are compared in the network's own units, divided by the feature std `state_std`,
/// with 4 ulps: a neighbour 900 m to the side is 270 std away, and the ten layers before the
/// state head sum terms of that size. Without `state_std` they are not compared.
const FUTURE_WEIGHT_SLACK: f32 = 4.0;

pub fn max_diff(
    a: &GroupPrediction,
    b: &GroupPrediction,
    with_future_interaction: bool,
    state_std: Option<[f32; 4]>,
) -> (f32, String) {
    let mut worst = (0f32, String::new());
    let mut see = |what: &str, x: f32, y: f32| {
        let (x, y, ulps) = match what.strip_prefix("future_states").and_then(|r| r.rsplit('[').next()) {
            Some(k) => match state_std {
                Some(std) => {
                    let s = std[k.trim_end_matches(']').parse::<usize>().unwrap_or(0)];
                    (x / s, y / s, 4.0)
                }
                None => return,
            },
            None => (x, y, 1.0),
        };
        let d = (x - y).abs() - ulps * f32::EPSILON * x.abs().max(y.abs());
        if d.is_nan() || d > worst.0 {
            worst = (if d.is_nan() { f32::INFINITY } else { d }, format!("{what}: {x} vs {y}"));
        }
    };
    let gauss = |see: &mut dyn FnMut(&str, f32, f32),
                 what: &str,
                 p: &[lanecast_model::Gaussian2],
                 q: &[lanecast_model::Gaussian2]| {
        assert_eq!(p.len(), q.len(), "{what} lengths");
        for (k, (x, y)) in p.iter().zip(q).enumerate() {
            for (i, (u, v)) in x.mu.iter().zip(&y.mu).enumerate() {
                see(&format!("{what}[{k}].mu[{i}]"), *u, *v);
            }
            for (i, (u, v)) in x.sigma.iter().zip(&y.sigma).enumerate() {
                see(&format!("{what}[{k}].sigma[{i}]"), *u, *v);
            }
            see(&format!("{what}[{k}].rho"), x.rho, y.rho);
        }
    };
    for (k, (x, y)) in
        a.lateral.iter().zip(&b.lateral).chain(a.longitudinal.iter().zip(&b.longitudinal)).enumerate()
    {
        for i in 0..3 {
            see(&format!("intention[{k}][{i}]"), x[i], y[i]);
        }
    }
    gauss(&mut see, "fused", &a.fused, &b.fused);
    assert_eq!(a.modes.len(), b.modes.len());
    for (m, (x, y)) in a.modes.iter().zip(&b.modes).enumerate() {
        see(&format!("mode {m} probability"), x.probability, y.probability);
        gauss(&mut see, &format!("mode {m}"), &x.trajectory, &y.trajectory);
    }
    assert_eq!(a.future_states.len(), b.future_states.len(), "future state lengths");
    for (k, (x, y)) in a.future_states.iter().zip(&b.future_states).enumerate() {
        for n in 0..N_NODES {
            for i in 0..4 {
                see(&format!("future_states[{k}][{n}][{i}]"), x[n][i], y[n][i]);
            }
        }
    }
    for i in 0..N_NODES {
        for j in 0..N_NODES {
            see(
                &format!("interaction_history[{i}][{j}]"),
                a.interaction_history[i][j],
                b.interaction_history[i][j],
            );
            if with_future_interaction {
                // Eq. 9-12 on the predicted states amplify their last-ulp differences (allowed
                // above) for close predicted gaps: up to 2.8e-5 measured on the profile
                // simulator's queues, so these weights get FUTURE_WEIGHT_SLACK times the tolerance.
                see(
                    &format!("interaction_future[{i}][{j}]"),
                    a.interaction_future[i][j] / FUTURE_WEIGHT_SLACK,
                    b.interaction_future[i][j] / FUTURE_WEIGHT_SLACK,
                );
            }
        }
    }
    worst
}
