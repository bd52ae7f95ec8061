//! iceoryx2 service names. One daemon instance serves one base name.

/// The base name `lanecastd` serves when none is configured.
pub const DEFAULT_SERVICE: &str = "lanecast";

/// Request-response service carrying `[VehicleGroup]` requests and `[Prediction]` responses.
pub fn request_service_name(base: &str) -> String {
    format!("{base}/predict")
}

/// Event service: clients notify the daemon here after sending a request.
pub fn wake_service_name(base: &str) -> String {
    format!("{base}/wake")
}

/// Blackboard or publish-subscribe service with the daemon's status and counters.
pub fn status_service_name(base: &str) -> String {
    format!("{base}/status")
}

/// Event service: `lanecast reload` notifies the daemon here to load its weights file again
/// (as SIGHUP does); the outcome shows in the status record's reload counters.
pub fn reload_service_name(base: &str) -> String {
    format!("{base}/reload")
}

/// Why a base name names no lanecast service.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum ServiceNameError {
    #[error("the service name is empty (lanecastd serves '{DEFAULT_SERVICE}' unless told otherwise)")]
    Empty,
}

/// Checks a base name before a service name is made of it. An empty one makes "/predict", which
/// iceoryx2 accepts but no daemon serves, so daemon and clients refuse it alike.
pub fn check_base_name(base: &str) -> Result<(), ServiceNameError> {
    match base.is_empty() {
        true => Err(ServiceNameError::Empty),
        false => Ok(()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn only_an_empty_base_name_is_refused() {
        assert_eq!(check_base_name(""), Err(ServiceNameError::Empty));
        assert_eq!(check_base_name(DEFAULT_SERVICE), Ok(()));
    }
}
