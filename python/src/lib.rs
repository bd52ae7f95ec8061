//! `lanecast._lanecast`: the Python extension over `lanecast-client` (PyO3, built by maturin).
//! The pure-Python package `lanecast` (python/lanecast/) re-exports it with the exception
//! classes and the type stubs.

mod args;
mod client;
mod groups;

use pyo3::prelude::*;
use pyo3::types::PyAny;

use lanecast_client::ClientError;

/// The exception class of `lanecast.errors` named `name`, raised with `message`.
pub(crate) fn raise(py: Python<'_>, name: &str, message: String) -> PyErr {
    let made = py.import("lanecast.errors").and_then(|m| m.getattr(name)).and_then(|c| c.call1((message,)));
    match made {
        Ok(exception) => PyErr::from_value(exception),
        Err(e) => e,
    }
}

/// A client error as the matching `lanecast.errors` exception, with the same message as the CLI.
pub(crate) fn client_error(py: Python<'_>, e: ClientError) -> PyErr {
    let class = match &e {
        ClientError::NoDaemon { .. } => "NoDaemonError",
        ClientError::Timeout { .. } => "DaemonTimeoutError",
        ClientError::BadRequest(_) | ClientError::Forked { .. } => "BadRequestError",
        ClientError::Limit { .. } => "LimitError",
        ClientError::Rejected { .. } => "RejectedError",
        _ => "TransportError",
    };
    raise(py, class, e.to_string())
}

/// Bad input given to the builders (JSON, dicts, arrays): `lanecast.errors.GroupError`.
pub(crate) fn group_error(py: Python<'_>, message: impl std::fmt::Display) -> PyErr {
    raise(py, "GroupError", message.to_string())
}

/// `obj` as JSON text through Python's own `json` module (dicts and lists as `json.dumps` sees
/// them, numpy scalars and arrays as their `tolist()`). NaN and infinities have no JSON form: a
/// `GroupError` says to use null instead.
pub(crate) fn to_json_text(obj: &Bound<'_, PyAny>) -> PyResult<String> {
    let py = obj.py();
    let kwargs = pyo3::types::PyDict::new(py);
    kwargs.set_item("allow_nan", false)?;
    kwargs.set_item("default", py.import("operator")?.call_method1("methodcaller", ("tolist",))?)?;
    match py.import("json")?.call_method("dumps", (obj,), Some(&kwargs)) {
        Ok(text) => text.extract(),
        Err(e) if e.to_string().contains("Out of range float values") => Err(group_error(
            py,
            format!("{e}: a group dict holds NaN or an infinity; give null for a step where a vehicle was not seen"),
        )),
        Err(e) => Err(group_error(py, format!("a group dict is not JSON ({e})"))),
    }
}

/// JSON text as Python objects through `json.loads`.
pub(crate) fn from_json_text<'py>(py: Python<'py>, text: &str) -> PyResult<Bound<'py, PyAny>> {
    py.import("json")?.call_method1("loads", (text,))
}

#[pymodule]
fn _lanecast(m: &Bound<'_, PyModule>) -> PyResult<()> {
    lanecast_client::protocol::quiet_iceoryx2_logs();
    m.add_class::<groups::Groups>()?;
    m.add_class::<groups::FrameBuilder>()?;
    m.add_class::<client::Client>()?;
    m.add_class::<client::Predictions>()?;
    m.add_function(wrap_pyfunction!(client::status, m)?)?;
    m.add_function(wrap_pyfunction!(client::reload, m)?)?;
    m.add("PROTOCOL_VERSION", lanecast_schema::PROTOCOL_VERSION)?;
    m.add("DEFAULT_SERVICE", lanecast_schema::DEFAULT_SERVICE)?;
    m.add("SLOT_NAMES", lanecast_vocab::slot::NAMES.to_vec())?;
    m.add("CLASS_NAMES", lanecast_vocab::VehicleClass::NAMES.to_vec())?;
    m.add("LATERAL_NAMES", lanecast_vocab::Lateral::NAMES.to_vec())?;
    m.add("LONGITUDINAL_NAMES", lanecast_vocab::Longitudinal::NAMES.to_vec())?;
    Ok(())
}
