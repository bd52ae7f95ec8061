//! What a client call can fail with. iceoryx2's own error values are kept (every one of them
//! is `Copy`), so a caller can match on them and the message names the exact failure.

use std::time::Duration;

use iceoryx2::port::client::RequestSendError;
use iceoryx2::port::listener::{ListenerCreateError, ListenerWaitError};
use iceoryx2::port::notifier::{NotifierCreateError, NotifierNotifyError};
use iceoryx2::port::subscriber::SubscriberCreateError;
use iceoryx2::port::{LoanError, ReceiveError};
use iceoryx2::prelude::SemanticStringError;
use iceoryx2::service::builder::event::EventOpenError;
use iceoryx2::service::builder::publish_subscribe::PublishSubscribeOpenError;
use iceoryx2::service::builder::request_response::RequestResponseOpenError;
use iceoryx2::service::port_factory::client::ClientCreateError;

/// Everything a client call can fail with.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum ClientError {
    /// No daemon serves this service name (never started, stopped, or died).
    #[error("no lanecastd serves '{service}' (start it with `lanecastd --service {service}`): {reason}")]
    NoDaemon { service: String, reason: Unserved },
    /// The daemon did not answer in time: it is there, but overloaded, hung or stopped.
    #[error("lanecastd on '{service}' did not answer within {timeout:?} (overloaded, hung or stopped)")]
    Timeout { service: String, timeout: Duration },
    /// A request with no groups, or more than the configured maximum, or a bad service name.
    #[error("bad request: {0}")]
    BadRequest(String),
    /// A limit of this client or of the daemon was hit; the text says which and how to raise it.
    #[error("limit reached: {message}{}", cause.map(|c| format!(" ({c})")).unwrap_or_default())]
    Limit { message: String, cause: Option<Iceoryx2Error> },
    /// The daemon rejected the whole request (protocol mismatch, too many groups, malformed).
    #[error("request rejected by lanecastd (status {status}): {detail}")]
    Rejected { status: u32, detail: String },
    /// A signal arrived during the wait (EINTR, e.g. Ctrl-C). [`crate::Client::wait`] leaves the
    /// request in flight (wait again or cancel it); [`crate::Client::predict`] drops it.
    #[error("a signal interrupted the wait for lanecastd's answer")]
    Interrupted,
    /// The client was connected by another process, which then forked this one: iceoryx2
    /// ports cannot be shared across a fork.
    #[error(
        "this client was connected by process {parent} before a fork: connect a new client in this process"
    )]
    Forked { parent: u32 },
    /// An unknown ticket was polled.
    #[error("no request in flight with ticket {0}")]
    UnknownTicket(u64),
    /// An iceoryx2 operation failed.
    #[error("iceoryx2 transport error while {during}: {error}")]
    Transport { during: &'static str, error: Iceoryx2Error },
    /// The files of the daemon's shared memory may not be opened by this process (another user).
    #[error("lanecastd on '{service}' cannot be reached: permission denied {detail}")]
    PermissionDenied { service: String, detail: String },
    /// A response arrived that does not belong to its request.
    #[error(
        "response does not match its request: id {id} (want {want_id}), {len} predictions (want {want_len})"
    )]
    Mismatch { id: u64, want_id: u64, len: usize, want_len: usize },
}

impl ClientError {
    pub(crate) fn limit(message: impl Into<String>, cause: impl Into<Iceoryx2Error>) -> Self {
        Self::Limit { message: message.into(), cause: Some(cause.into()) }
    }

    pub(crate) fn transport(during: &'static str, error: impl Into<Iceoryx2Error>) -> Self {
        Self::Transport { during, error: error.into() }
    }
}

/// Why no daemon serves a service name.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum Unserved {
    #[error("opening the request service failed ({0})")]
    RequestService(RequestResponseOpenError),
    #[error("opening the {which} event service failed ({error})")]
    EventService { which: &'static str, error: EventOpenError },
    #[error("opening the status service failed ({0})")]
    StatusService(PublishSubscribeOpenError),
    #[error("the service exists but has no server")]
    NoServer,
    #[error("the request reached no server")]
    Unreached,
    #[error("lanecastd (pid {pid}) exited with the request in flight; the next call connects anew")]
    Exited { pid: u32 },
    #[error("lanecastd (pid {pid}) was replaced by pid {by} with the request in flight; the next call connects anew")]
    Replaced { pid: u32, by: u32 },
    #[error("lanecastd (pid {pid}) stopped serving with the request in flight")]
    Stopped { pid: u32 },
}

/// An iceoryx2 error value, whichever call it came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum Iceoryx2Error {
    #[error(transparent)]
    Node(#[from] iceoryx2::node::NodeCreationFailure),
    #[error(transparent)]
    Name(#[from] SemanticStringError),
    #[error(transparent)]
    ClientCreate(#[from] ClientCreateError),
    #[error(transparent)]
    NotifierCreate(#[from] NotifierCreateError),
    #[error(transparent)]
    ListenerCreate(#[from] ListenerCreateError),
    #[error(transparent)]
    SubscriberCreate(#[from] SubscriberCreateError),
    #[error(transparent)]
    Loan(#[from] LoanError),
    #[error(transparent)]
    Send(#[from] RequestSendError),
    #[error(transparent)]
    Notify(#[from] NotifierNotifyError),
    #[error(transparent)]
    Receive(#[from] ReceiveError),
    #[error(transparent)]
    Wait(#[from] ListenerWaitError),
}
