//! `lanecast soak`: open-loop clients against `lanecastd` at a given rate, group count and
//! duration (pinned to CPUs on request), a row per interval, a JSON report, and a non-zero exit
//! status when any request went without its own answer or the daemon kept shared-memory files.

use std::path::PathBuf;
use std::time::{Duration, Instant};

use anyhow::Context;
use lanecast_client::{ClientConfig, WaitStrategy};
use lanecast_load::{probe, LoadConfig, Report, Row};

use crate::daemon::{connect_or_start, Start};
use crate::interrupt::Interrupt;

#[derive(Debug, clap::Args)]
pub struct Args {
    /// Base service name; a lanecastd is started on it unless one already serves it.
    #[arg(long, default_value = lanecast_schema::DEFAULT_SERVICE)]
    service: String,
    /// The lanecastd executable to start (default: next to this one, else on PATH).
    #[arg(long)]
    daemon: Option<PathBuf>,
    /// A flag for the started lanecastd (repeatable), e.g. --daemon-arg=--max-batch=32.
    #[arg(long = "daemon-arg", allow_hyphen_values = true)]
    daemon_args: Vec<String>,
    /// CPUs to pin the started lanecastd to, e.g. 0 or 0,1.
    #[arg(long, value_delimiter = ',')]
    daemon_cpus: Vec<usize>,
    /// Client threads, each its own connection.
    #[arg(long, default_value_t = 4, value_parser = crate::at_least_one)]
    clients: usize,
    /// Requests per second of each client (open loop: sent on schedule, answered or not).
    #[arg(long, default_value_t = 10.0)]
    rate: f64,
    /// Vehicle groups per request.
    #[arg(long, default_value_t = 32)]
    groups: usize,
    /// Duration in minutes (fractions allowed).
    #[arg(long, default_value_t = 60.0)]
    minutes: f64,
    /// Length of a report row in seconds.
    #[arg(long, default_value_t = 60, value_parser = crate::at_least_one)]
    interval_s: usize,
    /// A request not answered within this is lost.
    #[arg(long, default_value_t = 1000)]
    timeout_ms: u64,
    /// Per-request deadline sent to the daemon (0 = the daemon's max_queue_delay only).
    #[arg(long, default_value_t = 0)]
    budget_ms: u64,
    /// Requests each client may have in flight.
    #[arg(long, default_value_t = 4, value_parser = crate::at_least_one)]
    max_in_flight: usize,
    /// Rounds of a full window (max-in-flight requests at once from every client) before the
    /// measured load, not counted: the daemon's deepest queue touches its memory once, so the
    /// RSS drift shows growth, not the first touch of preallocated shared memory.
    #[arg(long, default_value_t = LoadConfig::default().warmup_rounds)]
    warmup_rounds: usize,
    /// CPUs to pin the client threads to (round robin), e.g. 0,1.
    #[arg(long, value_delimiter = ',')]
    cpus: Vec<usize>,
    /// How the clients wait: spin, block, hybrid or `hybrid:<us>`.
    #[arg(long, default_value = "block")]
    wait: String,
    /// iceoryx2 configuration file (the daemon's).
    #[arg(long)]
    iceoryx2_config: Option<PathBuf>,
    /// Write the report as JSON to this file.
    #[arg(long)]
    json: Option<PathBuf>,
}

