//! The fast path against candle's `Gimtp::predict` on real simulated samples and hand-made edge
//! cases, every instruction set this CPU has, both presets and every ablation switch.

mod common;

use common::{max_diff, near_zero_gap, parity_groups, tiny, TestResult};
use lanecast_engine::{Isa, Network, Session, SessionOptions};
use lanecast_model::{force_single_thread, FeatureStats, Gimtp, GimtpConfig, GroupInput};

const TOL: f32 = 1e-5;
/// The portable kernels on a build target without hardware FMA round every product twice.
const TOL_NO_FMA: f32 = 2e-5;

fn isas() -> Vec<Isa> {
    Isa::ALL.into_iter().filter(|i| i.is_supported()).collect()
}

/// Runs `groups` through candle and through the engine with `isa`, `threads` and `chunk`, and
/// asserts every output agrees to [`TOL`]. Returns how many groups had predicted states on
/// eq. 9's zero-gap jump (their future interaction weights are not compared).
fn check(
    model: &Gimtp,
    groups: &[GroupInput],
    isa: Isa,
    threads: usize,
    chunk: Option<usize>,
    future_weights: bool,
) -> Result<usize, Box<dyn std::error::Error>> {
    let no_fma = isa == Isa::Portable && !cfg!(any(target_feature = "fma", target_arch = "aarch64"));
    // Without hardware FMA every product rounds twice; eq. 9-12 amplify that in the predicted
    // states of untrained weights to 3e-4 in the future interaction weights (a tiny ablation,
    // 2026-12-15), and the states themselves (an intermediate the daemon does not serve) of the
    // edge case of a target at 99 m/s among neighbours 990 m away, about 270 std out, to 6e-5
    // (the weights of 2026-12-21). So the portable kernels of such a build are held to the
    // served outputs only (1.5e-5 at worst then).
    let future_weights = future_weights && !no_fma;
    let std = model.feature_stats().std.clone();
    let state_std = (!no_fma).then(|| [std[0], std[1], std[2], std[3]]);
    let want = model.predict(groups)?;
    let net = std::sync::Arc::new(Network::from_model(model, isa)?);
    let opts = SessionOptions { max_batch: 32, threads, chunk, worker_cpu: None };
    let mut session = Session::new(net, &opts)?;
    let mut worst = (0f32, String::new());
    let mut skipped = 0;
    for (c, chunk) in groups.chunks(opts.max_batch).enumerate() {
        for (i, g) in chunk.iter().enumerate() {
            session.stage_input(i, g)?;
        }
        session.run(chunk.len())?;
        for i in 0..chunk.len() {
            let gi = c * opts.max_batch + i;
            let got = session.output(i).ok_or("missing output")?.to_prediction();
            let fragile = near_zero_gap(&groups[gi], &want[gi]);
            skipped += usize::from(fragile);
            let (d, what) = max_diff(&want[gi], &got, future_weights && !fragile, state_std);
            if d > worst.0 {
                worst = (d, format!("group {gi}: {what}"));
            }
        }
    }
    let tol = if no_fma { TOL_NO_FMA } else { TOL };
    assert!(worst.0 <= tol, "{isa}, {threads} thread(s): {} beyond tolerance at {}", worst.0, worst.1);
    Ok(skipped)
}

fn seeded(cfg: &GimtpConfig, seed: u64, groups: &[GroupInput]) -> Result<Gimtp, Box<dyn std::error::Error>> {
    Ok(Gimtp::init_seeded(cfg, seed)?.with_feature_stats(FeatureStats::from_groups(groups))?)
}

#[test]
fn shipped_weights_match_candle_on_200_real_groups() -> TestResult {
    force_single_thread();
    let model = Gimtp::from_safetensors_bytes(lanecast_weights::DEFAULT_SAFETENSORS)?;
    let groups = parity_groups(model.config(), 200);
    assert!(groups.len() >= 200);
    for isa in isas() {
        let skipped = check(&model, &groups, isa, 1, None, true)?;
        // The two hand-made coincident vehicles, and at most one queued vehicle of the
        // simulated jam, may sit on eq. 9's zero-gap jump.
        assert!(skipped <= 3, "{skipped} groups have predicted states within 1 mm of each other");
    }
    // Two threads and odd chunk sizes split the batch differently; answers must not change.
    check(&model, &groups, Isa::detect(), 2, Some(5), true)?;
    Ok(())
}

#[test]
fn paper_preset_matches_candle() -> TestResult {
    force_single_thread();
    let cfg = GimtpConfig::paper();
    let groups = parity_groups(&cfg, 40);
    let model = seeded(&cfg, 5, &groups)?;
    // The detected kernels, and AVX-512's (emulated, where the CPU lacks it: its paper-size
    // tiles take K in several blocks and the GRU in eight weight blocks).
    let avx512 = if Isa::Avx512.is_supported() { Isa::Avx512 } else { Isa::Avx512Emulated };
    let mut isas = vec![Isa::detect(), avx512];
    isas.dedup();
    for isa in isas.into_iter().filter(|i| i.is_supported()) {
        check(&model, &groups, isa, 1, None, true)?;
    }
    Ok(())
}

#[test]
fn every_ablation_matches_candle() -> TestResult {
    force_single_thread();
    let base = tiny();
    let groups = parity_groups(&base, 30);
    let odd =
        GimtpConfig { dgcn_hidden: 12, mlp_v: 20, mlp_d1: 36, gru_hidden: 20, mlp_d2: 9, ..base.clone() };
    for (name, cfg) in [
        ("plain_gcn", GimtpConfig { plain_gcn: true, ..base.clone() }),
        ("no_future_encoder", GimtpConfig { no_future_encoder: true, ..base.clone() }),
        ("no_feature_fusion", GimtpConfig { no_feature_fusion: true, ..base.clone() }),
        ("no cv_residual, K = 3", GimtpConfig { cv_residual: false, cheb_k: 3, ..base.clone() }),
        ("roughness input", GimtpConfig { roughness_input: true, ..base.clone() }),
        (
            "all three ablations",
            GimtpConfig { plain_gcn: true, no_future_encoder: true, no_feature_fusion: true, ..base.clone() },
        ),
        ("odd widths", odd),
    ] {
        let model = seeded(&cfg, 3, &groups)?;
        for isa in isas() {
            check(&model, &groups, isa, 1, Some(7), true).map_err(|e| format!("{name}: {e}"))?;
        }
    }
    Ok(())
}
