//! The roughness of a node's history: how noisy its tracked positions are (not in the paper).
//!
//! Recorded and tracked histories (NGSIM, onboard trackers) carry position noise that clean
//! ones (drone recordings, our simulator's drone sensor) do not, and a network that sees both
//! without being told which is which extrapolates the noise as motion. The roughness is the
//! spread of the positions' second differences over the history: a few centimetres for a
//! smooth track (a real acceleration of 1 m/s^2 moves the second difference by 4 cm at 0.2 s),
//! tens of centimetres for a noisy one. It is computed here, from the same positions the model
//! reads, so every path that builds model inputs (readers, `FrameBuilder`, the daemon) agrees.

use crate::config::N_NODES;
use crate::graph::NodeState;

/// Fewer second differences than this give no estimate: the feature is then [`UNKNOWN`].
pub const MIN_SECOND_DIFFERENCES: usize = 3;
/// The feature of a node whose history is too short to tell: the smooth end of the scale.
pub const UNKNOWN: f32 = 0.0;
/// ln(metres) at the smooth end of the scale: 5 cm, the spread of the smoothest sensor the
/// training corpus has (the simulator's drone sensor: features 0.03-0.35, p10-p90).
const LN_SMOOTH: f32 = -3.0;
/// ln(metres) per unit of the feature.
const LN_SCALE: f32 = 2.0;
/// The feature stays within [0, LIMIT]. Smoother tracks than the training saw (a simulator's
/// exact positions sit near -0.9 on this scale) are read as smooth, not extrapolated to; a
/// track that jumps by tens of metres is simply rough.
const LIMIT: f32 = 3.0;

/// The roughness feature of every node of `history` (oldest step first): the pooled standard
/// deviation of the second differences of x and y over runs of three consecutive present
/// steps, as `(ln(sd) - LN_SMOOTH) / LN_SCALE`, clamped to [0, 3]. Absent nodes get [`UNKNOWN`]
/// (their input rows are masked anyway).
pub fn history_roughness(history: &[[NodeState; N_NODES]]) -> [f32; N_NODES] {
    std::array::from_fn(|n| node_roughness(history, n))
}

fn node_roughness(history: &[[NodeState; N_NODES]], n: usize) -> f32 {
    // Two passes over the windows instead of a buffer: the daemon calls this per request and
    // allocates nothing.
    let second_differences = || {
        history.windows(3).filter_map(move |w| {
            let [a, b, c] = [w[0][n], w[1][n], w[2][n]];
            (a.present && b.present && c.present)
                .then_some([a.pos.x - 2.0 * b.pos.x + c.pos.x, a.pos.y - 2.0 * b.pos.y + c.pos.y])
        })
    };
    let count = second_differences().count();
    if count < MIN_SECOND_DIFFERENCES {
        return UNKNOWN;
    }
    let k = count as f32;
    let mean = second_differences().fold([0.0f32; 2], |m, d| [m[0] + d[0] / k, m[1] + d[1] / k]);
    let var = second_differences().map(|d| (d[0] - mean[0]).powi(2) + (d[1] - mean[1]).powi(2)).sum::<f32>()
        / (2.0 * k);
    let sd = var.sqrt();
    if !sd.is_finite() {
        return LIMIT;
    }
    ((sd.ln() - LN_SMOOTH) / LN_SCALE).clamp(0.0, LIMIT)
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::Vec2;

    fn track(positions: impl Fn(usize) -> Vec2, steps: usize) -> Vec<[NodeState; N_NODES]> {
        (0..steps)
            .map(|t| {
                let mut nodes = [NodeState::default(); N_NODES];
                nodes[0] =
                    NodeState { present: true, pos: positions(t), vel: Vec2::new(25.0, 0.0), class: 0 };
                nodes
            })
            .collect()
    }

    #[test]
    fn constant_acceleration_is_smooth_and_noise_is_rough() {
        let dt = 0.2f32;
        let smooth = track(|t| Vec2::new(25.0 * t as f32 * dt + 0.5 * (t as f32 * dt).powi(2), 0.0), 16);
        assert_eq!(history_roughness(&smooth)[0], 0.0);
        // +-0.3 m alternating noise: second differences of +-1.2 m.
        let noisy = track(|t| Vec2::new(5.0 * t as f32, if t % 2 == 0 { 0.3 } else { -0.3 }), 16);
        let r = history_roughness(&noisy)[0];
        assert!(r > 1.0 && r <= LIMIT, "{r}");
        assert_eq!(history_roughness(&noisy)[1], UNKNOWN, "an absent node");
    }

    #[test]
    fn short_or_gappy_histories_are_unknown_and_jumps_are_clamped() {
        let mut h = track(|t| Vec2::new(t as f32, 0.0), 16);
        for (t, step) in h.iter_mut().enumerate() {
            step[0].present = t % 3 != 0;
        }
        assert_eq!(history_roughness(&h)[0], UNKNOWN, "no three consecutive present steps");
        let jumpy = track(|t| Vec2::new(if t % 2 == 0 { 1e6 } else { -1e6 }, 0.0), 16);
        assert_eq!(history_roughness(&jumpy)[0], LIMIT);
    }
}
