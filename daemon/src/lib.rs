//! `lanecastd`: serves GIMTP trajectory predictions over iceoryx2 shared memory.
//!
//! - [`cli`]: the `lanecastd` command line.
//! - [`config`]: defaults, TOML file and flags.
//! - [`engine`]: weights, wire <-> model conversion, the forward pass.
//! - [`ports`]: the iceoryx2 node, services and ports.
//! - [`admission`]: fair admission, shedding by age and batch forming (pure functions).
//! - [`queue`]: the held requests and their group copies, preallocated from the limits.
//! - [`server`]: the serving loop.
//! - [`reload`]: hot reload of the weights file (SIGHUP, `lanecast reload`), validated off the
//!   serving thread.
//! - [`shm`]: reading requests out of client-writable shared memory, bounded by the kernel's
//!   mappings.
//! - [`housekeeping`]: the dead-node cleanup thread, rate-limited warnings.
//! - [`stats`]: counters, latency windows and histograms.
//! - [`metrics`]: the Prometheus exporter (`--metrics-addr`); [`scrape`]: its bounded HTTP side.
//! - [`systemd`]: readiness and watchdog notifications under systemd.
//! - [`alloc_audit`]: the marked allocations of the serving path.
//! - [`access`]: who can connect, from the owners and modes of the mapped shared memory.

pub mod access;
pub mod admission;
pub mod alloc_audit;
pub mod cli;
pub mod config;
pub mod engine;
pub mod housekeeping;
pub mod metrics;
pub mod ports;
pub mod queue;
pub mod reload;
pub mod scrape;
pub mod server;
pub mod shm;
pub mod stats;
pub mod systemd;

pub use config::DaemonConfig;
pub use engine::{Engine, WeightsSource};
pub use server::Server;
pub use stats::StatusHandle;
