//! `lanecast eval`: the model and the constant-velocity baseline on the same samples.

use lanecast_data::samples::feature;
use lanecast_data::Sample;
use lanecast_model::{Gimtp, ModelError};

use crate::convert::{to_input, to_truth};
use crate::metrics::{EvalReport, Evaluator};

/// Predicts every sample in batches of `batch_size` and scores it.
pub fn evaluate(model: &Gimtp, samples: &[Sample], batch_size: usize) -> Result<EvalReport, ModelError> {
    let cfg = model.config();
    let mut evaluator = Evaluator::new(cfg.f_fut, cfg.dt);
    for chunk in samples.chunks(batch_size.max(1)) {
        let inputs: Vec<_> = chunk.iter().map(to_input).collect();
        for (sample, pred) in chunk.iter().zip(model.predict(&inputs)?) {
            evaluator.add(&pred, &to_truth(sample), target_velocity(sample));
        }
    }
    Ok(evaluator.report())
}

/// The target's velocity at the current step, the constant-velocity baseline's only input.
pub fn target_velocity(sample: &Sample) -> [f32; 2] {
    sample.history.last().map_or([0.0; 2], |s| [s[0][feature::VX], s[0][feature::VY]])
}
