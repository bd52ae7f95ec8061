//! Daemon configuration: defaults, a TOML file (`--config`), then command-line flags.

use std::path::PathBuf;
use std::time::Duration;

use lanecast_schema::protocol::WaitStrategy;
use serde::Deserialize;

/// Everything `lanecastd` can be configured with. Every field has a default, so a TOML file
/// may set any subset:
///
/// ```toml
/// service = "lanecast"
/// wait = "hybrid:50"        # spin | block | hybrid | hybrid:<spin budget in us>
/// max_batch = 64            # groups per forward pass
/// max_clients = 64
/// max_nodes = 72            # iceoryx2 nodes on each service (default: max_clients + 8)
/// max_requests_per_client = 4
/// max_groups_per_request = 64
/// max_queue_groups = 512    # groups waiting for compute; beyond, `overloaded`
/// max_queue_delay_ms = 100  # older groups get `deadline_exceeded`; 0 = no limit
/// overload_delay_ms = 20    # under sustained overload the queue holds this much; 0 = off
/// batch_slice_ms = 0.5      # with several clients, a batch computes in about this; 0 = off
/// compute_threads = 1       # 1, or 2: a compute worker takes half of every batch
/// pin_cpu = 0               # optional: pin the serving thread to this CPU
/// worker_cpu = 1            # optional: pin the compute worker (compute_threads = 2)
/// iceoryx2_config = "/etc/lanecast/iceoryx2.toml"   # optional; else iceoryx2's defaults
/// weights = "weights/default.safetensors"           # optional
/// metrics_addr = "127.0.0.1:9464"                   # optional: Prometheus /metrics
/// ```
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct DaemonConfig {
    pub service: String,
    /// Wait strategy as text; see [`DaemonConfig::wait_strategy`].
    pub wait: String,
    pub max_batch: usize,
    pub max_clients: usize,
    /// iceoryx2 nodes allowed on each service; `None` means `max_clients + 8` (a node per
    /// client, the daemon's, and some room for `lanecast stats` and clients being cleaned up).
    pub max_nodes: Option<usize>,
    pub max_requests_per_client: usize,
    pub max_groups_per_request: usize,
    pub max_queue_groups: usize,
    /// Longest a request may wait for its compute to start before its groups are answered
    /// `deadline_exceeded` (the daemon's default deadline, like Triton's queue timeout); a
    /// request's own `budget_ns` can only shorten it, and it alone still applies once the
    /// compute has started. 0 disables it.
    pub max_queue_delay_ms: u64,
    /// Under sustained overload (clients offer more groups per second than the engine computes,
    /// for longer than a burst: [`crate::admission::Pressure`]) the queue holds only what the
    /// engine computes in this long, and a request not admitted within it is answered
    /// `overloaded`: accepted requests stay fast and the rest learn it early, instead of every
    /// request waiting out `max_queue_delay_ms`. 0 disables it.
    pub overload_delay_ms: u64,
    /// With more than one client connected, a batch holds no more groups than the engine
    /// computes in about this long (from its measured cost per group), so that a short request
    /// waits at most about one slice for another client's long one. 0 disables it; fractions
    /// of a millisecond are allowed (the default, 0.5, is about one small-preset group).
    pub batch_slice_ms: f64,
    /// iceoryx2 configuration file. Without it the daemon uses iceoryx2's built-in defaults
    /// and never reads `config/iceoryx2.toml` of its working directory.
    pub iceoryx2_config: Option<PathBuf>,
    /// Compute threads of the engine: 1, or 2 (the serving thread and one worker, each on half
    /// of a batch). 0 means 1.
    pub compute_threads: usize,
    /// Pin the serving thread (which also computes) to this CPU.
    pub pin_cpu: Option<usize>,
    /// Pin the compute worker (`compute_threads = 2`) to this CPU.
    pub worker_cpu: Option<usize>,
    pub weights: Option<PathBuf>,
    /// Serve Prometheus metrics (`GET /metrics`) on this address; off when `None`.
    pub metrics_addr: Option<std::net::SocketAddr>,
}

impl Default for DaemonConfig {
    fn default() -> Self {
        Self {
            service: lanecast_schema::DEFAULT_SERVICE.to_string(),
            wait: "hybrid:50".to_string(),
            max_batch: 64,
            max_clients: 64,
            max_nodes: None,
            max_requests_per_client: 4,
            max_groups_per_request: 64,
            max_queue_groups: 512,
            max_queue_delay_ms: 100,
            overload_delay_ms: 20,
            batch_slice_ms: 0.5,
            compute_threads: 1,
            iceoryx2_config: None,
            pin_cpu: None,
            worker_cpu: None,
            weights: None,
            metrics_addr: None,
        }
    }
}

