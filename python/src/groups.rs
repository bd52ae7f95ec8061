//! Vehicle groups from Python: numpy arrays, dicts in the JSON form of `lanecast predict`, or
//! the frame builder.

use lanecast_client::json::group_from_value;
use lanecast_client::{FrameBuilderConfig, TrackedObject};
use lanecast_schema::{VehicleClass, VehicleGroup, VehicleState, N_NODES, T_MAX};
use numpy::ndarray::{Array4, Ix1, Ix2};
use numpy::{AllowTypeChange, IntoPyArray, PyArray4, PyArrayLike3, PyArrayLike4};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList, PyTuple};

use crate::args::{array, check_len, check_shape, period_ns, whole};
use crate::{group_error, to_json_text};

/// Default box of a vehicle given without one (a car).
const DEFAULT_LENGTH_M: f32 = 4.5;
const DEFAULT_WIDTH_M: f32 = 1.8;

/// Vehicle groups ready to send: `Groups.from_arrays`, `Groups.from_dicts`, `FrameBuilder.build`.
#[pyclass(module = "lanecast._lanecast", frozen)]
#[derive(Debug, Clone)]
pub struct Groups {
    pub groups: Vec<VehicleGroup>,
}

#[pymethods]
impl Groups {
    /// Groups from arrays: `states` (B, T, 9, 4) or (T, 9, 4) of [x, y, vx, vy] per step and
    /// slot, NaN where the slot's vehicle was not seen. Optional per group and slot: `lengths`,
    /// `widths` (B, 9), `classes` (B, 9; 0 car, 1 truck, 2 motorcycle), `node_ids` (B, 9;
    /// default slot + 1 where a vehicle is present); per group `stream_ids`, `sequences` (B,).
    #[staticmethod]
    #[pyo3(signature = (states, *, sample_period_s=0.2, lengths=None, widths=None, classes=None, node_ids=None, stream_ids=None, sequences=None))]
    #[allow(clippy::too_many_arguments)]
    fn from_arrays(
        py: Python<'_>,
        states: &Bound<'_, PyAny>,
        sample_period_s: f64,
        lengths: Option<&Bound<'_, PyAny>>,
        widths: Option<&Bound<'_, PyAny>>,
        classes: Option<&Bound<'_, PyAny>>,
        node_ids: Option<&Bound<'_, PyAny>>,
        stream_ids: Option<&Bound<'_, PyAny>>,
        sequences: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<Self> {
        let period_ns = period_ns(py, "sample_period_s", sample_period_s)?;
        let lengths = lengths.map(|a| array::<f32, Ix2>("lengths", a)).transpose()?;
        let widths = widths.map(|a| array::<f32, Ix2>("widths", a)).transpose()?;
        let classes = classes.map(|a| whole::<u8, Ix2>("classes", a)).transpose()?;
        let node_ids = node_ids.map(|a| whole::<u64, Ix2>("node_ids", a)).transpose()?;
        let stream_ids = stream_ids.map(|a| whole::<u64, Ix1>("stream_ids", a)).transpose()?;
        let sequences = sequences.map(|a| whole::<u64, Ix1>("sequences", a)).transpose()?;
        let states = batch_of_states(states)?;
        let states = states.as_array();
        let (b, t, nodes, four) = states.dim();
        if t == 0 || t > T_MAX || nodes != N_NODES || four != 4 {
            return Err(group_error(
                py,
                format!("states has shape ({b}, {t}, {nodes}, {four}): want (groups, 1 to {T_MAX} steps, {N_NODES} slots, 4)"),
            ));
        }
        let slots = (b, N_NODES);
        let lengths =
            lengths.as_ref().map(|a| check_shape(py, "lengths", a.as_array(), slots)).transpose()?;
        let widths = widths.as_ref().map(|a| check_shape(py, "widths", a.as_array(), slots)).transpose()?;
        let classes =
            classes.as_ref().map(|a| check_shape(py, "classes", a.as_array(), slots)).transpose()?;
        let node_ids =
            node_ids.as_ref().map(|a| check_shape(py, "node_ids", a.as_array(), slots)).transpose()?;
        let stream_ids =
            stream_ids.as_ref().map(|a| check_len(py, "stream_ids", a.as_array(), b)).transpose()?;
        let sequences =
            sequences.as_ref().map(|a| check_len(py, "sequences", a.as_array(), b)).transpose()?;
        let mut groups = Vec::with_capacity(b);
        for g in 0..b {
            let mut group = VehicleGroup {
                stream_id: stream_ids.map_or(0, |s| s[g]),
                sequence: sequences.map_or(0, |s| s[g]),
                sample_period_ns: period_ns,
                n_steps: t as u32,
                ..VehicleGroup::default()
            };
            for k in 0..t {
                group.timestamps_ns[k] = (k as u64 + 1) * period_ns;
            }
            for node in 0..N_NODES {
                let class_code = classes.map_or(0, |c| c[(g, node)]);
                let class = VehicleClass::from_index(class_code).ok_or_else(|| {
                    group_error(
                        py,
                        format!("classes[{g}, {node}] = {class_code}: use 0 car, 1 truck, 2 motorcycle"),
                    )
                })?;
                let length = lengths.map_or(DEFAULT_LENGTH_M, |a| a[(g, node)]);
                let width = widths.map_or(DEFAULT_WIDTH_M, |a| a[(g, node)]);
                let mut seen = false;
                for k in 0..t {
                    let s = states.slice(numpy::ndarray::s![g, k, node, ..]);
                    if s[0].is_nan() {
                        continue;
                    }
                    seen = true;
                    group.states[k][node] =
                        VehicleState::new([s[0], s[1]], [s[2], s[3]], length, width, class);
                }
                if seen {
                    group.node_ids[node] = node_ids.map_or(node as u64 + 1, |ids| ids[(g, node)]);
                }
            }
            group.target_id = group.node_ids[0];
            groups.push(group);
        }
        Ok(Self { groups })
    }

    /// Groups from dicts in the JSON form of `lanecast predict --input` (`examples/group.json`):
    /// one dict or a list of them.
    #[staticmethod]
    pub fn from_dicts(py: Python<'_>, dicts: &Bound<'_, PyAny>) -> PyResult<Self> {
        let items: Vec<Bound<'_, PyAny>> = if let Ok(list) = dicts.cast::<PyList>() {
            list.iter().collect()
        } else if let Ok(tuple) = dicts.cast::<PyTuple>() {
            tuple.iter().collect()
        } else {
            vec![dicts.clone()]
        };
        let mut groups = Vec::with_capacity(items.len());
        for (i, item) in items.iter().enumerate() {
            if !item.is_instance_of::<PyDict>() {
                return Err(group_error(py, format!("group {i} is not a dict")));
            }
            let value: serde_json::Value = serde_json::from_str(&to_json_text(item)?)
                .map_err(|e| group_error(py, format!("group {i}: {e}")))?;
            groups.push(group_from_value(value).map_err(|e| group_error(py, format!("group {i}: {e}")))?);
        }
        Ok(Self { groups })
    }

