//! The JSON form of a vehicle group (what `lanecast predict --input` reads, `examples/group.json`),
//! of a prediction (what `lanecast predict --json` prints) and of the daemon's status record
//! (`lanecast stats --json`). The Python package's dict form is the same, so each format is
//! written once.
//!
//! ```json
//! { "stream_id": 1, "target_id": 17, "sequence": 0, "sample_period_s": 0.2,
//!   "nodes": [
//!     { "slot": "target", "id": 17, "class": "car", "length": 4.6, "width": 1.8,
//!       "states": [[250.0, 0.0, 28.0, 0.0], null, ...] },
//!     { "slot": "preceding", ... } ] }
//! ```
//!
//! `slot` is one of target, left_preceding, preceding, right_preceding, left, right,
//! left_following, following, right_following (or 0-8). `states` holds one `[x, y, vx, vy]`
//! per history step, oldest first, or `null` where the vehicle was not seen; every node has
//! the same number of steps. Metres and m/s, x along the road, y positive to the left, any
//! origin (the daemon re-centres on the target's last position). `class`: car, truck,
//! motorcycle. Optional `timestamps_s` (default: k * sample_period_s).

use lanecast_schema::{Gaussian2, Prediction, VehicleClass, VehicleGroup, VehicleState, N_NODES, T_MAX};
use lanecast_vocab::slot::NAMES as SLOT_NAMES;
use lanecast_vocab::{Lateral, Longitudinal};
use serde::Deserialize;
use serde_json::{json, Value};

use crate::protocol::{DaemonStatus, REJECT_REASONS};
use crate::status_text;

