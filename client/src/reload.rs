//! Asking the daemon to load its weights file again (what `lanecast reload` does).

use std::time::{Duration, Instant};

use iceoryx2::prelude::*;

use crate::error::{ClientError, Unserved};
use crate::protocol::reload_service_name;
use crate::status::read_status_with;

/// How a reload ended.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum ReloadOutcome {
    /// The new weights were validated and now serve: every answer from now on carries this
    /// model version.
    Swapped { model_version: u64 },
    /// The weights could not be loaded or failed validation; the old model keeps serving.
    Failed { reason: String },
}

/// Asks the daemon serving `base` to reload its weights file (as SIGHUP does) and waits up to
/// `timeout` for the outcome, read from the reload counters of its status record.
pub fn request_reload(
    base: &str,
    iceoryx2_config_file: Option<&std::path::Path>,
    timeout: Duration,
) -> Result<ReloadOutcome, ClientError> {
    let start = Instant::now();
    let before = read_status_with(base, iceoryx2_config_file, timeout)?;
    let node = crate::connection::create_node(base, iceoryx2_config_file)?;
    let name = ServiceName::new(&reload_service_name(base))
        .map_err(|e| ClientError::BadRequest(format!("service name '{base}': {e}")))?;
    let service = node.service_builder(&name).event().open().map_err(|error| ClientError::NoDaemon {
        service: base.to_string(),
        reason: Unserved::EventService { which: "reload", error },
    })?;
    let notifier = service.notifier_builder().create().map_err(|e| {
        ClientError::limit("no free notifier on the reload service (reloads requested at once)", e)
    })?;
    notifier.notify().map_err(|e| ClientError::transport("requesting a reload", e))?;
    loop {
        let left = timeout.saturating_sub(start.elapsed());
        let timed_out = || ClientError::Timeout { service: base.to_string(), timeout };
        if left.is_zero() {
            return Err(timed_out());
        }
        // A record that does not come within what is left is this call's timeout, not the wait's.
        let now = read_status_with(base, iceoryx2_config_file, left).map_err(|e| match e {
            ClientError::Timeout { .. } => timed_out(),
            e => e,
        })?;
        if now.pid != before.pid {
            return Err(ClientError::NoDaemon { service: base.to_string(), reason: Unserved::NoServer });
        }
        if now.reload_failures > before.reload_failures {
            return Ok(ReloadOutcome::Failed { reason: now.last_reload_error.text().into_owned() });
        }
        if now.reloads > before.reloads {
            return Ok(ReloadOutcome::Swapped { model_version: now.model_version });
        }
    }
}
