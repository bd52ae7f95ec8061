//! From data samples (`lanecast-data`) to model inputs and ground truth (`lanecast-model`).

use glam::Vec2;
use lanecast_data::samples::{feature, NodeStates};
use lanecast_data::Sample;
use lanecast_model::config::N_NODES;
use lanecast_model::{GroupInput, GroupTruth, NodeState};

fn node_state(f: &[f32]) -> NodeState {
    NodeState {
        pos: Vec2::new(f[feature::X], f[feature::Y]),
        vel: Vec2::new(f[feature::VX], f[feature::VY]),
        class: f[feature::CLASS] as u8,
        present: f[feature::PRESENT] > 0.5,
    }
}

fn node_states(step: &NodeStates) -> [NodeState; N_NODES] {
    std::array::from_fn(|n| node_state(&step[n]))
}

/// The history of a sample as the model sees it at inference.
pub fn to_input(sample: &Sample) -> GroupInput {
    GroupInput { history: sample.history.iter().map(node_states).collect(), intention_override: None }
}

/// The future of a sample: target path, all nodes' states, per-step intentions.
pub fn to_truth(sample: &Sample) -> GroupTruth {
    let state = |f: &[f32; 8]| [f[feature::X], f[feature::Y], f[feature::VX], f[feature::VY]];
    GroupTruth {
        future_target: sample.future.iter().map(|s| [s[0][feature::X], s[0][feature::Y]]).collect(),
        future_states: sample.future.iter().map(|s| std::array::from_fn(|n| state(&s[n]))).collect(),
        future_present: sample
            .future
            .iter()
            .map(|s| std::array::from_fn(|n| s[n][feature::PRESENT] > 0.5))
            .collect(),
        lateral: sample.lateral.iter().map(|&l| l as u8).collect(),
        longitudinal: sample.longitudinal.iter().map(|&l| l as u8).collect(),
    }
}
