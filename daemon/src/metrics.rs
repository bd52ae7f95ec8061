//! Prometheus text-format export (`--metrics-addr`): `GET /metrics` on a thread of its own,
//! encoded by `prometheus-client` from the status record and histograms the serving thread
//! publishes every status period (so the serving thread does no more work for it).

use std::net::SocketAddr;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;

use lanecast_schema::protocol::REJECT_REASONS;
use prometheus_client::collector::Collector;
use prometheus_client::encoding::{DescriptorEncoder, EncodeMetric, NoLabelSet};
use prometheus_client::metrics::counter::ConstCounter;
use prometheus_client::metrics::gauge::ConstGauge;
use prometheus_client::metrics::MetricType;
use prometheus_client::registry::Registry;
use tracing::info;

use crate::scrape::{self, Answer};
use crate::stats::{Histogram, StatusHandle, BUCKET_BOUNDS_NS};

/// The content type of the Prometheus text format 0.0.4.
pub const CONTENT_TYPE: &str = "text/plain; version=0.0.4; charset=utf-8";

/// Reads the published record at every scrape.
#[derive(Debug)]
struct StatusCollector(StatusHandle);

fn counter(e: &mut DescriptorEncoder, name: &str, help: &str, v: u64) -> Result<(), std::fmt::Error> {
    ConstCounter::new(v).encode(e.encode_descriptor(name, help, None, MetricType::Counter)?)
}

fn gauge(e: &mut DescriptorEncoder, name: &str, help: &str, v: f64) -> Result<(), std::fmt::Error> {
    ConstGauge::new(v).encode(e.encode_descriptor(name, help, None, MetricType::Gauge)?)
}

fn histogram(
    e: &mut DescriptorEncoder,
    name: &str,
    help: &str,
    h: &Histogram,
) -> Result<(), std::fmt::Error> {
    let buckets: Vec<(f64, u64)> =
        BUCKET_BOUNDS_NS.iter().map(|&b| b as f64 * 1e-9).chain([f64::INFINITY]).zip(h.counts).collect();
    e.encode_descriptor(name, help, None, MetricType::Histogram)?.encode_histogram::<NoLabelSet>(
        h.sum_ns as f64 * 1e-9,
        h.count,
        &buckets,
        None,
    )
}

impl Collector for StatusCollector {
    fn encode(&self, mut e: DescriptorEncoder) -> Result<(), std::fmt::Error> {
        let p = self.0.published();
        let s = &p.status;
        counter(&mut e, "lanecast_requests", "Requests received.", s.requests)?;
        {
            let mut groups = e.encode_descriptor(
                "lanecast_groups",
                "Groups answered, by status.",
                None,
                MetricType::Counter,
            )?;
            for (reason, n) in REJECT_REASONS.iter().zip(s.groups_by_status) {
                ConstCounter::new(n).encode(groups.encode_family(&[("status", *reason)])?)?;
            }
        }
        {
            let mut rejected = e.encode_descriptor(
                "lanecast_requests_rejected",
                "Requests rejected as a whole, by reason.",
                None,
                MetricType::Counter,
            )?;
            for (i, reason) in ["protocol_mismatch", "too_many_groups", "malformed"].iter().enumerate() {
                ConstCounter::new(s.requests_rejected[i + 1])
                    .encode(rejected.encode_family(&[("reason", *reason)])?)?;
            }
        }
        counter(
            &mut e,
            "lanecast_responses_lost",
            "Responses that could not be delivered.",
            s.responses_lost,
        )?;
        counter(&mut e, "lanecast_batches", "Forward passes.", s.batches)?;
        counter(&mut e, "lanecast_reloads", "Weights reloads swapped in.", s.reloads)?;
        counter(
            &mut e,
            "lanecast_reload_failures",
            "Weights reloads refused (the old model kept serving).",
            s.reload_failures,
        )?;
        gauge(&mut e, "lanecast_connected_clients", "Client connections.", f64::from(s.connected_clients))?;
        counter(
            &mut e,
            "lanecast_overload_episodes",
            "Times the daemon entered sustained overload (queue cut to overload_delay_ms).",
            s.overload_episodes,
        )?;
        gauge(
            &mut e,
            "lanecast_overloaded",
            "1 while clients offer more than the engine computes or keep a standing queue, else 0.",
            f64::from(s.overloaded),
        )?;
        gauge(
            &mut e,
            "lanecast_offered_load",
            "Groups offered per second times the compute cost per group (1 = the engine busy all the time).",
            f64::from(s.offered_load_permille) / 1e3,
        )?;
        gauge(
            &mut e,
            "lanecast_uptime_seconds",
            "Time since the daemon started serving.",
            s.uptime_ns as f64 * 1e-9,
        )?;
        {
            let (model, config) = (format!("{:016x}", s.model_version), format!("{:016x}", s.config_hash));
            let mut info = e.encode_descriptor(
                "lanecast_model_info",
                "The serving model (value 1).",
                None,
                MetricType::Gauge,
            )?;
            ConstGauge::new(1i64).encode(
                info.encode_family(&[("model_version", model.as_str()), ("config_hash", config.as_str())])?,
            )?;
        }
        histogram(
            &mut e,
            "lanecast_request_latency_seconds",
            "Daemon-side latency per request, receive to response sent.",
            &p.latency,
        )?;
        histogram(&mut e, "lanecast_batch_compute_seconds", "Forward-pass time per batch.", &p.compute)
    }
}

/// The exporter's HTTP server; stops when dropped.
#[derive(Debug)]
pub struct MetricsExporter {
    stop: Arc<AtomicBool>,
    thread: Option<std::thread::JoinHandle<()>>,
    addr: SocketAddr,
}

impl MetricsExporter {
    /// Binds `addr` (an error names it) and serves `/metrics` from `status` on its own thread
    /// ([`crate::scrape`]: a bounded set of connections, none held longer than 2 s).
    pub fn spawn(addr: SocketAddr, status: StatusHandle) -> anyhow::Result<Self> {
        let (listener, addr) = scrape::bind(addr)?;
        let mut registry = Registry::default();
        registry.register_collector(Box::new(StatusCollector(status)));
        let stop = Arc::new(AtomicBool::new(false));
        let flag = stop.clone();
        let thread = std::thread::Builder::new()
            .name("lanecastd-metrics".into())
            .spawn(move || scrape::serve(&listener, &flag, || encode(&registry)))?;
        info!("Prometheus metrics on http://{addr}/metrics");
        Ok(Self { stop, thread: Some(thread), addr })
    }

    /// The address it listens on (the bound port when 0 was asked for).
    pub fn addr(&self) -> SocketAddr {
        self.addr
    }
}

fn encode(registry: &Registry) -> Answer {
    let mut body = String::new();
    match prometheus_client::encoding::prometheus_text::encode(&mut body, registry) {
        Ok(()) => Answer { status: "200 OK", content_type: CONTENT_TYPE, body },
        Err(e) => Answer {
            status: "500 Internal Server Error",
            content_type: "text/plain; charset=utf-8",
            body: format!("encoding failed: {e}\n"),
        },
    }
}

impl Drop for MetricsExporter {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}