/// The longest config file read: the sample one is 2 kB, and `/dev/zero` once filled the memory.
const MAX_CONFIG_BYTES: u64 = 1 << 20;

fn read_config(path: &std::path::Path) -> std::io::Result<String> {
    use std::io::Read;
    let meta = std::fs::metadata(path)?;
    if !meta.is_file() {
        return Err(std::io::Error::new(std::io::ErrorKind::InvalidInput, "not a regular file"));
    }
    let mut text = String::new();
    std::fs::File::open(path)?.take(MAX_CONFIG_BYTES + 1).read_to_string(&mut text)?;
    if text.len() as u64 > MAX_CONFIG_BYTES {
        return Err(std::io::Error::new(std::io::ErrorKind::InvalidData, "longer than 1 MiB"));
    }
    Ok(text)
}

impl DaemonConfig {
    pub fn from_toml_file(path: &std::path::Path) -> anyhow::Result<Self> {
        let text =
            read_config(path).map_err(|e| anyhow::anyhow!("reading config file {}: {e}", path.display()))?;
        toml::from_str(&text).map_err(|e| anyhow::anyhow!("config file {}: {e}", path.display()))
    }

    pub fn wait_strategy(&self) -> anyhow::Result<WaitStrategy> {
        self.wait.parse().map_err(|e: String| anyhow::anyhow!(e))
    }

    /// The iceoryx2 node limit of each service.
    pub fn max_nodes(&self) -> usize {
        self.max_nodes.unwrap_or(self.max_clients + 8)
    }

    /// The daemon-side deadline of every group, if any.
    pub fn max_queue_delay(&self) -> Option<Duration> {
        (self.max_queue_delay_ms > 0).then(|| Duration::from_millis(self.max_queue_delay_ms))
    }

    /// How long the queue and the admission wait may be under sustained overload, if cut.
    pub fn overload_delay(&self) -> Option<Duration> {
        (self.overload_delay_ms > 0).then(|| Duration::from_millis(self.overload_delay_ms))
    }

    /// The longest wait before compute that is not yet a standing queue (admission's
    /// `Pressure`): the overload delay, else the queue delay, else the default overload delay.
    pub fn standing_queue_target(&self) -> Duration {
        self.overload_delay()
            .or(self.max_queue_delay())
            .unwrap_or(Duration::from_millis(Self::default().overload_delay_ms))
    }

    pub fn batch_slice(&self) -> Option<Duration> {
        (self.batch_slice_ms > 0.0).then(|| Duration::from_secs_f64(self.batch_slice_ms / 1e3))
    }

    /// Requests the daemon may hold at once: every client's active requests, twice (iceoryx2
    /// lets a client that dropped a request send a new one before the daemon answered the old).
    pub fn max_held_requests(&self) -> usize {
        2 * self.max_clients * self.max_requests_per_client
    }

