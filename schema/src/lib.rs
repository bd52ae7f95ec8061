//! Wire types shared by `lanecastd` and its clients, and the [`protocol`] they speak.
//!
//! Every type here is `#[repr(C)]`, fixed-size and free of pointers so that it can live in
//! iceoryx2 shared memory and be read from C and C++ with the same layout (see the layout
//! test). Nothing here depends on candle: an onboard stack links this crate through the
//! client only.

mod group;
mod prediction;
pub mod protocol;
mod service;
mod validate;

pub use group::{
    IntentionOverride, RequestHeader, VehicleGroup, VehicleState, STATE_HAS_ACCELERATION, STATE_PRESENT,
};
pub use lanecast_vocab::{slot, VehicleClass, N_LATERAL, N_LONGITUDINAL, N_MODES, N_NODES, N_SLOTS};
pub use prediction::{Gaussian2, ModeTrajectory, Prediction, ResponseHeader, ResponseStatus, Status, Timing};
pub use service::{
    check_base_name, reload_service_name, request_service_name, status_service_name, wake_service_name,
    ServiceNameError, DEFAULT_SERVICE,
};
pub use validate::{ModelLimits, ValidationError};

/// Bumped whenever a wire type changes layout or meaning.
pub const PROTOCOL_VERSION: u32 = 4;
/// History steps a group can carry (3 s at 10 Hz plus the current step fits).
pub const T_MAX: usize = 32;
/// Future steps a prediction can carry (5 s at 10 Hz fits).
pub const F_MAX: usize = 50;
/// Most groups a daemon holds at once (its queue is indexed by u16), so also the most one
/// request can carry.
pub const MAX_QUEUE_GROUPS: usize = u16::MAX as usize;
/// Plausibility limits of [`VehicleGroup::validate`].
pub const MAX_DISTANCE_M: f32 = 1000.0;
pub const MAX_SPEED_MPS: f32 = 100.0;

// C and C++ mirror these layouts (client/include/lanecast.h): changing a size is a
// protocol change. The field offsets are pinned in tests/layout.rs.
const _: () = {
    use core::mem::size_of;
    assert!(size_of::<VehicleState>() == 36);
    assert!(size_of::<IntentionOverride>() == 1208);
    assert!(size_of::<VehicleGroup>() == 11944);
    assert!(size_of::<Gaussian2>() == 20);
    assert!(size_of::<ModeTrajectory>() == 1008);
    assert!(size_of::<Timing>() == 32);
    assert!(size_of::<Prediction>() == 11440);
};