    /// The histories as a (B, T, 9, 4) float32 array of [x, y, vx, vy], NaN where absent.
    fn states<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray4<f32>> {
        let t = self.groups.iter().map(|g| g.steps().len()).max().unwrap_or(0);
        let mut out = Array4::from_elem((self.groups.len(), t, N_NODES, 4), f32::NAN);
        for (g, group) in self.groups.iter().enumerate() {
            for (k, nodes) in group.steps().iter().enumerate() {
                for (node, s) in nodes.iter().enumerate().filter(|(_, s)| s.is_present()) {
                    let row = [s.position[0], s.position[1], s.velocity[0], s.velocity[1]];
                    for (c, v) in row.into_iter().enumerate() {
                        out[(g, k, node, c)] = v;
                    }
                }
            }
        }
        out.into_pyarray(py)
    }

    /// Track ids per group and slot (0 for an empty slot).
    #[getter]
    fn node_ids(&self) -> Vec<[u64; N_NODES]> {
        self.groups.iter().map(|g| g.node_ids).collect()
    }

    fn __len__(&self) -> usize {
        self.groups.len()
    }

    fn __add__(&self, other: &Groups) -> Groups {
        Groups { groups: self.groups.iter().chain(&other.groups).copied().collect() }
    }

    fn __repr__(&self) -> String {
        let targets: Vec<String> = self.groups.iter().take(8).map(|g| g.target_id.to_string()).collect();
        let more = if self.groups.len() > 8 { ", ..." } else { "" };
        format!("Groups({} groups, targets [{}{more}])", self.groups.len(), targets.join(", "))
    }
}

/// `states` as a 4-D array, a single group's 3-D array becoming a batch of one.
fn batch_of_states<'py>(states: &Bound<'py, PyAny>) -> PyResult<PyArrayLike4<'py, f32, AllowTypeChange>> {
    if let Ok(one) = states.extract::<PyArrayLike3<'py, f32, AllowTypeChange>>() {
        let array = one.as_array().insert_axis(numpy::ndarray::Axis(0)).to_owned();
        return array.into_pyarray(states.py()).into_any().extract();
    }
    states.extract().map_err(|e: PyErr| {
        let py = states.py();
        group_error(
            py,
            format!(
                "states: want a (groups, steps, {N_NODES}, 4) or (steps, {N_NODES}, 4) numeric array ({})",
                e.value(py)
            ),
        )
    })
}

/// The client's frame builder: tracked objects per tick in, vehicle groups out, slots chosen
/// with the neighbour rule of the training data.
#[pyclass(module = "lanecast._lanecast")]
#[derive(Debug)]
pub struct FrameBuilder {
    inner: lanecast_client::FrameBuilder,
}