/// What is wrong with a group's JSON.
#[derive(Debug, thiserror::Error)]
pub enum GroupJsonError {
    #[error("parsing the group JSON: {0}")]
    Syntax(#[from] serde_json::Error),
    #[error("each node needs 1 to {T_MAX} states, found {0}")]
    Steps(usize),
    #[error("timestamps_s has {given} entries, the nodes have {steps} steps")]
    Timestamps { given: usize, steps: usize },
    #[error("unknown slot {0}: use 0-8 or one of {names}", names = SLOT_NAMES.join(", "))]
    UnknownSlot(Value),
    #[error("slot {0} given twice")]
    DuplicateSlot(&'static str),
    #[error("node {id} has {given} states, the first node has {steps}")]
    NodeSteps { id: u64, given: usize, steps: usize },
    #[error("unknown class '{0}': use {names}", names = VehicleClass::NAMES.join(", "))]
    UnknownClass(String),
    #[error("the group has no target node")]
    NoTarget,
    #[error("{field} = {value}: give a finite time of at least 0 s (seconds since any epoch)")]
    BadTime { field: &'static str, value: f64 },
}

/// Seconds -> the wire's nanoseconds; a negative, non-finite or unrepresentable time is an
/// error, not a saturating cast that reports something else later.
fn nanos(field: &'static str, seconds: f64) -> Result<u64, GroupJsonError> {
    let ns = (seconds * 1e9).round();
    if ns.is_finite() && (0.0..u64::MAX as f64).contains(&ns) {
        Ok(ns as u64)
    } else {
        Err(GroupJsonError::BadTime { field, value: seconds })
    }
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct GroupJson {
    #[serde(default)]
    stream_id: u64,
    target_id: u64,
    #[serde(default)]
    sequence: u64,
    sample_period_s: f64,
    #[serde(default)]
    timestamps_s: Option<Vec<f64>>,
    nodes: Vec<NodeJson>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct NodeJson {
    slot: Value,
    id: u64,
    #[serde(default = "default_class")]
    class: String,
    length: f32,
    width: f32,
    states: Vec<Option<[f32; 4]>>,
}

fn default_class() -> String {
    VehicleClass::Car.name().into()
}

fn slot_index(v: &Value) -> Result<usize, GroupJsonError> {
    let idx = match v {
        Value::Number(n) => n.as_u64().and_then(|n| usize::try_from(n).ok()),
        Value::String(s) => SLOT_NAMES.iter().position(|name| name == s),
        _ => None,
    };
    idx.filter(|&i| i < N_NODES).ok_or_else(|| GroupJsonError::UnknownSlot(v.clone()))
}

/// Parses the JSON text of one group.
pub fn parse_group(text: &str) -> Result<VehicleGroup, GroupJsonError> {
    group_from_json(serde_json::from_str(text)?)
}

/// Reads one group from an already parsed JSON value.
pub fn group_from_value(value: Value) -> Result<VehicleGroup, GroupJsonError> {
    group_from_json(serde_json::from_value(value)?)
}

fn group_from_json(j: GroupJson) -> Result<VehicleGroup, GroupJsonError> {
    let Some(first) = j.nodes.first() else { return Err(GroupJsonError::NoTarget) };
    let n_steps = first.states.len();
    if n_steps == 0 || n_steps > T_MAX {
        return Err(GroupJsonError::Steps(n_steps));
    }
    let mut g = VehicleGroup {
        stream_id: j.stream_id,
        target_id: j.target_id,
        sequence: j.sequence,
        sample_period_ns: nanos("sample_period_s", j.sample_period_s)?,
        n_steps: n_steps as u32,
        ..VehicleGroup::default()
    };
    let stamps: Vec<f64> =
        j.timestamps_s.unwrap_or_else(|| (0..n_steps).map(|k| k as f64 * j.sample_period_s).collect());
    if stamps.len() != n_steps {
        return Err(GroupJsonError::Timestamps { given: stamps.len(), steps: n_steps });
    }
    for (k, t) in stamps.iter().enumerate() {
        g.timestamps_ns[k] = nanos("timestamps_s", *t)?;
    }
    let mut seen = [false; N_NODES];
    for node in &j.nodes {
        let slot = slot_index(&node.slot)?;
        if std::mem::replace(&mut seen[slot], true) {
            return Err(GroupJsonError::DuplicateSlot(SLOT_NAMES[slot]));
        }
        if node.states.len() != n_steps {
            return Err(GroupJsonError::NodeSteps { id: node.id, given: node.states.len(), steps: n_steps });
        }
        let class = VehicleClass::from_name(&node.class)
            .ok_or_else(|| GroupJsonError::UnknownClass(node.class.clone()))?;
        g.node_ids[slot] = node.id;
        for (k, s) in node.states.iter().enumerate() {
            if let Some([x, y, vx, vy]) = s {
                g.states[k][slot] = VehicleState::new([*x, *y], [*vx, *vy], node.length, node.width, class);
            }
        }
    }
    if !seen[0] {
        return Err(GroupJsonError::NoTarget);
    }
    Ok(g)
}

/// A prediction as JSON: what `lanecast predict --json` prints.
pub fn prediction_to_json(p: &Prediction) -> Value {
    let n = p.steps();
    let gauss = |g: &Gaussian2| json!({ "mu": g.mu, "sigma": g.sigma, "rho": g.rho });
    json!({
        "stream_id": p.stream_id,
        "target_id": p.target_id,
        "sequence": p.sequence,
        "status": status_text(p),
        "model_version": format!("{:016x}", p.model_version),
        "sample_period_s": p.sample_period_s,
        "timing_ns": { "queue": p.timing.queue_ns, "compute": p.timing.compute_ns, "total": p.timing.total_ns,
                       "batch_groups": p.timing.batch_groups },
        "lateral": &p.lateral[..n],
        "longitudinal": &p.longitudinal[..n],
        "fused": p.fused[..n].iter().map(gauss).collect::<Vec<_>>(),
        "modes": p.modes.iter().map(|m| json!({
            "lateral": Lateral::from_index(m.lateral).map(Lateral::name),
            "longitudinal": Longitudinal::from_index(m.longitudinal).map(Longitudinal::name),
            "probability": m.probability,
            "trajectory": m.trajectory[..n].iter().map(gauss).collect::<Vec<_>>(),
        })).collect::<Vec<_>>(),
        "interaction_history": p.interaction_history,
        "interaction_future": p.interaction_future,
    })
}

/// Name of a [`crate::WaitStrategy::code`] as the status record carries it.
pub fn wait_strategy_name(code: u32) -> &'static str {
    ["spin", "block", "hybrid"].get(code as usize).copied().unwrap_or("unknown")
}

/// The daemon's status record as JSON: what `lanecast stats --json` prints, the numbers of
/// its table under the record's own field names (times in ns).
pub fn status_to_json(s: &DaemonStatus) -> Value {
    let by_status: serde_json::Map<String, Value> =
        REJECT_REASONS.iter().zip(s.groups_by_status).map(|(r, n)| (r.to_string(), n.into())).collect();
    json!({
        "protocol_version": s.protocol_version,
        "pid": s.pid,
        "uptime_ns": s.uptime_ns,
        "model_version": format!("{:016x}", s.model_version),
        "config_hash": format!("{:016x}", s.config_hash),
        "wait_strategy": wait_strategy_name(s.wait_strategy),
        "max_batch": s.max_batch,
        "max_clients": s.max_clients,
        "max_groups_per_request": s.max_groups_per_request,
        "connected_clients": s.connected_clients,
        "requests": s.requests,
        "groups": s.groups,
        "batches": s.batches,
        "groups_by_status": by_status,
        "requests_rejected": {
            "protocol_mismatch": s.requests_rejected[1],
            "too_many_groups": s.requests_rejected[2],
            "malformed": s.requests_rejected[3],
        },
        "responses_lost": s.responses_lost,
        "latency_p50_ns": s.latency_p50_ns,
        "latency_p99_ns": s.latency_p99_ns,
        "latency_max_ns": s.latency_max_ns,
        "compute_p50_ns": s.compute_p50_ns,
        "compute_p99_ns": s.compute_p99_ns,
        "reloads": s.reloads,
        "reload_failures": s.reload_failures,
        "last_reload_error": s.last_reload_error.text(),
        "overload_episodes": s.overload_episodes,
        "offered_load": f64::from(s.offered_load_permille) / 1e3,
        "overloaded": s.overloaded != 0,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn example_group_parses_and_validates() {
        let g = parse_group(include_str!("../../examples/group.json")).expect("example parses");
        assert_eq!(g.n_steps, 16);
        let limits = lanecast_schema::ModelLimits {
            history_steps: 16,
            future_steps: 25,
            sample_period_ns: 200_000_000,
        };
        g.validate(&limits).expect("example is a valid group");
    }

    #[test]
    fn errors_name_the_field() {
        let bad_slot = r#"{"target_id":1,"sample_period_s":0.2,"nodes":[{"slot":"behind","id":1,"length":4,"width":2,"states":[[0,0,0,0]]}]}"#;
        let e = parse_group(bad_slot).expect_err("unknown slot").to_string();
        assert!(e.contains("unknown slot \"behind\"") && e.contains("left_following"), "{e}");
        let no_target = bad_slot.replace("\"behind\"", "2");
        assert_eq!(
            parse_group(&no_target).expect_err("no target").to_string(),
            "the group has no target node"
        );
        let truck = bad_slot.replace("\"behind\"", "0").replace("\"id\":1,", "\"id\":1,\"class\":\"bus\",");
        assert!(parse_group(&truck).expect_err("class").to_string().contains("unknown class 'bus'"));
        let empty = r#"{"target_id":1,"sample_period_s":0.2,"nodes":[]}"#;
        assert_eq!(parse_group(empty).expect_err("no nodes").to_string(), "the group has no target node");
        let target = bad_slot.replace("\"behind\"", "0");
        let negative = target.replace("0.2", "-0.2");
        let e = parse_group(&negative).expect_err("negative period").to_string();
        assert_eq!(e, "sample_period_s = -0.2: give a finite time of at least 0 s (seconds since any epoch)");
        let stamp = target.replace("\"nodes\"", "\"timestamps_s\":[-5],\"nodes\"");
        let e = parse_group(&stamp).expect_err("negative stamp").to_string();
        assert!(e.starts_with("timestamps_s = -5:"), "{e}");
    }
}