pub fn run(args: &Args) -> anyhow::Result<()> {
    anyhow::ensure!(args.rate > 0.0 && args.rate.is_finite(), "--rate must be positive");
    anyhow::ensure!(args.minutes > 0.0 && args.minutes.is_finite(), "--minutes must be positive");
    anyhow::ensure!((1..=256).contains(&args.groups), "--groups must be 1 to 256");
    lanecast_client::protocol::quiet_iceoryx2_logs();
    let wait: WaitStrategy = args.wait.parse().map_err(|e: String| anyhow::anyhow!(e))?;
    let mut client = ClientConfig::new()
        .service(&args.service)
        .wait_strategy(wait)
        .budget(Duration::from_millis(args.budget_ms));
    if let Some(path) = &args.iceoryx2_config {
        client = client.iceoryx2_config(path);
    }
    // Ctrl-C from here on stops the load, or the wait for the daemon, instead of the process.
    let interrupt = Interrupt::catch()?;
    let start = Start {
        args: args.daemon_args.clone(),
        cpus: args.daemon_cpus.clone(),
        interrupt: Some(interrupt.clone()),
    };
    let (probe_client, owned) = connect_or_start(
        &client.clone().max_groups_per_request(args.groups),
        args.daemon.as_deref(),
        &start,
    )?;
    drop(probe_client);
    let status = lanecast_client::read_status_with(
        &args.service,
        args.iceoryx2_config.as_deref(),
        Duration::from_secs(5),
    )
    .context("reading the daemon's status record")?;
    let pid = u32::try_from(status.pid).ok();
    let config = LoadConfig {
        client,
        clients: args.clients,
        rate_hz: args.rate,
        groups: args.groups,
        duration: Duration::from_secs_f64(args.minutes * 60.0),
        timeout: Duration::from_millis(args.timeout_ms),
        max_in_flight: args.max_in_flight,
        interval: Duration::from_secs(args.interval_s as u64),
        cpus: args.cpus.clone(),
        first_stream: 0,
        warmup_rounds: args.warmup_rounds,
    };
    println!(
        "soak: {} clients x {} Hz x {} groups for {} min against lanecastd pid {} on '{}' ({} groups/s offered; \
         {} warm-up rounds of {} requests per client first)",
        args.clients,
        args.rate,
        args.groups,
        args.minutes,
        status.pid,
        args.service,
        args.clients as f64 * args.rate * args.groups as f64,
        args.warmup_rounds,
        args.max_in_flight
    );
    println!("{}", Row::HEADER);
    let report =
        lanecast_load::run_until(&config, pid, || interrupt.requested(), |row| println!("{}", row.line()));
    println!("{}", "-".repeat(Row::HEADER.len()));
    println!("{}", report.total.line());
    let after = pid.map(|pid| shm_files_settle(pid, report.daemon_before.map(|s| s.shm_files)));
    summary(&report, after);
    if let Some(path) = &args.json {
        let json = serde_json::json!({ "report": report, "daemon_after": after });
        std::fs::write(path, serde_json::to_string_pretty(&json)? + "\n")
            .with_context(|| format!("writing {}", path.display()))?;
        println!("report written to {}", path.display());
    }
    drop(owned);
    anyhow::ensure!(
        !report.interrupted,
        "interrupted after {:.0} s of {:.0}: the rows and the report above cover the time until then",
        report.total.t_s,
        args.minutes * 60.0
    );
    let kept_files = matches!((report.daemon_before, after), (Some(b), Some(a)) if a.shm_files > b.shm_files);
    let first = report.first_failure.as_ref().map_or(String::new(), |e| format!("; the first: {e}"));
    anyhow::ensure!(report.nothing_lost(), "{} of {} requests lost{first}", report.lost, report.total.sent);
    anyhow::ensure!(!kept_files, "the daemon holds more shared-memory files than before the load");
    Ok(())
}

/// The daemon after the clients left, once its shared-memory files are back to `before` (or
/// after 10 s).
fn shm_files_settle(pid: u32, before: Option<u64>) -> probe::Sample {
    let start = Instant::now();
    loop {
        let s = probe::sample(pid).unwrap_or_default();
        if before.is_none_or(|b| s.shm_files <= b) || start.elapsed() > Duration::from_secs(10) {
            return s;
        }
        std::thread::sleep(Duration::from_millis(100));
    }
}

fn summary(r: &Report, after: Option<probe::Sample>) {
    let t = &r.total;
    println!(
        "{} sent, {} answered, {} lost; latency p50 {:.1} ms, p99 {:.1} ms, p99.9 {:.1} ms, max {:.1} ms",
        t.sent, t.answered, r.lost, t.latency.p50_ms, t.latency.p99_ms, t.latency.p999_ms, t.latency.max_ms
    );
    let g = &t.groups_by_status;
    println!(
        "groups: {} ok, {} deadline_exceeded, {} overloaded, {} invalid, {} internal",
        g[0], g[2], g[3], g[1], g[5]
    );
    let a = &t.accepted_latency;
    let [cpu, steal] = t.cpu.cells();
    println!(
        "{} requests with every group ok: p50 {:.1} ms, p99 {:.1} ms, max {:.1} ms; {} with only some; \
         daemon CPU {} %, steal {} ms",
        t.accepted, a.p50_ms, a.p99_ms, a.max_ms, t.partial, cpu, steal
    );
    if let (Some(b), Some(a)) = (r.daemon_before, after) {
        let mb = |kb: u64| kb as f64 / 1024.0;
        println!(
            "daemon: RSS {:.1} MB before, peak {:.1} MB, drift after the first row {} kB ({} kB of it \
             anonymous); fds {} -> {}; shm files {} -> {}",
            mb(b.rss_kb),
            mb(r.peak_rss_kb.unwrap_or(0)),
            r.rss_drift_after_warmup_kb.map_or("-".into(), |d| d.to_string()),
            r.rss_anon_drift_after_warmup_kb.map_or("-".into(), |d| d.to_string()),
            b.fds,
            a.fds,
            b.shm_files,
            a.shm_files
        );
    }
}
