//! One connection to the daemon: the client's iceoryx2 node, the ports of a connection and
//! the checks that the daemon behind it still serves.

use std::collections::VecDeque;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use iceoryx2::node::NodeBuilder;
use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::prelude::*;
use lanecast_schema::{Prediction, RequestHeader, ResponseHeader, VehicleGroup};

use crate::config::ClientConfig;
use crate::error::{ClientError, Unserved};
use crate::protocol::{
    iceoryx2_config, listener_name, ready_service_name, request_service_name, wake_service_name, Ipc,
    RequestResponseFactory,
};

/// How often a waiting client checks that the daemon it sent to is still the one serving.
const LIVENESS_PERIOD: Duration = Duration::from_millis(10);

type IoxClient =
    iceoryx2::port::client::Client<Ipc, [VehicleGroup], RequestHeader, [Prediction], ResponseHeader>;
type Pending = iceoryx2::pending_response::PendingResponse<
    Ipc,
    [VehicleGroup],
    RequestHeader,
    [Prediction],
    ResponseHeader,
>;

/// A submitted request waiting for its answer.
pub(crate) struct InFlight {
    pub(crate) ticket: u64,
    pub(crate) n_groups: usize,
    pub(crate) pending: Pending,
}

/// The iceoryx2 ports of one connection; dropped as a whole when the daemon is gone.
pub(crate) struct Connection {
    // Field order is drop order: ports before services (the node lives in the `Client`).
    pub(crate) in_flight: VecDeque<InFlight>,
    pub(crate) client: IoxClient,
    pub(crate) waker: Notifier<Ipc>,
    pub(crate) listener: Listener<Ipc>,
    service: RequestResponseFactory,
    _wake: iceoryx2::service::port_factory::event::PortFactory<Ipc>,
    _ready: iceoryx2::service::port_factory::event::PortFactory<Ipc>,
    daemon: Daemon,
    last_check: Instant,
}

/// The daemon a connection was made to: its server port and process.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct Daemon {
    server_id: u128,
    pid: u32,
}

/// An iceoryx2 node for talking to the daemon of `base` (a client keeps its node across
/// reconnections: creating one costs milliseconds), with the daemon's iceoryx2 configuration
/// file if it was given one.
pub(crate) fn create_node(base: &str, iceoryx2_config_file: Option<&Path>) -> Result<Node<Ipc>, ClientError> {
    let iox = iceoryx2_config(iceoryx2_config_file).map_err(|e| ClientError::BadRequest(e.to_string()))?;
    NodeBuilder::new()
        .config(&iox)
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<Ipc>()
        .map_err(|e| match refused_by(&iox) {
            // iceoryx2 reports a directory it may not enter as an internal error.
            Some(owner) => permission_denied(&iox, base, "creating an iceoryx2 node", &owner),
            None => ClientError::transport("creating the iceoryx2 node", e),
        })
}

