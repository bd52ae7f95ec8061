//! Forward-pass latency of `Gimtp::predict` (fused + 9 modes) at batch 1, 8 and 64 for both
//! presets, single-threaded. Prints the parameter count and matmul FLOPs per group of each
//! preset (see `lanecast_model::cost::predict_flops_per_group` for what is counted).

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion, Throughput};
use lanecast_model::cost::predict_flops_per_group;
use lanecast_model::{force_single_thread, FeatureStats, Gimtp, GimtpConfig};

#[path = "../tests/common/mod.rs"]
mod common;

fn bench_forward(c: &mut Criterion) {
    force_single_thread();
    for (name, cfg) in [("small", GimtpConfig::small()), ("paper", GimtpConfig::paper())] {
        let Ok(model) = Gimtp::init_seeded(&cfg, 1) else {
            eprintln!("cannot build the {name} preset");
            continue;
        };
        let flops = predict_flops_per_group(&cfg);
        println!(
            "preset {name}: {} parameters, {:.2} MFLOP per group (matmuls, fused + 9 modes)",
            model.parameter_count(),
            flops as f64 / 1e6
        );
        let (all, _) = common::scenes(&cfg, 64);
        let Ok(model) = model.with_feature_stats(FeatureStats::from_groups(&all)) else { continue };
        let mut group = c.benchmark_group(format!("predict/{name}"));
        for b in [1usize, 8, 64] {
            let groups = &all[..b];
            group.throughput(Throughput::Elements(b as u64));
            group.bench_with_input(BenchmarkId::from_parameter(b), &b, |bench, _| {
                bench.iter(|| model.predict(std::hint::black_box(groups)).map(|p| p.len()).unwrap_or(0))
            });
        }
        group.finish();
    }
}

criterion_group!(benches, bench_forward);
criterion_main!(benches);
