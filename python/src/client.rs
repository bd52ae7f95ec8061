//! `Client`, its `Predictions` as numpy arrays, and the readiness probe `status`.

use std::thread::ThreadId;
use std::time::{Duration, Instant};

use lanecast_client::json::{prediction_to_json, status_to_json};
use lanecast_client::{
    read_status, request_reload, status_text, ClientConfig, ClientError, ReloadOutcome, Ticket, WaitStrategy,
};
use lanecast_schema::{Gaussian2, Prediction, Status, N_MODES, N_NODES};
use numpy::ndarray::{Array1, Array2, Array3, Array4};
use numpy::{IntoPyArray, PyArray1, PyArray2, PyArray3, PyArray4};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};

use crate::args::seconds;
use crate::groups::Groups;
use crate::{client_error, from_json_text};

/// A connection to `lanecastd` (one per thread, like the Rust client; it reconnects by itself
/// after a daemon restart).
#[pyclass(module = "lanecast._lanecast")]
#[derive(Debug)]
pub struct Client {
    inner: Owned,
    timeout: Duration,
}

/// The Rust client, used only on the thread that made it ([`Owned::get`] refuses the others
/// with a `RuntimeError`) and released on whichever thread Python lets go of it.
#[derive(Debug)]
struct Owned {
    thread: ThreadId,
    client: lanecast_client::Client,
}

// SAFETY: the iceoryx2 ports in the client are not `Send` because their reference counts are
// not atomic. Every call that uses them goes through `Owned::get` on the owning thread, or runs
// on it with the GIL released (`Client::wait`). The one exception is the drop: pyo3 drops a
// pyclass once no borrow of it is left, so no thread can reach the ports any more, and they
// share nothing with another client (each has its own node).
unsafe impl Send for Owned {}
// SAFETY: as above; pyo3's borrow flag never lets two threads hold it at once.
unsafe impl Sync for Owned {}

impl Owned {
    fn get(&mut self) -> PyResult<&mut lanecast_client::Client> {
        match std::thread::current().id() == self.thread {
            true => Ok(&mut self.client),
            false => Err(pyo3::exceptions::PyRuntimeError::new_err(
                "a lanecast Client belongs to the thread that made it: make one per thread",
            )),
        }
    }

    /// A method, so that the closure in `Client::wait` captures the whole (`Send`) wrapper.
    fn wait(
        &mut self,
        ticket: Ticket,
        timeout: Duration,
        interrupted: impl FnMut() -> bool,
    ) -> Result<Vec<Prediction>, ClientError> {
        self.client.wait_interruptible(ticket, timeout, interrupted).map(|view| view.to_vec())
    }
}

#[pymethods]
impl Client {
    #[new]
    #[pyo3(signature = (service=lanecast_schema::DEFAULT_SERVICE.to_string(), *, max_groups=64, max_in_flight=4, wait="block", timeout_s=5.0, budget_s=0.0))]
    fn new(
        py: Python<'_>,
        service: String,
        max_groups: usize,
        max_in_flight: usize,
        wait: &str,
        timeout_s: f64,
        budget_s: f64,
    ) -> PyResult<Self> {
        let bad = |message: String| crate::raise(py, "BadRequestError", message);
        let wait: WaitStrategy = wait.parse().map_err(bad)?;
        if max_groups == 0 || max_in_flight == 0 {
            return Err(bad(format!(
                "max_groups = {max_groups}, max_in_flight = {max_in_flight}: give at least 1"
            )));
        }
        let config = ClientConfig::new()
            .service(&service)
            .max_groups_per_request(max_groups)
            .max_in_flight(max_in_flight)
            .wait_strategy(wait)
            .budget(seconds(py, "budget_s", budget_s, true)?);
        let timeout = seconds(py, "timeout_s", timeout_s, false)?;
        let client = lanecast_client::Client::connect(config).map_err(|e| client_error(py, e))?;
        Ok(Self { inner: Owned { thread: std::thread::current().id(), client }, timeout })
    }

