//! C ABI; the declarations are in `include/lanecast.h` (hand-written, layouts pinned by
//! `_Static_assert`s there and by `lanecast_sizeof_*` checked at run time).
//!
//! Errors: functions return a null pointer or a negative code; `lanecast_last_error()` then
//! gives a message for the calling thread.

use std::cell::RefCell;
use std::ffi::{c_char, CStr, CString};
use std::time::Duration;

use lanecast_schema::{Prediction, VehicleGroup};

use crate::{Client, ClientConfig, ClientError};

thread_local! {
    static LAST_ERROR: RefCell<CString> = RefCell::new(CString::default());
}

fn set_error(message: &str) {
    let text = CString::new(message.replace('\0', " ")).unwrap_or_default();
    LAST_ERROR.with(|e| *e.borrow_mut() = text);
}

/// Opaque client handle.
#[allow(non_camel_case_types)]
pub struct lanecast_client {
    client: Client,
}

impl std::fmt::Debug for lanecast_client {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        self.client.fmt(f)
    }
}

/// Return codes of `lanecast_predict`.
pub const LANECAST_OK: i32 = 0;
pub const LANECAST_E_ARGUMENT: i32 = -1;
pub const LANECAST_E_NO_DAEMON: i32 = -2;
pub const LANECAST_E_TIMEOUT: i32 = -3;
pub const LANECAST_E_OTHER: i32 = -4;

/// Connects to the daemon serving `service` (NULL for the default). `max_groups` bounds the
/// groups per request (0 for the default, 64). Returns NULL on failure.
///
/// # Safety
/// `service` is NULL or a NUL-terminated string.
#[no_mangle]
pub unsafe extern "C" fn lanecast_connect(service: *const c_char, max_groups: u32) -> *mut lanecast_client {
    let mut config = ClientConfig::new();
    if !service.is_null() {
        // SAFETY: the caller passes a NUL-terminated string.
        match unsafe { CStr::from_ptr(service) }.to_str() {
            Ok(s) => config = config.service(s),
            Err(_) => {
                set_error("service name is not UTF-8");
                return std::ptr::null_mut();
            }
        }
    }
    if max_groups > 0 {
        config = config.max_groups_per_request(max_groups as usize);
    }
    match Client::connect(config) {
        Ok(client) => Box::into_raw(Box::new(lanecast_client { client })),
        Err(e) => {
            set_error(&e.to_string());
            std::ptr::null_mut()
        }
    }
}

/// Sends `n` groups and waits up to `timeout_ns` for their predictions, copied to `out`
/// (room for `n`). Returns `LANECAST_OK` or a negative `LANECAST_E_*` code.
///
/// # Safety
/// `client` comes from `lanecast_connect`; `groups` and `out` point to `n` elements each.
#[no_mangle]
pub unsafe extern "C" fn lanecast_predict(
    client: *mut lanecast_client,
    groups: *const VehicleGroup,
    n: usize,
    out: *mut Prediction,
    timeout_ns: u64,
) -> i32 {
    if client.is_null() || groups.is_null() || out.is_null() || n == 0 {
        set_error("null pointer or zero groups");
        return LANECAST_E_ARGUMENT;
    }
    // SAFETY: the caller guarantees the pointers and lengths.
    let (client, groups) = unsafe { (&mut (*client).client, std::slice::from_raw_parts(groups, n)) };
    match client.predict(groups, Duration::from_nanos(timeout_ns)) {
        Ok(view) => {
            // SAFETY: `out` has room for `n` predictions and the response holds exactly `n`.
            unsafe { std::ptr::copy_nonoverlapping(view.predictions().as_ptr(), out, n) };
            LANECAST_OK
        }
        Err(e) => {
            set_error(&e.to_string());
            match e {
                ClientError::NoDaemon { .. } => LANECAST_E_NO_DAEMON,
                ClientError::Timeout { .. } => LANECAST_E_TIMEOUT,
                ClientError::BadRequest(_) => LANECAST_E_ARGUMENT,
                _ => LANECAST_E_OTHER,
            }
        }
    }
}

/// Disconnects and frees a client (NULL is ignored).
///
/// # Safety
/// `client` comes from `lanecast_connect` and is not used afterwards.
#[no_mangle]
pub unsafe extern "C" fn lanecast_free(client: *mut lanecast_client) {
    if !client.is_null() {
        // SAFETY: allocated by `lanecast_connect` with `Box::into_raw`.
        drop(unsafe { Box::from_raw(client) });
    }
}

/// The last error message of the calling thread (never NULL; valid until the next call).
#[no_mangle]
pub extern "C" fn lanecast_last_error() -> *const c_char {
    LAST_ERROR.with(|e| e.borrow().as_ptr())
}

/// `sizeof(lanecast_vehicle_group)` as Rust sees it.
#[no_mangle]
pub extern "C" fn lanecast_sizeof_vehicle_group() -> usize {
    std::mem::size_of::<VehicleGroup>()
}

/// `sizeof(lanecast_prediction)` as Rust sees it.
#[no_mangle]
pub extern "C" fn lanecast_sizeof_prediction() -> usize {
    std::mem::size_of::<Prediction>()
}

#[cfg(test)]
mod tests {
    use std::mem::{offset_of, size_of};

    use lanecast_schema::{
        Gaussian2, IntentionOverride, ModeTrajectory, Prediction, VehicleGroup, VehicleState,
    };

    /// The numbers pinned by `_Static_assert`s in `include/lanecast.h`.
    #[test]
    fn layouts_match_the_c_header() {
        assert_eq!(size_of::<VehicleState>(), 36);
        assert_eq!(size_of::<IntentionOverride>(), 1208);
        assert_eq!(size_of::<VehicleGroup>(), 11944);
        assert_eq!(offset_of!(VehicleGroup, states), 368);
        assert_eq!(size_of::<Gaussian2>(), 20);
        assert_eq!(size_of::<ModeTrajectory>(), 1008);
        assert_eq!(size_of::<Prediction>(), 11440);
        assert_eq!(offset_of!(Prediction, lateral), 96);
        assert_eq!(offset_of!(Prediction, modes), 2296);
    }

    #[test]
    fn header_compiles_with_the_system_c_compiler() {
        let header = concat!(env!("CARGO_MANIFEST_DIR"), "/include/lanecast.h");
        let out = std::process::Command::new("cc")
            .args(["-std=c11", "-fsyntax-only", "-Wall", "-Werror", "-x", "c", header])
            .output();
        match out {
            Ok(out) => assert!(out.status.success(), "cc: {}", String::from_utf8_lossy(&out.stderr)),
            Err(e) => eprintln!("no system cc ({e}): header check skipped"),
        }
    }
}
