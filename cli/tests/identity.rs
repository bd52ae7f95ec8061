//! One slot rule, one velocity estimator, two paths. A recorded scene (simulated with sensor
//! noise, missed frames and id switches, written and read back in the highD layout) gives
//! bit-identical model inputs
//! - through the sample path: reader -> `Recording` -> samples -> the trainer's conversion, and
//! - through the serving path: the same observations replayed tick by tick -> `FrameBuilder` ->
//!   `VehicleGroup` -> the daemon's conversion;
//!
//! and `lanecast demo --every-sample` scores the same RMSE as `lanecast eval --split all`.
#![allow(clippy::unwrap_used)]

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use lanecast_client::{FrameBuilder, FrameBuilderConfig, TrackedObject};
use lanecast_data::{extract_samples, highd, Recording, Sample, SampleConfig, VehicleClass};
use lanecast_engine::{Isa, Network, Session, SessionOptions};
use lanecast_model::{Gimtp, GroupInput, NodeState};
use lanecast_schema::VehicleClass as WireClass;

mod common;
use common::lanecast;

fn scratch(tag: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("lanecast-identity-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// A noisy tracker's recording: NGSIM-like position noise, dropouts and id switches.
fn record(dir: &Path, minutes: &str, profile: &str) {
    let args = ["simulate", "--out", "rec", "--minutes", minutes, "--seed", "11", "--profile", profile];
    lanecast(args.into_iter().chain(["--sensor", "ngsim"]), Some(dir));
}

/// Every observation of carriageway `road` at `step`, as a perception stack reports it.
fn observations(rec: &Recording, step: i64, road: u8) -> Vec<TrackedObject> {
    let class = |c| match c {
        VehicleClass::Car => WireClass::Car,
        VehicleClass::Truck => WireClass::Truck,
        VehicleClass::Motorcycle => WireClass::Motorcycle,
    };
    let tracks = rec.tracks.iter().filter(|t| t.road == road);
    tracks
        .filter_map(|t| {
            let p = t.observed(step)?;
            Some(TrackedObject {
                id: u64::from(t.id),
                position: [p.x, p.y],
                length: t.length,
                width: t.width,
                class: class(t.class),
                lane: p.lane,
            })
        })
        .collect()
}

fn bits(n: &NodeState) -> [u32; 6] {
    [
        n.pos.x.to_bits(),
        n.pos.y.to_bits(),
        n.vel.x.to_bits(),
        n.vel.y.to_bits(),
        n.class.into(),
        n.present.into(),
    ]
}

fn same_input(served: &[[NodeState; 9]], trained: &GroupInput) -> bool {
    served.len() == trained.history.len()
        && served.iter().zip(&trained.history).all(|(x, y)| x.iter().zip(y).all(|(m, n)| bits(m) == bits(n)))
}

/// The daemon's engine session (one group), to stage served groups exactly as lanecastd does.
fn session() -> Session {
    let model = Gimtp::from_safetensors_bytes(lanecast_weights::DEFAULT_SAFETENSORS).unwrap();
    let net = Network::from_model(&model, Isa::detect()).unwrap();
    let opts = SessionOptions { max_batch: 1, threads: 1, chunk: None, worker_cpu: None };
    Session::new(std::sync::Arc::new(net), &opts).unwrap()
}

#[test]
fn sample_path_and_frame_builder_give_bit_identical_groups() {
    let dir = scratch("groups");
    record(&dir, "0.6", "dense");
    let rec = highd::read_dir(&dir.join("rec"), 0.2).unwrap().remove(0);
    let cfg = SampleConfig::default();
    let samples = extract_samples(&rec, &cfg);
    let road_of: BTreeMap<u32, u8> = rec.tracks.iter().map(|t| (t.id, t.road)).collect();
    let mut due: BTreeMap<(u8, i64), Vec<&Sample>> = BTreeMap::new();
    for s in &samples {
        due.entry((road_of[&s.target], s.frame / rec.frames_per_step)).or_default().push(s);
    }
    let first = rec.tracks.iter().map(|t| t.start).min().unwrap();
    let last = rec.tracks.iter().map(|t| t.end()).max().unwrap();
    let (mut checked, mut masked, mut unconfirmed) = (0, 0, 0);
    let mut session = session();
    for road in [1u8, 2] {
        let mut builder = FrameBuilder::new(FrameBuilderConfig::default());
        for (tick, step) in (first..last).enumerate() {
            let objects = observations(&rec, step, road);
            unconfirmed +=
                rec.tracks.iter().filter(|t| t.observed(step).is_some_and(|p| !p.confirmed)).count();
            builder.push_tick((tick as u64 + 1) * 200_000_000, &objects).unwrap();
            for sample in due.get(&(road, step)).into_iter().flatten() {
                let group = builder.build(u64::from(sample.target), 0, 0).unwrap();
                let ids: Vec<u64> = sample.ids.iter().map(|&id| u64::from(id)).collect();
                assert_eq!(group.node_ids.to_vec(), ids, "slots of sample {} at {}", sample.target, step);
                let mut staged = session.stage(0).unwrap();
                lanecastd::engine::stage_group(&mut staged, &group, cfg.history).unwrap();
                let trained = lanecast_train::convert::to_input(sample);
                let same = same_input(staged.history_mut(), &trained);
                assert!(same, "inputs differ for target {} at step {step}", sample.target);
                masked += trained.history.iter().flatten().filter(|n| !n.present).count();
                checked += 1;
            }
        }
    }
    assert_eq!(checked, samples.len());
    assert!(checked > 300, "only {checked} samples");
    assert!(
        masked > 0 && unconfirmed > 0,
        "the scene must exercise masks ({masked}) and dropouts ({unconfirmed})"
    );
    let _ = std::fs::remove_dir_all(dir);
}

/// The numbers of the demo's summary row `name` (RMSE at 1..5 s, two decimals).
fn row(stdout: &str, name: &str) -> Vec<f64> {
    let line =
        stdout.lines().find(|l| l.starts_with(name)).unwrap_or_else(|| panic!("no {name} row:\n{stdout}"));
    line[name.len()..].split_whitespace().map(|v| v.parse().unwrap()).collect()
}

#[test]
fn demo_scores_what_eval_scores_on_the_same_samples() {
    let dir = scratch("demo");
    // A light scene (88 samples): the debug daemon takes tens of ms per group on a busy machine.
    record(&dir, "0.4", "free");
    let daemon = Path::new(env!("CARGO_BIN_EXE_lanecast")).with_file_name("lanecastd");
    assert!(daemon.is_file(), "{} is missing: run the tests with `cargo test --workspace`", daemon.display());
    let service = format!("lcidentity-{}", std::process::id());
    let demo = lanecast(
        [
            "demo",
            "--highd",
            "rec",
            "--every-sample",
            "--speed",
            "0",
            "--targets",
            "16",
            "--service",
            &service,
        ]
        .into_iter()
        .chain(["--out", "fig", "--timeout-ms", "60000", "--daemon", daemon.to_str().unwrap()]),
        Some(&dir),
    );
    let eval = lanecast(["eval", "--highd", "rec", "--split", "all", "--json"], Some(&dir));
    let eval: serde_json::Value = serde_json::from_str(&eval).unwrap();
    let scored = demo.lines().find_map(|l| l.strip_prefix("RMSE (m) of ")).unwrap();
    let scored: u64 = scored.split_whitespace().next().unwrap().parse().unwrap();
    assert_eq!(scored, eval["samples"].as_u64().unwrap(), "{demo}");
    for (name, key) in [
        ("fused", "rmse_fused"),
        ("most probable mode", "rmse_best_mode"),
        ("constant velocity", "rmse_constant_velocity"),
    ] {
        let printed = row(&demo, name);
        let expected: Vec<f64> = eval[key].as_array().unwrap().iter().map(|v| v.as_f64().unwrap()).collect();
        assert_eq!(printed.len(), expected.len());
        for (p, e) in printed.iter().zip(&expected) {
            assert!((p - e).abs() <= 0.0051, "{name}: demo {printed:?}, eval {expected:?}");
        }
    }
    let _ = std::fs::remove_dir_all(dir);
}