    /// Predicts `groups`: a `Groups`, a (B, T, 9, 4) or (T, 9, 4) states array (see
    /// `Groups.from_arrays`), or one dict or a list of dicts in the JSON form of
    /// `lanecast predict`. Waits up to `timeout_s` (default: the client's).
    #[pyo3(signature = (groups, timeout_s=None))]
    fn predict(
        &mut self,
        py: Python<'_>,
        groups: &Bound<'_, PyAny>,
        timeout_s: Option<f64>,
    ) -> PyResult<Predictions> {
        let groups = as_groups(py, groups)?;
        let timeout = match timeout_s {
            Some(s) => seconds(py, "timeout_s", s, false)?,
            None => self.timeout,
        };
        let ticket = self.inner.get()?.submit(&groups.groups).map_err(|e| client_error(py, e))?;
        let answer = self.wait(py, ticket, timeout);
        if answer.is_err() {
            self.inner.client.cancel(ticket);
        }
        Ok(Predictions { predictions: answer? })
    }

    #[getter]
    fn service(&self) -> String {
        self.inner.client.config().service_name().to_string()
    }

    fn __repr__(&self) -> String {
        format!(
            "Client(service={:?}, connected={})",
            self.inner.client.config().service_name(),
            self.inner.client.is_connected()
        )
    }
}

impl Client {
    /// Waits for `ticket` with the GIL released, so other Python threads run meanwhile, and
    /// stops for Ctrl-C (or any signal whose Python handler raises) within about 10 ms.
    fn wait(&mut self, py: Python<'_>, ticket: Ticket, timeout: Duration) -> PyResult<Vec<Prediction>> {
        let deadline = Instant::now() + timeout;
        loop {
            let mut raised: Option<PyErr> = None;
            let owned = &mut self.inner;
            let left = deadline.saturating_duration_since(Instant::now());
            let answer = py.detach(|| {
                let interrupted = || match Python::attach(|py| py.check_signals()) {
                    Ok(()) => false,
                    Err(e) => {
                        raised = Some(e);
                        true
                    }
                };
                owned.wait(ticket, left, interrupted)
            });
            match (answer, raised) {
                (_, Some(e)) => return Err(e),
                (Ok(predictions), None) => return Ok(predictions),
                // A signal cut a blocking wait short (EINTR): its handler may raise, else go on.
                (Err(ClientError::Interrupted), None) => py.check_signals()?,
                // The whole wait, not its last slice after a signal.
                (Err(ClientError::Timeout { service, .. }), None) => {
                    return Err(client_error(py, ClientError::Timeout { service, timeout }))
                }
                (Err(e), None) => return Err(client_error(py, e)),
            }
        }
    }
}

fn as_groups(py: Python<'_>, groups: &Bound<'_, PyAny>) -> PyResult<Groups> {
    if let Ok(g) = groups.cast::<Groups>() {
        return Ok(g.get().clone());
    }
    let dicts = match groups.cast::<PyList>() {
        Ok(list) => list.get_item(0).map_or(true, |first| first.is_instance_of::<PyDict>()),
        Err(_) => groups.is_instance_of::<PyDict>(),
    };
    if dicts {
        return Groups::from_dicts(py, groups);
    }
    let from_arrays = py.get_type::<Groups>().getattr("from_arrays")?;
    Ok(from_arrays.call1((groups,))?.cast_into::<Groups>()?.get().clone())
}

/// The answers of one request, in request order, as numpy arrays (one row per group; rows
/// of groups that were not predicted hold NaN). `to_dicts()` gives the JSON form of
/// `lanecast predict --json`.
#[pyclass(module = "lanecast._lanecast", frozen)]
#[derive(Debug)]
pub struct Predictions {
    predictions: Vec<Prediction>,
}

impl Predictions {
    /// Future steps of the answered groups (every one comes from the same model).
    fn steps(&self) -> usize {
        self.predictions.iter().map(Prediction::steps).max().unwrap_or(0)
    }

    fn ok_rows(&self) -> impl Iterator<Item = (usize, &Prediction)> {
        self.predictions.iter().enumerate().filter(|(_, p)| p.status() == Some(Status::Ok))
    }

