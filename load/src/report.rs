//! Rows and the report of a load run: a table for people, JSON for programs.

use std::time::Duration;

use serde::Serialize;

use crate::probe::{self, CpuUse, Sample};
use crate::{LoadConfig, Tally};

/// Requests that did not get a right answer, by reason.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize)]
pub struct Failures {
    /// No answer within the timeout.
    pub timeout: u64,
    /// Refused at the client: `max_in_flight` requests were still unanswered.
    pub in_flight_limit: u64,
    /// No daemon served the name (not started, restarting, or died with the request in flight).
    pub no_daemon: u64,
    /// Another limit (service full).
    pub limit: u64,
    /// Rejected by the daemon as a whole.
    pub rejected: u64,
    /// An answer for another request or client, or an ok answer with a non-finite number.
    pub crossed: u64,
    pub transport: u64,
}

impl Failures {
    pub fn total(&self) -> u64 {
        self.timeout
            + self.in_flight_limit
            + self.no_daemon
            + self.limit
            + self.rejected
            + self.crossed
            + self.transport
    }

    pub(crate) fn add(&mut self, o: &Failures) {
        self.timeout += o.timeout;
        self.in_flight_limit += o.in_flight_limit;
        self.no_daemon += o.no_daemon;
        self.limit += o.limit;
        self.rejected += o.rejected;
        self.crossed += o.crossed;
        self.transport += o.transport;
    }
}

/// Round-trip latency of the answered requests, in milliseconds.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct Latency {
    pub p50_ms: f64,
    pub p99_ms: f64,
    pub p999_ms: f64,
    pub max_ms: f64,
}

impl Latency {
    fn of(ns: &mut [u64]) -> Self {
        if ns.is_empty() {
            return Self::default();
        }
        ns.sort_unstable();
        let at = |q: f64| ns[((ns.len() - 1) as f64 * q).round() as usize] as f64 / 1e6;
        Self { p50_ms: at(0.5), p99_ms: at(0.99), p999_ms: at(0.999), max_ms: at(1.0) }
    }
}

/// One interval (or, as the report's `total`, the whole run).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Row {
    /// 1, 2, ... (0 for the total).
    pub interval: usize,
    /// Seconds since the load started, at the end of the row.
    pub t_s: f64,
    pub sent: u64,
    pub answered: u64,
    pub failed: Failures,
    /// Groups by status: ok, invalid, deadline_exceeded, overloaded, model_not_ready, internal.
    pub groups_by_status: [u64; 6],
    pub latency: Latency,
    /// The same over the requests whose every group came back `ok`.
    pub accepted_latency: Latency,
    /// Answered requests with every group `ok`, and with only some.
    pub accepted: u64,
    pub partial: u64,
    /// The daemon at the end of the row (absent when its pid is unknown or it exited).
    pub daemon: Option<Sample>,
    /// The daemon's CPU share and the machine's steal time during the row.
    pub cpu: CpuUse,
}

impl Row {
    pub(crate) fn new(
        interval: usize,
        t: Duration,
        tally: &mut Tally,
        pid: Option<u32>,
        cpu: CpuUse,
    ) -> Self {
        Self {
            interval,
            t_s: t.as_secs_f64(),
            sent: tally.sent,
            answered: tally.answered,
            failed: tally.failures,
            groups_by_status: tally.groups_by_status,
            latency: Latency::of(&mut tally.latencies_ns),
            accepted: tally.accepted_ns.len() as u64,
            partial: tally.partial,
            accepted_latency: Latency::of(&mut tally.accepted_ns),
            daemon: pid.and_then(probe::sample),
            cpu,
        }
    }

    pub const HEADER: &'static str = "   t s     sent answered  failed (timeout in-flight no-daemon other)   \
         ok groups  deadline overloaded invalid internal   p50 ms   p99 ms p99.9 ms   max ms  rss MB   fds  shm  cpu %  steal ms";