impl Connection {
    pub(crate) fn open(config: &ClientConfig, node: &Node<Ipc>) -> Result<Self, ClientError> {
        let base = &config.service;
        let no_daemon = |reason: Unserved| ClientError::NoDaemon { service: base.clone(), reason };
        let iox = node.config();
        // Dead peers (a daemon killed with -9) would otherwise look alive until someone cleans up.
        let _ = node.try_cleanup_dead_nodes();
        let name = |s: String| {
            ServiceName::new(&s).map_err(|e| ClientError::BadRequest(format!("service name '{s}': {e}")))
        };
        let service = node
            .service_builder(&name(request_service_name(base))?)
            .request_response::<[VehicleGroup], [Prediction]>()
            .request_user_header::<RequestHeader>()
            .response_user_header::<ResponseHeader>()
            .open()
            .map_err(|e| {
                use iceoryx2::service::builder::request_response::RequestResponseOpenError as E;
                match e {
                    E::ExceedsMaxNumberOfNodes => ClientError::Limit {
                        message: format!(
                            "service full: '{base}' admits no more iceoryx2 nodes (every client \
                             connection is one): raise lanecastd --max-clients or --max-nodes"
                        ),
                        cause: None,
                    },
                    E::InsufficientPermissions => {
                        let owner = refused_by(iox).unwrap_or_else(|| "not this user's".into());
                        permission_denied(iox, base, "opening the service", &owner)
                    }
                    e => no_daemon(Unserved::RequestService(e)),
                }
            })?;
        let Some(daemon) = serving_daemon(&service) else {
            return Err(no_daemon(Unserved::NoServer));
        };
        let full = |what: &str| {
            format!(
                "service full: {} clients connected to '{base}' (its {what} limit is {}), raise \
                 lanecastd --max-clients",
                service.dynamic_config().number_of_clients(),
                service.static_config().max_clients()
            )
        };
        let client = service
            .client_builder()
            .initial_max_slice_len(config.max_groups_per_request)
            .allocation_strategy(AllocationStrategy::Static)
            .max_active_requests(config.max_in_flight)
            .create()
            .map_err(|e| {
                use iceoryx2::service::port_factory::client::ClientCreateError as E;
                match e {
                    E::ExceedsMaxSupportedClients => ClientError::limit(full("client"), e),
                    E::MaxActiveRequestsExceedsMaxSupportedActiveRequestsOfService => ClientError::limit(
                        format!(
                            "max_in_flight {} exceeds lanecastd's --max-requests-per-client {}: lower \
                             ClientConfig::max_in_flight or raise the daemon's limit",
                            config.max_in_flight,
                            service.static_config().max_active_requests_per_client()
                        ),
                        e,
                    ),
                    e => ClientError::transport("creating a client port", e),
                }
            })?;
        let event = |which: &'static str, service_name: String| {
            node.service_builder(&name(service_name)?).event().open().map_err(|error| match error {
                iceoryx2::service::builder::event::EventOpenError::ExceedsMaxNumberOfNodes => {
                    ClientError::Limit { message: full("node"), cause: None }
                }
                error => no_daemon(Unserved::EventService { which, error }),
            })
        };
        let wake = event("wake-up", wake_service_name(base))?;
        let waker = wake.notifier_builder().create().map_err(|e| match e {
            iceoryx2::port::notifier::NotifierCreateError::ExceedsMaxSupportedNotifiers => {
                ClientError::limit(full("notifier"), e)
            }
            e => ClientError::transport("creating a notifier", e),
        })?;
        let ready = event("response", ready_service_name(base))?;
        let port_name = PortName::new(&listener_name(client.id().value()))
            .map_err(|e| ClientError::transport("naming the listener", e))?;
        let listener = ready.listener_builder().name(&port_name).create().map_err(|e| match e {
            iceoryx2::port::listener::ListenerCreateError::ExceedsMaxSupportedListeners => {
                ClientError::limit(full("listener"), e)
            }
            e => ClientError::transport("creating a listener", e),
        })?;
        Ok(Self {
            in_flight: VecDeque::new(),
            client,
            waker,
            listener,
            service,
            _wake: wake,
            _ready: ready,
            daemon,
            last_check: Instant::now(),
        })
    }

    /// Why the daemon this connection sent to can no longer answer, if it cannot: its process
    /// exited, or another daemon now serves the name. Checked at most every
    /// [`LIVENESS_PERIOD`] unless `force`.
    pub(crate) fn daemon_gone(&mut self, force: bool) -> Option<Unserved> {
        if !force && self.last_check.elapsed() < LIVENESS_PERIOD {
            return None;
        }
        self.last_check = Instant::now();
        let Daemon { server_id, pid } = self.daemon;
        if !process_alive(pid) {
            // Its node is cleaned up by the next connection attempt, off this error's path.
            return Some(Unserved::Exited { pid });
        }
        match serving_daemon(&self.service) {
            Some(d) if d.server_id == server_id => None,
            Some(d) => Some(Unserved::Replaced { pid, by: d.pid }),
            None => Some(Unserved::Stopped { pid }),
        }
    }
}

/// The daemon serving `service`, if any.
fn serving_daemon(service: &RequestResponseFactory) -> Option<Daemon> {
    let mut daemon = None;
    service.dynamic_config().list_servers(|details| {
        let pid = details.node_id.pid::<Ipc>().map_or(0, |p| p.value() as u32);
        daemon = Some(Daemon { server_id: details.server_id.value(), pid });
        CallbackProgression::Stop
    });
    daemon
}

/// Whether process `pid` is running (Linux `/proc`; a zombie counts as exited). Without
/// `/proc` every process counts as running and only the server list is consulted.
fn process_alive(pid: u32) -> bool {
    if !std::path::Path::new("/proc/self").exists() {
        return true;
    }
    match std::fs::read_to_string(format!("/proc/{pid}/stat")) {
        // The state follows the command name in parentheses, which may itself contain spaces.
        Ok(stat) => stat
            .rsplit_once(')')
            .and_then(|(_, rest)| rest.trim_start().chars().next())
            .is_some_and(|state| state != 'Z' && state != 'X'),
        Err(_) => false,
    }
}

/// Who owns the iceoryx2 directory, if this process may not use it.
fn refused_by(iox: &iceoryx2::config::Config) -> Option<String> {
    use std::os::unix::fs::MetadataExt;
    let root = PathBuf::from(iox.global.root_path().to_string());
    let denied = [root.clone(), root.join("nodes")]
        .iter()
        .any(|dir| std::fs::read_dir(dir).is_err_and(|e| e.kind() == std::io::ErrorKind::PermissionDenied));
    let meta = std::fs::metadata(&root).ok()?;
    denied.then(|| {
        format!("owned by uid {} gid {} with mode {:o}", meta.uid(), meta.gid(), meta.mode() & 0o7777)
    })
}

/// The error of a client refused by file permissions.
fn permission_denied(iox: &iceoryx2::config::Config, service: &str, what: &str, owner: &str) -> ClientError {
    let uid = std::fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|s| {
            s.lines()
                .find_map(|l| l.strip_prefix("Uid:"))
                .and_then(|v| v.split_whitespace().next().map(String::from))
        })
        .unwrap_or_else(|| "?".into());
    ClientError::PermissionDenied {
        service: service.to_string(),
        detail: format!(
            "{what}: the iceoryx2 directory {} is {owner} and this process runs as uid {uid}; \
             lanecastd's shared memory is open to its own user only (run the client as that user, see \
             the security section of the README)",
            iox.global.root_path()
        ),
    }
}
