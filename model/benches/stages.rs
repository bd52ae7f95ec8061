//! Per-stage timing of one predict-shaped forward pass (diagnostic; prints milliseconds).

use std::time::Instant;

use candle_core::{DType, Device, Tensor};
use candle_nn::{VarBuilder, VarMap};
use lanecast_model::decoder::MultiModalDecoder;
use lanecast_model::encoder::{FutureEncoder, HistoryEncoder};
use lanecast_model::intention::IntentionPredictor;
use lanecast_model::{build_batch, force_single_thread, GimtpConfig};

#[path = "../tests/common/mod.rs"]
mod common;

/// On-CPU time of this thread in ns (Linux `/proc/thread-self/schedstat`, first field), so that
/// the numbers mean something on a loaded machine. 0 where unavailable.
fn thread_cpu_ns() -> u64 {
    std::fs::read_to_string("/proc/thread-self/schedstat")
        .ok()
        .and_then(|s| s.split_whitespace().next().and_then(|v| v.parse().ok()))
        .unwrap_or(0)
}

fn time<T>(label: &str, reps: usize, mut f: impl FnMut() -> T) {
    let _ = f();
    let (t0, c0) = (Instant::now(), thread_cpu_ns());
    for _ in 0..reps {
        std::hint::black_box(f());
    }
    let wall = t0.elapsed().as_secs_f64() * 1e3 / reps as f64;
    let cpu = (thread_cpu_ns() - c0) as f64 / 1e6 / reps as f64;
    println!("{label:>24}: wall {wall:8.3} ms   on-cpu {cpu:8.3} ms");
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    force_single_thread();
    let cfg = match std::env::var("STAGES_PRESET").as_deref() {
        Ok("paper") => GimtpConfig::paper(),
        Ok("tiny") => GimtpConfig {
            dgcn_hidden: 32,
            mlp_v: 32,
            mlp_o: 32,
            lat_mlp: 32,
            lon_mlp: 32,
            gru_hidden: 32,
            mlp_d1: 32,
            mlp_d2: 32,
            ..GimtpConfig::small()
        },
        _ => GimtpConfig::small(),
    };
    let seeded = lanecast_model::Gimtp::init_seeded(&cfg, 1)?;
    let model =
        lanecast_model::Gimtp::from_safetensors_bytes(&seeded.to_safetensors_bytes(&Default::default())?)?;
    println!(
        "params {} flops/group {}",
        model.parameter_count(),
        lanecast_model::cost::predict_flops_per_group(&cfg)
    );
    let dev = Device::Cpu;
    let vm = VarMap::new();
    let vb = VarBuilder::from_varmap(&vm, DType::F32, &dev);
    let hist = HistoryEncoder::new(&cfg, vb.pp("h"))?;
    let fut = FutureEncoder::new(&cfg, vb.pp("f"))?;
    let intent = IntentionPredictor::new(&cfg, vb.pp("i"))?;
    let dec = MultiModalDecoder::new(&cfg, vb.pp("d"), vb.pp("fu"))?;
    let a = Tensor::randn(0f32, 1.0, (640, 64), &dev)?;
    let w = Tensor::randn(0f32, 1.0, (64, 64), &dev)?;
    let wt = w.t()?;
    let wc = wt.contiguous()?;
    time("mm 640x64x64 contig", 200, || a.matmul(&wc).map(|_| ()));
    time("mm 640x64x64 transp", 200, || a.matmul(&wt).map(|_| ()));
    time("sigmoid 640x64", 200, || candle_nn::ops::sigmoid(&a).map(|_| ()));
    time("add 640x64", 200, || (&a + &a).map(|_| ()));
    time("tanh 640x64", 200, || a.tanh().map(|_| ()));
    if std::env::var("STAGES_MICRO").is_ok() {
        return Ok(());
    }
    for b in [1usize, 8, 64] {
        println!("batch {b}");
        let (groups, _) = common::scenes(&cfg, b);
        time("build_batch", 20, || build_batch(&cfg, &groups, None, &dev).map(|_| ()));
        let batch = build_batch(&cfg, &groups, None, &dev)?;
        let x = batch.features.clone();
        let now = batch.mask.narrow(1, cfg.t_hist - 1, 1)?;
        time("hist_encoder", 20, || hist.forward(&x, &batch.supports).map(|_| ()));
        time("future_encoder", 20, || fut.forward(&x, &batch.supports, &now).map(|_| ()));
        let l = cfg.encoded_len();
        let h = Tensor::randn(0f32, 1.0, (b, l, 9 * cfg.dgcn_hidden), &dev)?;
        time("intention", 20, || intent.forward(&h).map(|_| ()));
        let m = Tensor::rand(0f32, 1.0, (b, 10, cfg.f_fut, 6), &dev)?;
        let cv = Tensor::zeros((b, 1, cfg.f_fut, 2), DType::F32, &dev)?;
        time("decoder.embed", 20, || dec.embed(&h, &m).map(|_| ()));
        let e = dec.embed(&h, &m)?;
        time("decoder.gru", 20, || dec.gru().forward(&e).map(|_| ()));
        time("decoder (all)", 20, || dec.forward(&h, &m, &cv).map(|_| ()));
        time("predict (plain tensors)", 20, || model.predict(&groups).map(|_| ()));
        time("predict (vars)", 20, || seeded.predict(&groups).map(|_| ()));
    }
    Ok(())
}