    /// The row as a line under [`Row::HEADER`].
    pub fn line(&self) -> String {
        let f = &self.failed;
        let g = &self.groups_by_status;
        let other = f.limit + f.rejected + f.crossed + f.transport;
        let (rss, fds, shm) = self.daemon.map_or(("-".into(), "-".into(), "-".into()), |d| {
            (format!("{:.1}", d.rss_kb as f64 / 1024.0), d.fds.to_string(), d.shm_files.to_string())
        });
        let l = &self.latency;
        let [cpu, steal] = self.cpu.cells();
        format!(
            "{:>6.0} {:>8} {:>8} {:>7} ({:>7} {:>9} {:>9} {:>5}) {:>10} {:>9} {:>10} {:>7} {:>8} {:>8.1} {:>8.1} {:>8.1} {:>8.1} {:>7} {:>5} {:>4} {:>6} {:>9}",
            self.t_s,
            self.sent,
            self.answered,
            f.total(),
            f.timeout,
            f.in_flight_limit,
            f.no_daemon,
            other,
            g[0],
            g[2],
            g[3],
            g[1],
            g[5],
            l.p50_ms,
            l.p99_ms,
            l.p999_ms,
            l.max_ms,
            rss,
            fds,
            shm,
            cpu,
            steal
        )
    }
}

/// What was asked for.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Settings {
    pub service: String,
    pub clients: usize,
    pub rate_hz: f64,
    pub groups: usize,
    pub duration_s: f64,
    pub timeout_ms: f64,
    pub max_in_flight: usize,
    pub cpus: Vec<usize>,
    pub warmup_rounds: usize,
}

/// A whole run.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Report {
    pub settings: Settings,
    pub rows: Vec<Row>,
    pub total: Row,
    /// Requests without a right answer (every failure reason).
    pub lost: u64,
    /// The daemon before the load started.
    pub daemon_before: Option<Sample>,
    /// RSS growth from the end of the first row to the end of the last row under load, in kB
    /// (the first row starts after [`LoadConfig::warmup_rounds`]).
    pub rss_drift_after_warmup_kb: Option<i64>,
    /// The same for the anonymous part of the RSS (heap and stacks): growth there is the
    /// daemon's own memory; the rest of the RSS is mapped files and the first touch of
    /// iceoryx2's preallocated shared-memory segments, bounded by their size.
    pub rss_anon_drift_after_warmup_kb: Option<i64>,
    pub peak_rss_kb: Option<u64>,
    /// Stopped before the configured duration (Ctrl-C): the report covers the time until then.
    pub interrupted: bool,
    /// Why the first failed request failed (the client's error), if one did.
    pub first_failure: Option<String>,
}

impl Report {
    pub(crate) fn new(
        config: &LoadConfig,
        rows: Vec<Row>,
        total: Row,
        crossed: u64,
        before: Option<Sample>,
    ) -> Self {
        debug_assert!(total.failed.crossed >= crossed);
        // Rows under load (the tail row after the last send is left out of the drift).
        let drift = |kb: fn(&Sample) -> u64| {
            let v: Vec<u64> =
                rows.iter().filter(|r| r.sent > 0).filter_map(|r| r.daemon.as_ref().map(kb)).collect();
            match (v.first(), v.last()) {
                (Some(&a), Some(&b)) if v.len() > 1 => Some(b as i64 - a as i64),
                _ => None,
            }
        };
        Self {
            settings: Settings {
                service: config.client.service_name().to_string(),
                clients: config.clients,
                rate_hz: config.rate_hz,
                groups: config.groups,
                duration_s: config.duration.as_secs_f64(),
                timeout_ms: config.timeout.as_secs_f64() * 1e3,
                max_in_flight: config.max_in_flight,
                cpus: config.cpus.clone(),
                warmup_rounds: config.warmup_rounds,
            },
            lost: total.failed.total(),
            peak_rss_kb: rows.iter().filter_map(|r| r.daemon.map(|d| d.rss_kb)).max(),
            rss_drift_after_warmup_kb: drift(|s| s.rss_kb),
            rss_anon_drift_after_warmup_kb: drift(|s| s.rss_anon_kb),
            interrupted: false,
            first_failure: None,
            daemon_before: before,
            rows,
            total,
        }
    }

    /// Whether every request got its own, right answer.
    pub fn nothing_lost(&self) -> bool {
        self.lost == 0 && self.total.sent == self.total.answered
    }
}