    fn per_group<'py, T: numpy::Element + Copy>(
        &self,
        py: Python<'py>,
        f: impl Fn(&Prediction) -> T,
    ) -> Bound<'py, PyArray1<T>> {
        self.predictions.iter().map(f).collect::<Array1<T>>().into_pyarray(py)
    }

    fn per_slot<'py>(
        &self,
        py: Python<'py>,
        f: impl Fn(&Prediction) -> [f32; N_NODES],
    ) -> Bound<'py, PyArray2<f32>> {
        let mut out = Array2::from_elem((self.predictions.len(), N_NODES), f32::NAN);
        for (g, p) in self.ok_rows() {
            for (i, v) in f(p).into_iter().enumerate() {
                out[(g, i)] = v;
            }
        }
        out.into_pyarray(py)
    }

    fn intentions<'py>(
        &self,
        py: Python<'py>,
        f: impl Fn(&Prediction) -> &[[f32; 3]],
    ) -> Bound<'py, PyArray3<f32>> {
        let n = self.steps();
        let mut out = Array3::from_elem((self.predictions.len(), n, 3), f32::NAN);
        for (g, p) in self.ok_rows() {
            for (k, probs) in f(p).iter().take(n).enumerate() {
                for (c, v) in probs.iter().enumerate() {
                    out[(g, k, c)] = *v;
                }
            }
        }
        out.into_pyarray(py)
    }
}

/// A Gaussian as the 5 numbers [mu_x, mu_y, sigma_x, sigma_y, rho].
fn gaussian(g: &Gaussian2) -> [f32; 5] {
    [g.mu[0], g.mu[1], g.sigma[0], g.sigma[1], g.rho]
}

#[pymethods]
impl Predictions {
    fn __len__(&self) -> usize {
        self.predictions.len()
    }

    /// Prediction `i` in the JSON form of `lanecast predict --json`.
    fn __getitem__<'py>(&self, py: Python<'py>, i: isize) -> PyResult<Bound<'py, PyAny>> {
        let n = self.predictions.len() as isize;
        let index = if i < 0 { i + n } else { i };
        if !(0..n).contains(&index) {
            return Err(pyo3::exceptions::PyIndexError::new_err(format!("prediction {i} of {n}")));
        }
        from_json_text(py, &prediction_to_json(&self.predictions[index as usize]).to_string())
    }

    /// Every prediction in the JSON form of `lanecast predict --json`.
    fn to_dicts<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let all: Vec<_> = self.predictions.iter().map(prediction_to_json).collect();
        from_json_text(py, &serde_json::Value::Array(all).to_string())
    }

    /// Per group: 0 ok, 1 invalid, 2 deadline exceeded, 3 overloaded, 4 model not ready, 5 internal.
    #[getter]
    fn status<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<u32>> {
        self.per_group(py, |p| p.status)
    }

    /// Per group: whether it was predicted.
    #[getter]
    fn ok<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<bool>> {
        self.per_group(py, |p| p.status() == Some(Status::Ok))
    }

    /// Per group: None when predicted, else why not (the same text as `lanecast predict`).
    #[getter]
    fn errors(&self) -> Vec<Option<String>> {
        self.predictions.iter().map(|p| (p.status() != Some(Status::Ok)).then(|| status_text(p))).collect()
    }

    #[getter]
    fn stream_id<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<u64>> {
        self.per_group(py, |p| p.stream_id)
    }

    #[getter]
    fn target_id<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<u64>> {
        self.per_group(py, |p| p.target_id)
    }

    #[getter]
    fn sequence<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<u64>> {
        self.per_group(py, |p| p.sequence)
    }

    /// Which weights answered each group (the daemon's model version).
    #[getter]
    fn model_version<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<u64>> {
        self.per_group(py, |p| p.model_version)
    }

    /// Time from the daemon receiving the request to its response, per group, in ns.
    #[getter]
    fn daemon_ns<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<u64>> {
        self.per_group(py, |p| p.timing.total_ns)
    }

    /// Seconds between future steps.
    #[getter]
    fn sample_period_s(&self) -> f32 {
        self.ok_rows().map(|(_, p)| p.sample_period_s).next().unwrap_or(f32::NAN)
    }

    /// (B, F, 3) lateral intention probabilities per future step: keep, left, right.
    #[getter]
    fn lateral<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray3<f32>> {
        self.intentions(py, |p| &p.lateral)
    }

    /// (B, F, 3) longitudinal intention probabilities: constant, accelerate, decelerate.
    #[getter]
    fn longitudinal<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray3<f32>> {
        self.intentions(py, |p| &p.longitudinal)
    }

    /// (B, F, 5) fused trajectory: [mu_x, mu_y, sigma_x, sigma_y, rho] per future step, in the
    /// target-at-T frame (origin at the target's last position, x along the road, y left).
    #[getter]
    fn fused<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray3<f32>> {
        let n = self.steps();
        let mut out = Array3::from_elem((self.predictions.len(), n, 5), f32::NAN);
        for (g, p) in self.ok_rows() {
            for (k, step) in p.fused.iter().take(n).enumerate() {
                for (c, v) in gaussian(step).into_iter().enumerate() {
                    out[(g, k, c)] = v;
                }
            }
        }
        out.into_pyarray(py)
    }

    /// (B, 9, F, 5) one trajectory per intention mode (index 3 * lateral + longitudinal).
    #[getter]
    fn modes<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray4<f32>> {
        let n = self.steps();
        let mut out = Array4::from_elem((self.predictions.len(), N_MODES, n, 5), f32::NAN);
        for (g, p) in self.ok_rows() {
            for (m, mode) in p.modes.iter().enumerate() {
                for (k, step) in mode.trajectory.iter().take(n).enumerate() {
                    for (c, v) in gaussian(step).into_iter().enumerate() {
                        out[(g, m, k, c)] = v;
                    }
                }
            }
        }
        out.into_pyarray(py)
    }

    /// (B, 9) probability of each mode.
    #[getter]
    fn mode_probability<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f32>> {
        self.per_slot(py, |p| p.modes.map(|m| m.probability))
    }

    /// (B, 9) how strongly each slot acts on the target over the history.
    #[getter]
    fn interaction_history<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f32>> {
        self.per_slot(py, |p| p.interaction_history)
    }

    /// (B, 9) how strongly each slot acts on the target over the future.
    #[getter]
    fn interaction_future<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f32>> {
        self.per_slot(py, |p| p.interaction_future)
    }

    fn __repr__(&self) -> String {
        let ok = self.ok_rows().count();
        format!("Predictions({} groups, {ok} ok, {} future steps)", self.predictions.len(), self.steps())
    }
}

