//! Builder-style configuration of a [`crate::Client`]: service name, shared-memory sizes, how
//! to wait, the deadline budget.

use std::path::PathBuf;
use std::time::Duration;

use crate::protocol::{WaitStrategy, DEFAULT_SERVICE};

/// Builder-style configuration of a [`Client`](crate::Client).
///
/// ```no_run
/// use lanecast_client::{Client, ClientConfig, WaitStrategy};
/// let client = Client::connect(ClientConfig::new().service("lanecast").wait_strategy(WaitStrategy::Block));
/// ```
#[derive(Debug, Clone)]
pub struct ClientConfig {
    pub(crate) service: String,
    pub(crate) max_groups_per_request: usize,
    pub(crate) max_in_flight: usize,
    pub(crate) wait: WaitStrategy,
    pub(crate) budget: Duration,
    pub(crate) iceoryx2_config: Option<PathBuf>,
}

impl Default for ClientConfig {
    fn default() -> Self {
        Self {
            service: DEFAULT_SERVICE.to_string(),
            max_groups_per_request: 64,
            max_in_flight: 4,
            wait: WaitStrategy::Block,
            budget: Duration::ZERO,
            iceoryx2_config: None,
        }
    }
}

impl ClientConfig {
    pub fn new() -> Self {
        Self::default()
    }

    /// Base service name the daemon serves (default `lanecast`).
    pub fn service(mut self, name: &str) -> Self {
        self.service = name.to_string();
        self
    }

    /// Largest number of groups one request of this client carries (sizes its shared memory).
    /// Must not exceed the daemon's `max_groups_per_request`.
    pub fn max_groups_per_request(mut self, n: usize) -> Self {
        self.max_groups_per_request = n.max(1);
        self
    }

    /// Requests this client may have in flight at once (`submit` without `poll`).
    /// Must not exceed the daemon's `max_requests_per_client`.
    pub fn max_in_flight(mut self, n: usize) -> Self {
        self.max_in_flight = n.max(1);
        self
    }

    /// How [`Client::predict`](crate::Client::predict) waits for its response.
    pub fn wait_strategy(mut self, wait: WaitStrategy) -> Self {
        self.wait = wait;
        self
    }

    /// How long the groups may wait in the daemon before their answer is useless
    /// (`Duration::ZERO`, the default, means no deadline).
    pub fn budget(mut self, budget: Duration) -> Self {
        self.budget = budget;
        self
    }

    /// iceoryx2 configuration file, the same the daemon was given with `--iceoryx2-config`.
    /// Without it the client uses iceoryx2's built-in defaults, never `config/iceoryx2.toml`
    /// of the current directory.
    pub fn iceoryx2_config(mut self, path: impl Into<PathBuf>) -> Self {
        self.iceoryx2_config = Some(path.into());
        self
    }

    pub fn service_name(&self) -> &str {
        &self.service
    }
}

/// Refuses a service name no daemon serves (the schema's rule).
pub(crate) fn check_service(base: &str) -> Result<(), crate::ClientError> {
    lanecast_schema::check_base_name(base).map_err(|e| crate::ClientError::BadRequest(e.to_string()))
}
