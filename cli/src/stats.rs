//! `lanecast stats`: prints the running daemon's status record; `lanecast probe`: the readiness
//! probe, answered through the exit code.

use std::time::Duration;

use lanecast_client::json::{status_to_json, wait_strategy_name};
use lanecast_client::protocol::REJECT_REASONS;
use lanecast_client::{read_status, ClientError, DaemonStatus};

#[derive(Debug, clap::Args)]
pub struct Args {
    /// Base service name of the daemon.
    #[arg(long, default_value = lanecast_schema::DEFAULT_SERVICE)]
    service: String,
    /// How long to wait for a status record, in milliseconds (the daemon publishes twice a second).
    #[arg(long, default_value_t = 3000, value_parser = clap::value_parser!(u64).range(1..))]
    timeout_ms: u64,
    /// Print the record as one JSON object (the same numbers; times in ns).
    #[arg(long)]
    json: bool,
}

pub fn run(args: &Args) -> anyhow::Result<()> {
    lanecast_client::protocol::quiet_iceoryx2_logs();
    let s = read_status(&args.service, Duration::from_millis(args.timeout_ms))?;
    if args.json {
        println!("{}", serde_json::to_string_pretty(&status_to_json(&s))?);
    } else {
        print_table(&args.service, &s);
    }
    Ok(())
}

fn print_table(service: &str, s: &DaemonStatus) {
    let us = |ns: u64| ns as f64 / 1000.0;
    println!("lanecastd on '{service}' (pid {}, protocol {})", s.pid, s.protocol_version);
    println!("  uptime            {:.1} s", s.uptime_ns as f64 / 1e9);
    println!("  model version     {:016x}", s.model_version);
    println!("  config hash       {:016x}", s.config_hash);
    println!("  wait strategy     {}", wait_strategy_name(s.wait_strategy));
    println!(
        "  limits            max_batch {}, max_clients {}, max_groups_per_request {}",
        s.max_batch, s.max_clients, s.max_groups_per_request
    );
    println!("  clients           {}", s.connected_clients);
    println!("  requests          {}", s.requests);
    println!("  groups            {}", s.groups);
    println!("  batches           {}", s.batches);
    for (i, reason) in REJECT_REASONS.iter().enumerate() {
        println!("  groups {reason:<18} {}", s.groups_by_status[i]);
    }
    println!(
        "  requests rejected protocol {}, too many groups {}, malformed {}",
        s.requests_rejected[1], s.requests_rejected[2], s.requests_rejected[3]
    );
    println!("  responses lost    {}", s.responses_lost);
    println!(
        "  latency (us)      p50 {:.1}  p99 {:.1}  max {:.1}",
        us(s.latency_p50_ns),
        us(s.latency_p99_ns),
        us(s.latency_max_ns)
    );
    println!("  compute (us)      p50 {:.1}  p99 {:.1}", us(s.compute_p50_ns), us(s.compute_p99_ns));
    println!(
        "  offered load      {:.2} of what the engine computes{}; overload episodes {}",
        f64::from(s.offered_load_permille) / 1e3,
        if s.overloaded != 0 { " (overloaded now)" } else { "" },
        s.overload_episodes
    );
    println!("  reloads           {} (failed {})", s.reloads, s.reload_failures);
    if !s.last_reload_error.is_empty() {
        println!("  last reload error {}", s.last_reload_error.text());
    }
}

/// Exit codes of `lanecast probe` (1 is any other failure, 2 a usage error, as for every command).
pub const PROBE_READY: i32 = 0;
pub const PROBE_NOT_SERVED: i32 = 3;
pub const PROBE_NOT_ANSWERING: i32 = 4;

#[derive(Debug, clap::Args)]
pub struct ProbeArgs {
    /// Base service name of the daemon.
    #[arg(long, default_value = lanecast_schema::DEFAULT_SERVICE)]
    service: String,
    /// How long a live daemon may take to answer, in milliseconds (it publishes twice a second).
    #[arg(long, default_value_t = 2000, value_parser = clap::value_parser!(u64).range(1..))]
    timeout_ms: u64,
}

/// Prints one line and returns the exit code: 0 ready, 3 not served, 4 not answering.
pub fn probe(args: &ProbeArgs) -> anyhow::Result<i32> {
    lanecast_client::protocol::quiet_iceoryx2_logs();
    match read_status(&args.service, Duration::from_millis(args.timeout_ms)) {
        Ok(s) => {
            println!(
                "ready: lanecastd on '{}' (pid {}, model {:016x}, up {:.1} s)",
                args.service,
                s.pid,
                s.model_version,
                s.uptime_ns as f64 / 1e9
            );
            Ok(PROBE_READY)
        }
        Err(e @ ClientError::NoDaemon { .. }) => {
            println!("not served: {e}");
            Ok(PROBE_NOT_SERVED)
        }
        Err(e @ ClientError::Timeout { .. }) => {
            println!("not answering: {e}");
            Ok(PROBE_NOT_ANSWERING)
        }
        Err(e) => Err(e.into()),
    }
}
