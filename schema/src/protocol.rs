//! What `lanecastd` and its clients agree on beyond the schema's wire types: the event
//! services of the wake-up protocol, the name of each client's listener, the iceoryx2 port
//! types, and the daemon's status record.
//!
//! The protocol (also in daemon/README.md):
//! 1. the client sends a request on [`request_service_name`] and notifies [`wake_service_name`];
//! 2. the daemon wakes on its listener there, drains every pending request, runs the groups as
//!    one batch, responds, and notifies only the requesting client's listener on
//!    [`ready_service_name`]; that listener is named [`listener_name`] of the client port id
//!    (which the daemon reads from the request's origin), so no user header field is needed.

use iceoryx2::prelude::*;

use crate::{Prediction, RequestHeader, ResponseHeader, VehicleGroup};

pub use crate::service::{
    reload_service_name, request_service_name, status_service_name, wake_service_name, DEFAULT_SERVICE,
};

/// Event service on which the daemon wakes a client whose response is ready.
pub fn ready_service_name(base: &str) -> String {
    format!("{base}/ready")
}

/// Name of the listener port of the client whose client port has the id `client_port_id`.
pub fn listener_name(client_port_id: u128) -> String {
    format!("lc{client_port_id:032x}")
}

/// Sets iceoryx2's own log level from `IOX2_LOG_LEVEL`, else to errors only (iceoryx2 warns,
/// for instance, when it runs without a config file). For binaries; a library leaves it alone.
pub fn quiet_iceoryx2_logs() {
    iceoryx2::prelude::set_log_level_from_env_or(iceoryx2::prelude::LogLevel::Error);
}

/// A bad iceoryx2 configuration file.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("iceoryx2 configuration file {path}: {reason}")]
pub struct Iceoryx2ConfigError {
    pub path: String,
    pub reason: String,
}

/// The iceoryx2 configuration of a lanecast process: the file at `path` if one is given, else
/// iceoryx2's built-in defaults. Never iceoryx2's own search, which reads
/// `config/iceoryx2.toml` of the current directory first (so the directory a daemon is started
/// from could change where its shared memory lives and who may open it).
///
/// With a file, it also becomes iceoryx2's global configuration, the one iceoryx2 falls back to
/// internally (when it cleans up a dead node whose details it cannot read).
pub fn iceoryx2_config(
    path: Option<&std::path::Path>,
) -> Result<iceoryx2::config::Config, Iceoryx2ConfigError> {
    let Some(path) = path else { return Ok(iceoryx2::config::Config::default()) };
    let error = |reason: String| Iceoryx2ConfigError { path: path.display().to_string(), reason };
    let file = path.to_str().ok_or_else(|| error("the path is not UTF-8".into()))?;
    let file = FilePath::new(file.as_bytes()).map_err(|e| error(format!("not a valid file path ({e:?})")))?;
    let config = iceoryx2::config::Config::from_file(&file).map_err(|e| error(format!("{e:?}")))?;
    let _ = iceoryx2::config::Config::setup_global_config_from_file(&file);
    Ok(config)
}

/// The iceoryx2 service flavour every lanecast port uses (inter-process, ports not `Send`).
pub type Ipc = ipc::Service;

/// Request-response port factory of a lanecast service.
pub type RequestResponseFactory = iceoryx2::service::port_factory::request_response::PortFactory<
    Ipc,
    [VehicleGroup],
    RequestHeader,
    [Prediction],
    ResponseHeader,
>;

/// A received response: predictions read in place from shared memory.
pub type IoxResponse = iceoryx2::response::Response<Ipc, [Prediction], ResponseHeader>;

/// Wait strategy of the daemon's server loop or of a client waiting for its response.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum WaitStrategy {
    /// Busy-poll. Lowest latency; burns a core. Avoid on machines with few cores.
    Spin,
    /// Sleep on the iceoryx2 listener until notified.
    Block,
    /// Busy-poll for up to `spin_us` microseconds, then block.
    Hybrid { spin_us: u32 },
}

impl WaitStrategy {
    /// Wire code used in [`DaemonStatus::wait_strategy`].
    pub fn code(&self) -> u32 {
        match self {
            Self::Spin => 0,
            Self::Block => 1,
            Self::Hybrid { .. } => 2,
        }
    }

    pub fn spin_budget(&self) -> Option<std::time::Duration> {
        match *self {
            Self::Spin => None,
            Self::Block => Some(std::time::Duration::ZERO),
            Self::Hybrid { spin_us } => Some(std::time::Duration::from_micros(spin_us as u64)),
        }
    }
}

impl std::fmt::Display for WaitStrategy {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Spin => write!(f, "spin"),
            Self::Block => write!(f, "block"),
            Self::Hybrid { spin_us } => write!(f, "hybrid({spin_us}us)"),
        }
    }
}