/// The readiness probe: the daemon's status record as a dict (the JSON of
/// `lanecast stats --json`). Raises `NoDaemonError` when nobody serves `service` and
/// `DaemonTimeoutError` when a daemon holds it but does not answer within `timeout_s`.
#[pyfunction]
#[pyo3(signature = (service=lanecast_schema::DEFAULT_SERVICE.to_string(), timeout_s=2.0))]
pub fn status(py: Python<'_>, service: String, timeout_s: f64) -> PyResult<Bound<'_, PyAny>> {
    let timeout = seconds(py, "timeout_s", timeout_s, false)?;
    let s = py.detach(|| read_status(&service, timeout)).map_err(|e| client_error(py, e))?;
    from_json_text(py, &status_to_json(&s).to_string())
}

/// Asks the daemon serving `service` to load its weights file again (as SIGHUP and
/// `lanecast reload` do) and returns the model version that now serves, in hex as `status`
/// gives it. Raises `ReloadError` with the daemon's reason when the new weights failed
/// validation (the old model keeps serving), `NoDaemonError` / `DaemonTimeoutError` as
/// `status` does.
#[pyfunction]
#[pyo3(signature = (service=lanecast_schema::DEFAULT_SERVICE.to_string(), timeout_s=30.0))]
pub fn reload(py: Python<'_>, service: String, timeout_s: f64) -> PyResult<String> {
    let timeout = seconds(py, "timeout_s", timeout_s, false)?;
    match py.detach(|| request_reload(&service, None, timeout)) {
        Ok(ReloadOutcome::Swapped { model_version }) => Ok(format!("{model_version:016x}")),
        Ok(ReloadOutcome::Failed { reason }) => Err(crate::raise(
            py,
            "ReloadError",
            format!("reload failed, the old model keeps serving: {reason}"),
        )),
        Err(e) => Err(client_error(py, e)),
    }
}
