//! Runs the fast engine in a loop for a profiler: `profile_forward [small|paper] [batch] [seconds] [network]`
//! (`THREADS` and `CHUNK` set the session's compute threads and groups per chunk; `FULL=1` puts a
//! vehicle in every slot).

use std::sync::Arc;
use std::time::{Duration, Instant};

use lanecast_benches::{full_scenes, preset, scenes, seeded_model};
use lanecast_engine::{Isa, Network, Session, SessionOptions};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().collect();
    let cfg = preset(args.get(1).map_or("small", String::as_str));
    let b: usize = args.get(2).and_then(|v| v.parse().ok()).unwrap_or(8);
    let secs: f64 = args.get(3).and_then(|v| v.parse().ok()).unwrap_or(5.0);
    let network_only = args.get(4).is_some_and(|v| v == "network");
    let threads: usize = std::env::var("THREADS").ok().and_then(|v| v.parse().ok()).unwrap_or(1);
    let chunk: Option<usize> = std::env::var("CHUNK").ok().and_then(|v| v.parse().ok());
    let model = seeded_model(&cfg)?;
    let net = Arc::new(Network::from_model(&model, Isa::detect())?);
    let mut s = Session::new(net, &SessionOptions { max_batch: b, threads, chunk, ..Default::default() })?;
    let full = std::env::var("FULL").is_ok_and(|v| v == "1");
    let groups = if full { full_scenes(&cfg, b) } else { scenes(&cfg, b) };
    for (i, g) in groups.iter().enumerate() {
        s.stage_input(i, g)?;
    }
    s.run(b)?;
    let cpu0 = thread_cpu_ns();
    let (start, mut n) = (Instant::now(), 0u32);
    let mut times = Vec::new();
    while start.elapsed() < Duration::from_secs_f64(secs) {
        let t = Instant::now();
        if network_only {
            s.run_network_only(b)?
        } else {
            s.run(b)?
        }
        times.push(t.elapsed().as_secs_f64() * 1e3);
        n += 1;
    }
    let cpu = (thread_cpu_ns() - cpu0) as f64 / 1e6 / f64::from(n);
    times.sort_by(f64::total_cmp);
    let flops = lanecast_model::cost::predict_flops_per_group(&cfg) as f64 * b as f64;
    let med = times[times.len() / 2];
    println!(
        "{n} runs, min {:.3} ms, median {med:.3} ms, on-CPU {cpu:.3} ms per run ({:.1} GFLOP/s)",
        times[0],
        flops / cpu / 1e6
    );
    Ok(())
}

/// On-CPU time of this thread in ns (`/proc/thread-self/schedstat`), 0 where unavailable.
fn thread_cpu_ns() -> u64 {
    std::fs::read_to_string("/proc/thread-self/schedstat")
        .ok()
        .and_then(|s| s.split_whitespace().next().and_then(|v| v.parse().ok()))
        .unwrap_or(0)
}
