//! Reading the daemon's status record (what `lanecast stats` and `lanecast probe` print).

use std::time::{Duration, Instant};

use iceoryx2::prelude::*;

use crate::error::{ClientError, Unserved};
use crate::protocol::{status_service_name, DaemonStatus};

/// Waits up to `timeout` for a status record of the daemon serving `base`: the readiness probe.
///
/// - `Ok`: the daemon is looping and answering (it published a record after this call
///   subscribed; iceoryx2 hands a new subscriber the history sample only when the publisher
///   next runs).
/// - [`ClientError::NoDaemon`]: nobody serves `base` (never started, stopped, or died; a daemon
///   killed with -9 is cleaned up here first).
/// - [`ClientError::Timeout`]: a live daemon process holds the service but published nothing in
///   `timeout`: hung, stopped with SIGSTOP, or starved.
///
/// With iceoryx2's built-in configuration; see [`read_status_with`].
pub fn read_status(base: &str, timeout: Duration) -> Result<DaemonStatus, ClientError> {
    read_status_with(base, None, timeout)
}

/// [`read_status`] with the iceoryx2 configuration file the daemon was given, if any.
pub fn read_status_with(
    base: &str,
    iceoryx2_config_file: Option<&std::path::Path>,
    timeout: Duration,
) -> Result<DaemonStatus, ClientError> {
    crate::config::check_service(base)?;
    let no_daemon = |reason: Unserved| ClientError::NoDaemon { service: base.to_string(), reason };
    let node = crate::connection::create_node(base, iceoryx2_config_file)?;
    let _ = node.try_cleanup_dead_nodes();
    let name = ServiceName::new(&status_service_name(base))
        .map_err(|e| ClientError::BadRequest(format!("service name '{base}': {e}")))?;
    let service = node
        .service_builder(&name)
        .publish_subscribe::<DaemonStatus>()
        .open()
        .map_err(|e| no_daemon(Unserved::StatusService(e)))?;
    let subscriber = service
        .subscriber_builder()
        .create()
        .map_err(|e| ClientError::limit("creating a status subscriber failed", e))?;
    let start = Instant::now();
    loop {
        match subscriber.receive() {
            Ok(Some(sample)) => return Ok(*sample.payload()),
            Ok(None) => {}
            Err(e) => return Err(ClientError::transport("receiving status", e)),
        }
        if start.elapsed() >= timeout {
            let _ = node.try_cleanup_dead_nodes();
            return Err(if service.dynamic_config().number_of_publishers() > 0 {
                ClientError::Timeout { service: base.to_string(), timeout }
            } else {
                no_daemon(Unserved::NoServer)
            });
        }
        std::thread::sleep(Duration::from_millis(10));
    }
}