    /// Rejects values the server cannot work with, saying which limit is wrong.
    pub fn check(&self) -> anyhow::Result<()> {
        self.wait_strategy()?;
        let positive = [
            ("max_batch", self.max_batch),
            ("max_clients", self.max_clients),
            ("max_requests_per_client", self.max_requests_per_client),
            ("max_groups_per_request", self.max_groups_per_request),
            ("max_queue_groups", self.max_queue_groups),
        ];
        if let Some((name, _)) = positive.iter().find(|(_, v)| *v == 0) {
            anyhow::bail!("{name} must be at least 1");
        }
        if !(0.0..=1e6).contains(&self.batch_slice_ms) {
            anyhow::bail!("batch_slice_ms = {}: must be between 0 (off) and 1e6 ms", self.batch_slice_ms);
        }
        if self.max_queue_delay_ms > 0 && self.overload_delay_ms > self.max_queue_delay_ms {
            anyhow::bail!(
                "overload_delay_ms {} exceeds max_queue_delay_ms {}: under overload the queue is cut, \
                 never lengthened; lower overload_delay_ms or set it to 0 (off)",
                self.overload_delay_ms,
                self.max_queue_delay_ms
            );
        }
        if self.compute_threads > 2 {
            anyhow::bail!(
                "compute_threads = {}: the engine runs on 1 or 2 threads (the serving thread and one worker)",
                self.compute_threads
            );
        }
        lanecast_schema::check_base_name(&self.service)?;
        if self.max_queue_groups < self.max_groups_per_request {
            anyhow::bail!(
                "max_queue_groups {} is smaller than max_groups_per_request {}: no full request could \
                 ever be queued; raise max_queue_groups",
                self.max_queue_groups,
                self.max_groups_per_request
            );
        }
        if self.max_batch > self.max_queue_groups {
            anyhow::bail!(
                "max_batch {} exceeds max_queue_groups {}: a batch is taken from the queued groups, so \
                 it can never be larger (and its memory is reserved at start); lower max_batch",
                self.max_batch,
                self.max_queue_groups
            );
        }
        if self.worker_cpu.is_some() && self.compute_threads < 2 {
            anyhow::bail!("worker_cpu pins the compute worker, which only compute_threads = 2 starts");
        }
        // Group slots are indexed with u16 in the queue.
        if self.max_queue_groups > lanecast_schema::MAX_QUEUE_GROUPS {
            anyhow::bail!(
                "max_queue_groups {} exceeds {}",
                self.max_queue_groups,
                lanecast_schema::MAX_QUEUE_GROUPS
            );
        }
        if self.max_nodes() <= self.max_clients {
            anyhow::bail!(
                "max_nodes {} must exceed max_clients {} (every client is a node, and so is the daemon)",
                self.max_nodes(),
                self.max_clients
            );
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn toml_subset_and_defaults() {
        let c: DaemonConfig =
            toml::from_str("service = \"x\"\nwait = \"block\"\nmax_batch = 8\n").expect("parses");
        assert_eq!(c.service, "x");
        assert_eq!(c.max_batch, 8);
        assert_eq!(c.max_clients, DaemonConfig::default().max_clients);
        assert_eq!(c.max_nodes(), c.max_clients + 8);
        assert_eq!(c.wait_strategy().expect("valid"), WaitStrategy::Block);
        assert!(toml::from_str::<DaemonConfig>("bogus = 1").is_err());
        assert!(DaemonConfig { max_batch: 0, ..Default::default() }.check().is_err());
        assert!(DaemonConfig { max_queue_groups: 8, ..Default::default() }.check().is_err());
        assert!(DaemonConfig { max_nodes: Some(64), ..Default::default() }.check().is_err());
        assert_eq!(DaemonConfig { max_queue_delay_ms: 0, ..Default::default() }.max_queue_delay(), None);
        assert!(DaemonConfig { compute_threads: 3, ..Default::default() }.check().is_err());
        let unnamed = DaemonConfig { service: String::new(), ..Default::default() }.check();
        assert!(unnamed.is_err_and(|e| e.to_string().contains("the service name is empty")));
        assert!(DaemonConfig { overload_delay_ms: 101, ..Default::default() }.check().is_err());
        let no_limit = DaemonConfig { max_queue_delay_ms: 0, overload_delay_ms: 500, ..Default::default() };
        assert!(no_limit.check().is_ok());
        assert_eq!(DaemonConfig { overload_delay_ms: 0, ..Default::default() }.overload_delay(), None);
        for bad in [-1.0, f64::NAN, f64::INFINITY] {
            assert!(DaemonConfig { batch_slice_ms: bad, ..Default::default() }.check().is_err(), "{bad}");
        }
        let c: DaemonConfig = toml::from_str("batch_slice_ms = 3\n").expect("an integer parses");
        assert_eq!(c.batch_slice(), Some(Duration::from_millis(3)));
        let c: DaemonConfig = toml::from_str("batch_slice_ms = 0.25\n").expect("a fraction parses");
        assert_eq!(c.batch_slice(), Some(Duration::from_micros(250)));
        assert_eq!(DaemonConfig { batch_slice_ms: 0.0, ..Default::default() }.batch_slice(), None);
        let c: DaemonConfig =
            toml::from_str("compute_threads = 2\npin_cpu = 0\nworker_cpu = 1\n").expect("parses");
        assert_eq!((c.compute_threads, c.pin_cpu, c.worker_cpu), (2, Some(0), Some(1)));
    }

    /// The sample config in the repository parses, passes the checks, and says what it claims:
    /// the defaults, plus a weights file and a metrics address. A literal of every field, so a
    /// new field must be added here (and to the sample).
    #[test]
    fn sample_config_is_true() {
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("lanecastd.toml");
        let c = DaemonConfig::from_toml_file(&path).expect("daemon/lanecastd.toml parses");
        c.check().expect("daemon/lanecastd.toml passes the checks");
        let d = DaemonConfig::default();
        let want = DaemonConfig {
            service: d.service.clone(),
            wait: d.wait.clone(),
            max_batch: d.max_batch,
            max_clients: d.max_clients,
            max_nodes: Some(d.max_nodes()),
            max_requests_per_client: d.max_requests_per_client,
            max_groups_per_request: d.max_groups_per_request,
            max_queue_groups: d.max_queue_groups,
            max_queue_delay_ms: d.max_queue_delay_ms,
            overload_delay_ms: d.overload_delay_ms,
            batch_slice_ms: d.batch_slice_ms,
            iceoryx2_config: None,
            compute_threads: d.compute_threads,
            pin_cpu: None,
            worker_cpu: None,
            weights: Some("/var/lib/lanecast/weights.safetensors".into()),
            metrics_addr: Some(([127, 0, 0, 1], 9464).into()),
        };
        assert_eq!(c, want);
    }
}