#[pymethods]
impl FrameBuilder {
    #[new]
    #[pyo3(signature = (history_len=16, sample_period_s=0.2, max_range_m=None))]
    fn new(
        py: Python<'_>,
        history_len: usize,
        sample_period_s: f64,
        max_range_m: Option<f32>,
    ) -> PyResult<Self> {
        if !(1..=T_MAX).contains(&history_len) {
            return Err(group_error(py, format!("history_len = {history_len}: give 1 to {T_MAX} steps")));
        }
        let max_range_m = max_range_m.unwrap_or(FrameBuilderConfig::default().max_range_m);
        if !(max_range_m.is_finite() && max_range_m > 0.0) {
            return Err(group_error(
                py,
                format!("max_range_m = {max_range_m}: give a positive number of metres"),
            ));
        }
        let config = FrameBuilderConfig {
            history_len,
            sample_period_ns: period_ns(py, "sample_period_s", sample_period_s)?,
            max_range_m,
        };
        Ok(Self { inner: lanecast_client::FrameBuilder::new(config) })
    }

    /// Adds one tick, later than the last: per object its track id (non-zero, distinct),
    /// position (N, 2) in metres (x along the road), lane index (increasing to the right), and
    /// optionally lengths, widths (N,) and classes (N,; 0 car, 1 truck, 2 motorcycle). The tick
    /// sits on the sample grid by its time; velocities are estimated from the positions of the
    /// last ticks, as for the training data (`lanecast_vocab::kinematics`).
    #[pyo3(signature = (timestamp_s, ids, positions, lanes, lengths=None, widths=None, classes=None))]
    #[allow(clippy::too_many_arguments)]
    fn push_tick(
        &mut self,
        py: Python<'_>,
        timestamp_s: f64,
        ids: &Bound<'_, PyAny>,
        positions: &Bound<'_, PyAny>,
        lanes: &Bound<'_, PyAny>,
        lengths: Option<&Bound<'_, PyAny>>,
        widths: Option<&Bound<'_, PyAny>>,
        classes: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<()> {
        let timestamp_ns = (timestamp_s * 1e9).round();
        if !(0.0..u64::MAX as f64).contains(&timestamp_ns) {
            return Err(group_error(
                py,
                format!(
                    "timestamp_s = {timestamp_s}: give a finite time from 0 to 2^64 ns (about 584 years)"
                ),
            ));
        }
        let ids = whole::<u64, Ix1>("ids", ids)?;
        let positions = array::<f32, Ix2>("positions", positions)?;
        let lanes = whole::<i32, Ix1>("lanes", lanes)?;
        let lengths = lengths.map(|a| array::<f32, Ix1>("lengths", a)).transpose()?;
        let widths = widths.map(|a| array::<f32, Ix1>("widths", a)).transpose()?;
        let classes = classes.map(|a| whole::<u8, Ix1>("classes", a)).transpose()?;
        let ids = ids.as_array();
        let n = ids.len();
        let positions = check_shape(py, "positions", positions.as_array(), (n, 2))?;
        let lanes = check_len(py, "lanes", lanes.as_array(), n)?;
        let lengths = lengths.as_ref().map(|a| check_len(py, "lengths", a.as_array(), n)).transpose()?;
        let widths = widths.as_ref().map(|a| check_len(py, "widths", a.as_array(), n)).transpose()?;
        let classes = classes.as_ref().map(|a| check_len(py, "classes", a.as_array(), n)).transpose()?;
        let mut objects = Vec::with_capacity(n);
        for i in 0..n {
            let class_code = classes.map_or(0, |c| c[i]);
            let class = VehicleClass::from_index(class_code).ok_or_else(|| {
                group_error(py, format!("classes[{i}] = {class_code}: use 0 car, 1 truck, 2 motorcycle"))
            })?;
            objects.push(TrackedObject {
                id: ids[i],
                position: [positions[(i, 0)], positions[(i, 1)]],
                length: lengths.map_or(DEFAULT_LENGTH_M, |a| a[i]),
                width: widths.map_or(DEFAULT_WIDTH_M, |a| a[i]),
                class,
                lane: lanes[i],
            });
        }
        self.inner.push_tick(timestamp_ns as u64, &objects).map_err(|e| group_error(py, e))
    }

    /// The groups of `target_ids` over the held history; a target not seen at the current
    /// tick, or seen there only (no velocity yet), raises `GroupError`.
    #[pyo3(signature = (target_ids, stream_id=0, sequence=0))]
    fn build(&self, py: Python<'_>, target_ids: Vec<u64>, stream_id: u64, sequence: u64) -> PyResult<Groups> {
        let groups = target_ids
            .iter()
            .map(|&id| self.inner.build(id, stream_id, sequence).map_err(|e| group_error(py, e)))
            .collect::<PyResult<Vec<_>>>()?;
        Ok(Groups { groups })
    }

    /// Track ids of the 9 slots at the current tick (0 for empty), or None if the target is
    /// not seen there or has no velocity yet.
    fn assign_slots(&self, target_id: u64) -> Option<[u64; N_NODES]> {
        self.inner.assign_slots(target_id).ok()
    }

    /// Whether a full history is held.
    #[getter]
    fn is_full(&self) -> bool {
        self.inner.is_full()
    }

    fn clear(&mut self) {
        self.inner.clear();
    }

    fn __len__(&self) -> usize {
        self.inner.len()
    }
}
