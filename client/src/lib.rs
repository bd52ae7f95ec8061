//! Client of `lanecastd`: requests GIMTP trajectory predictions over iceoryx2 shared memory.
//!
//! Depends on `lanecast-schema` and `iceoryx2` only (never on candle), so an onboard stack can
//! link it cheaply. Parts:
//! - [`Client`]: connect, blocking [`Client::predict`], non-blocking [`Client::submit`] /
//!   [`Client::poll`]; reconnects lazily after a daemon restart.
//! - [`FrameBuilder`]: tracked objects per tick -> vehicle groups (slot assignment by lane and
//!   longitudinal order, history ring buffer).
//! - [`read_status`]: the daemon's counters and latency percentiles.
//! - [`request_reload`]: the daemon loads its weights file again (hot reload).
//! - [`json`] (feature `json`): the JSON form of a group and of a prediction that
//!   `lanecast predict` and the Python package read and write.
//!
//! The C ABI is the `lanecast-ffi` crate (`ffi/`).

mod client;
mod config;
mod connection;
mod error;
mod frame;
#[cfg(feature = "json")]
pub mod json;
mod reload;
mod status;

pub use client::{Client, ResponseView, Ticket};
pub use config::ClientConfig;
pub use error::{ClientError, Iceoryx2Error, Unserved};
pub use frame::{FrameBuilder, FrameBuilderConfig, FrameError, TargetError, TrackedObject};
pub use lanecast_schema as schema;
pub use lanecast_schema::protocol;
pub use protocol::{DaemonStatus, WaitStrategy};
pub use reload::{request_reload, ReloadOutcome};
pub use status::{read_status, read_status_with};

/// What a prediction's status means: `Ok`, `invalid: <the validation error>`, or the status's
/// name (`Overloaded`, `DeadlineExceeded`, ...).
pub fn status_text(p: &schema::Prediction) -> String {
    match (p.status(), p.error()) {
        (_, Some(e)) => format!("invalid: {e}"),
        (Some(s), None) => format!("{s:?}"),
        (None, None) => format!("unknown status {}", p.status),
    }
}
