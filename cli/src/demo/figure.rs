//! The demo's figure: one scored prediction drawn with what really happened.

use std::path::Path;

use lanecast_data::{highd, Recording};
use lanecast_plot::{ModeTrack, Scene};
use lanecast_schema::N_NODES;

use super::score::Issued;
use super::stream;
use crate::plot::mode_label;

/// A figure of `issued` in its own frame (origin at the target's last position).
pub fn scene(issued: &Issued, truth: &[[f32; 2]], dir: &Path, rec: &Recording) -> anyhow::Result<Scene> {
    let (g, p) = (&issued.group, &issued.prediction);
    let [ox, oy] = issued.origin();
    let steps = &g.states[..g.n_steps as usize];
    let history = (0..N_NODES)
        .map(|n| {
            let present = steps.iter().map(|s| &s[n]).filter(|s| s.is_present());
            present.map(|s| [s.position[0] - ox, s.position[1] - oy]).collect()
        })
        .collect();
    let f = p.steps();
    let modes = p
        .modes
        .iter()
        .map(|m| ModeTrack {
            label: mode_label(m.lateral.into(), m.longitudinal.into()),
            probability: m.probability,
            points: m.trajectory[..f].iter().map(|g| g.mu).collect(),
        })
        .collect();
    let road = stream::track(rec, g.target_id).map_or(0, |t| t.road);
    Ok(Scene {
        title: format!(
            "lanecastd: vehicle #{} at {:.1} s (demo, weights version {:016x})",
            g.target_id,
            issued.step as f32 * p.sample_period_s,
            p.model_version
        ),
        dt: p.sample_period_s,
        lane_markings: lane_markings(dir, road)?.into_iter().map(|y| y - oy).collect(),
        history,
        truth: truth.to_vec(),
        fused: p.fused[..f].iter().map(|g| g.mu).collect(),
        modes,
        lateral: p.lateral[..f].to_vec(),
        longitudinal: p.longitudinal[..f].to_vec(),
        adjacency_history: vec![p.interaction_history.to_vec()],
        adjacency_future: vec![p.interaction_future.to_vec()],
    })
}

/// The lane markings of `road` in the road frame, read from the highD recording meta.
fn lane_markings(dir: &Path, road: u8) -> anyhow::Result<Vec<f32>> {
    let Some(prefix) = highd::list_recordings(dir)?.into_iter().next() else { return Ok(Vec::new()) };
    let meta = highd::read_recording_meta(&highd::recording_paths(dir, &prefix)[0])?;
    Ok(highd::lane_markings(&meta, road))
}