impl std::str::FromStr for WaitStrategy {
    type Err = String;
    /// `spin`, `block`, `hybrid` (50 us) or `hybrid:<us>`.
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s {
            "spin" => Ok(Self::Spin),
            "block" => Ok(Self::Block),
            "hybrid" => Ok(Self::Hybrid { spin_us: 50 }),
            other => match other.strip_prefix("hybrid:").map(str::parse::<u32>) {
                Some(Ok(spin_us)) => Ok(Self::Hybrid { spin_us }),
                _ => Err(format!("unknown wait strategy '{s}': use spin, block, hybrid or hybrid:<us>")),
            },
        }
    }
}

/// Names of the indices of [`DaemonStatus::groups_by_status`]: the per-group [`crate::Status`] values.
pub const REJECT_REASONS: [&str; 6] =
    ["ok", "invalid", "deadline_exceeded", "overloaded", "model_not_ready", "internal"];

/// The daemon's status record, published on [`status_service_name`] at least once a second.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[type_name("lanecast::DaemonStatus")]
pub struct DaemonStatus {
    pub protocol_version: u32,
    /// [`WaitStrategy::code`].
    pub wait_strategy: u32,
    /// Hash of the weights (or of the config for the built-in initialisation).
    pub model_version: u64,
    pub config_hash: u64,
    pub pid: u64,
    pub uptime_ns: u64,
    pub requests: u64,
    pub groups: u64,
    /// Groups per [`crate::Status`]: index 0 ok, 1 invalid, 2 deadline exceeded,
    /// 3 overloaded, 4 model not ready, 5 internal.
    pub groups_by_status: [u64; 6],
    /// Requests rejected as a whole, indexed by [`crate::ResponseStatus`]: 1 protocol
    /// mismatch, 2 too many groups, 3 malformed (index 0 is unused).
    pub requests_rejected: [u64; 4],
    /// Responses that could not be delivered (client gone, buffer full).
    pub responses_lost: u64,
    pub batches: u64,
    /// Daemon-side latency (receive to response sent) over the recent window, in ns.
    pub latency_p50_ns: u64,
    pub latency_p99_ns: u64,
    pub latency_max_ns: u64,
    /// Forward-pass time per batch over the recent window, in ns.
    pub compute_p50_ns: u64,
    pub compute_p99_ns: u64,
    pub max_batch: u32,
    pub max_clients: u32,
    pub max_groups_per_request: u32,
    pub connected_clients: u32,
    /// Reloads of the weights file (SIGHUP, `lanecast reload`) that swapped the model in.
    pub reloads: u64,
    /// Reloads that failed: the old model kept serving; the reason is in `last_reload_error`.
    pub reload_failures: u64,
    /// Why the last reload failed; empty when it succeeded or none was tried.
    pub last_reload_error: StatusText,
    /// Times the daemon entered sustained overload (clients offering more than the engine
    /// computes, for longer than a burst), when it cuts its queue to `overload_delay_ms`.
    pub overload_episodes: u64,
    /// The load clients offered in the last measured window, in thousandths of what the engine
    /// computes (1000 = busy all the time; 0 until measured).
    pub offered_load_permille: u32,
    /// 1 while the daemon is in sustained overload, else 0.
    pub overloaded: u32,
}

/// Bytes of [`StatusText`].
pub const STATUS_TEXT_LEN: usize = 256;

/// A short UTF-8 text in the status record, NUL-padded (a C `char[256]`), cut at a character
/// boundary when longer.
#[repr(C)]
#[derive(Clone, Copy, PartialEq, Eq, ZeroCopySend)]
pub struct StatusText(pub [u8; STATUS_TEXT_LEN]);

impl StatusText {
    pub fn new(text: &str) -> Self {
        let mut end = text.len().min(STATUS_TEXT_LEN - 1);
        while !text.is_char_boundary(end) {
            end -= 1;
        }
        let mut bytes = [0; STATUS_TEXT_LEN];
        bytes[..end].copy_from_slice(&text.as_bytes()[..end]);
        Self(bytes)
    }

    /// The text up to the first NUL (lossy if a writer broke the UTF-8).
    pub fn text(&self) -> std::borrow::Cow<'_, str> {
        let end = self.0.iter().position(|&b| b == 0).unwrap_or(STATUS_TEXT_LEN);
        String::from_utf8_lossy(&self.0[..end])
    }

    pub fn is_empty(&self) -> bool {
        self.0[0] == 0
    }
}

impl Default for StatusText {
    fn default() -> Self {
        Self([0; STATUS_TEXT_LEN])
    }
}

impl std::fmt::Debug for StatusText {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{:?}", self.text())
    }
}

#[cfg(test)]
mod tests {
    use super::StatusText;

    #[test]
    fn status_text_is_cut_at_a_character_boundary() {
        assert_eq!(StatusText::new("bad file").text(), "bad file");
        assert!(StatusText::new("").is_empty());
        let long = "é".repeat(200);
        let t = StatusText::new(&long);
        assert_eq!(t.text().len(), 254);
        assert!(long.starts_with(t.text().as_ref()));
    }
}
