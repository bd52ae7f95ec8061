//! Forward pass, single-threaded: candle's `Gimtp::predict`, the fast engine (full predict with
//! graph construction, and the network alone on a built graph: the region ONNX Runtime's
//! reference times; the network also on scenes with all eight slots present, where it has no
//! absent node to skip) and a raw sgemm of the same matmul FLOPs; both presets, batch 1/8/32/64.
//!
//! `cargo bench -p lanecast-benches --bench forward`; `LANECAST_BENCH_PRESETS=small` and
//! `LANECAST_BENCH_BATCHES=1,8` narrow it; `LANECAST_BENCH_CANDLE=0` skips candle.
//!
//! candle runs last, after the engine of every preset: once its matmuls have run in a process,
//! the engine timed after them was 12-27 % slower (2026-12-15, small preset batch 32: 13.3 ms
//! after candle, 10.6 ms without it).

use std::sync::Arc;

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion, Throughput};
use lanecast_benches::{full_scenes, preset, scenes, seeded_model, Sgemm};
use lanecast_engine::{Isa, Network, Session, SessionOptions};
use lanecast_model::cost::predict_flops_per_group;
use lanecast_model::{force_single_thread, Gimtp, GroupInput};

fn list(name: &str, default: &str) -> Vec<String> {
    std::env::var(name).unwrap_or_else(|_| default.into()).split(',').map(|s| s.trim().to_string()).collect()
}

/// One preset's model and the groups of the largest batch.
struct Preset {
    name: String,
    model: Gimtp,
    groups: Vec<GroupInput>,
    full: Vec<GroupInput>,
}

fn presets(max_batch: usize) -> Vec<Preset> {
    let mut out = Vec::new();
    for name in list("LANECAST_BENCH_PRESETS", "small,paper") {
        let cfg = preset(&name);
        let Ok(model) = seeded_model(&cfg) else {
            eprintln!("cannot build the {name} preset");
            continue;
        };
        println!(
            "preset {name}: {} parameters, {:.2} MFLOP per group, kernels {}",
            model.parameter_count(),
            predict_flops_per_group(&cfg) as f64 / 1e6,
            Isa::detect()
        );
        out.push(Preset { name, groups: scenes(&cfg, max_batch), full: full_scenes(&cfg, max_batch), model });
    }
    out
}

fn bench_engine(c: &mut Criterion, p: &Preset, batches: &[usize]) {
    let Ok(net) = Network::from_model(&p.model, Isa::detect()) else { return };
    let flops = predict_flops_per_group(p.model.config());
    let opts = SessionOptions { max_batch: p.groups.len(), ..Default::default() };
    let Ok(mut session) = Session::new(Arc::new(net), &opts) else { return };
    let mut group = c.benchmark_group(format!("forward/{}", p.name));
    for &b in batches {
        group.throughput(Throughput::Elements(b as u64));
        for (i, g) in p.groups[..b].iter().enumerate() {
            let _ = session.stage_input(i, g);
        }
        group.bench_with_input(BenchmarkId::new("fast", b), &b, |bench, _| {
            bench.iter(|| session.run(std::hint::black_box(b)).is_ok())
        });
        let _ = session.run(b);
        group.bench_with_input(BenchmarkId::new("fast-network", b), &b, |bench, _| {
            bench.iter(|| session.run_network_only(std::hint::black_box(b)).is_ok())
        });
        for (i, g) in p.full[..b].iter().enumerate() {
            let _ = session.stage_input(i, g);
        }
        let _ = session.run(b);
        group.bench_with_input(BenchmarkId::new("fast-network-all-slots", b), &b, |bench, _| {
            bench.iter(|| session.run_network_only(std::hint::black_box(b)).is_ok())
        });
        let mut sgemm = Sgemm::with_flops(flops * b as u64);
        group.bench_with_input(BenchmarkId::new("sgemm-same-flops", b), &b, |bench, _| {
            bench.iter(|| sgemm.run())
        });
    }
    group.finish();
}

fn bench_candle(c: &mut Criterion, p: &Preset, batches: &[usize]) {
    let mut group = c.benchmark_group(format!("forward/{}", p.name));
    for &b in batches {
        let groups = &p.groups[..b];
        group.throughput(Throughput::Elements(b as u64));
        group.bench_with_input(BenchmarkId::new("candle", b), &b, |bench, _| {
            bench.iter(|| p.model.predict(std::hint::black_box(groups)).map(|p| p.len()).unwrap_or(0))
        });
    }
    group.finish();
}

fn bench_forward(c: &mut Criterion) {
    force_single_thread();
    let candle = std::env::var("LANECAST_BENCH_CANDLE").map_or(true, |v| v != "0");
    let batches: Vec<usize> =
        list("LANECAST_BENCH_BATCHES", "1,8,32,64").iter().filter_map(|b| b.parse().ok()).collect();
    let all = presets(batches.iter().copied().max().unwrap_or(1));
    for p in &all {
        bench_engine(c, p, &batches);
    }
    for p in all.iter().filter(|_| candle) {
        bench_candle(c, p, &batches);
    }
}

criterion_group!(benches, bench_forward);
criterion_main!(benches);
