//! C ABI of `lanecast-client`, built as `liblanecast.so` (SONAME `liblanecast.so.0.<minor>`)
//! and `liblanecast.a`. The declarations are in `include/lanecast.h` (hand-written, layouts
//! pinned by static asserts there, by `lanecast_sizeof_*` at run time and by the tests below);
//! `include/lanecast.hpp` wraps them for C++.
//!
//! Errors: functions return a null pointer or a negative `LANECAST_E_*` code;
//! `lanecast_last_error()` gives the full message for the calling thread and
//! `lanecast_strerror(code)` the meaning of a code. A panic never crosses the boundary: it
//! comes back as `LANECAST_E_INTERNAL`.
//!
//! iceoryx2 logs nothing on the host's stderr unless asked for with `IOX2_LOG_LEVEL`
//! (`Warn`, `Info`, ...).

use std::cell::RefCell;
use std::ffi::{c_char, CStr, CString};
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::sync::Once;
use std::time::Duration;

use ::lanecast_client::{read_status, Client, ClientConfig, ClientError, DaemonStatus};
use lanecast_schema::{Prediction, VehicleGroup, DEFAULT_SERVICE};

thread_local! {
    static LAST_ERROR: RefCell<(i32, CString)> = RefCell::new((LANECAST_OK, CString::default()));
}

/// Records the failure for `lanecast_last_error` and returns its code.
fn set_error(code: i32, message: &str) -> i32 {
    let text = CString::new(message.replace('\0', " ")).unwrap_or_default();
    LAST_ERROR.with(|e| *e.borrow_mut() = (code, text));
    code
}

/// iceoryx2's log level: `IOX2_LOG_LEVEL` if set, else fatal only (its warnings, such as
/// running without a config file, are not the host program's business).
fn quiet_iceoryx2() {
    static ONCE: Once = Once::new();
    ONCE.call_once(|| iceoryx2::prelude::set_log_level_from_env_or(iceoryx2::prelude::LogLevel::Fatal));
}

/// Return codes; the header's `LANECAST_E_*` defines and `lanecast_strerror` follow this table.
pub const LANECAST_OK: i32 = 0;
pub const LANECAST_E_ARGUMENT: i32 = -1;
pub const LANECAST_E_NO_DAEMON: i32 = -2;
pub const LANECAST_E_TIMEOUT: i32 = -3;
pub const LANECAST_E_LIMIT: i32 = -4;
pub const LANECAST_E_REJECTED: i32 = -5;
pub const LANECAST_E_TRANSPORT: i32 = -6;
pub const LANECAST_E_INTERNAL: i32 = -7;
pub const LANECAST_E_INTERRUPTED: i32 = -8;

/// (code, name, meaning), NUL-terminated for C.
const CODES: [(i32, &str, &CStr); 9] = [
    (LANECAST_OK, "LANECAST_OK", c"ok"),
    (
        LANECAST_E_ARGUMENT,
        "LANECAST_E_ARGUMENT",
        c"invalid argument (null pointer, no or too many groups, bad service name)",
    ),
    (
        LANECAST_E_NO_DAEMON,
        "LANECAST_E_NO_DAEMON",
        c"no lanecastd serves the service (never started, stopped or died)",
    ),
    (
        LANECAST_E_TIMEOUT,
        "LANECAST_E_TIMEOUT",
        c"lanecastd is there but did not answer in time (overloaded, hung or stopped)",
    ),
    (
        LANECAST_E_LIMIT,
        "LANECAST_E_LIMIT",
        c"a limit of the client or the daemon was reached (see lanecast_last_error for which)",
    ),
    (
        LANECAST_E_REJECTED,
        "LANECAST_E_REJECTED",
        c"lanecastd rejected the whole request (protocol mismatch, too many groups, malformed)",
    ),
    (LANECAST_E_TRANSPORT, "LANECAST_E_TRANSPORT", c"iceoryx2 transport error"),
    (LANECAST_E_INTERNAL, "LANECAST_E_INTERNAL", c"internal error in liblanecast (a bug: please report it)"),
    (
        LANECAST_E_INTERRUPTED,
        "LANECAST_E_INTERRUPTED",
        c"a signal interrupted the wait for the answer (EINTR); the request was dropped",
    ),
];

fn code_of(e: &ClientError) -> i32 {
    match e {
        ClientError::NoDaemon { .. } => LANECAST_E_NO_DAEMON,
        ClientError::Timeout { .. } => LANECAST_E_TIMEOUT,
        ClientError::BadRequest(_) | ClientError::Forked { .. } => LANECAST_E_ARGUMENT,
        ClientError::Limit { .. } => LANECAST_E_LIMIT,
        ClientError::Rejected { .. } => LANECAST_E_REJECTED,
        ClientError::Transport { .. } | ClientError::PermissionDenied { .. } => LANECAST_E_TRANSPORT,
        ClientError::UnknownTicket(_) | ClientError::Mismatch { .. } => LANECAST_E_INTERNAL,
        ClientError::Interrupted => LANECAST_E_INTERRUPTED,
    }
}

fn fail(e: &ClientError) -> i32 {
    set_error(code_of(e), &e.to_string())
}

/// Runs `f`, turning a panic into `on_panic` with a message instead of unwinding into C.
fn guard<T>(on_panic: T, f: impl FnOnce() -> T) -> T {
    catch_unwind(AssertUnwindSafe(f)).unwrap_or_else(|_| {
        set_error(LANECAST_E_INTERNAL, "internal error: liblanecast panicked (a bug: please report it)");
        on_panic
    })
}

/// `service` as UTF-8, NULL meaning the default.
///
/// # Safety
/// `service` is NULL or a NUL-terminated string.
unsafe fn service_name(service: *const c_char) -> Result<String, i32> {
    if service.is_null() {
        return Ok(DEFAULT_SERVICE.to_string());
    }
    // SAFETY: the caller passes a NUL-terminated string.
    match unsafe { CStr::from_ptr(service) }.to_str() {
        Ok(s) => match lanecast_schema::check_base_name(s) {
            Ok(()) => Ok(s.to_string()),
            Err(e) => Err(set_error(LANECAST_E_ARGUMENT, &format!("{e}; NULL means the default"))),
        },
        Err(_) => Err(set_error(LANECAST_E_ARGUMENT, "service name is not UTF-8")),
    }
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

/// Connects to the daemon serving `service` (NULL for the default). `max_groups` bounds the
/// groups per request (0 for the default, 64; at most `lanecast_schema::MAX_QUEUE_GROUPS`, 65535, which no
/// daemon exceeds). Returns NULL on failure.
///
/// # Safety
/// `service` is NULL or a NUL-terminated string.
#[no_mangle]
pub unsafe extern "C" fn lanecast_connect(service: *const c_char, max_groups: u32) -> *mut lanecast_client {
    quiet_iceoryx2();
    guard(std::ptr::null_mut(), || {
        // SAFETY: forwarded from the caller.
        let Ok(service) = (unsafe { service_name(service) }) else { return std::ptr::null_mut() };
        let mut config = ClientConfig::new().service(&service);
        if max_groups > 0 {
            config = config.max_groups_per_request(max_groups as usize);
        }
        match Client::connect(config) {
            Ok(client) => Box::into_raw(Box::new(lanecast_client { client })),
            Err(e) => {
                fail(&e);
                std::ptr::null_mut()
            }
        }
    })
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
        return set_error(LANECAST_E_ARGUMENT, "null pointer or zero groups");
    }
    guard(LANECAST_E_INTERNAL, || {
        // SAFETY: the caller guarantees the pointers and lengths.
        let (client, groups) = unsafe { (&mut (*client).client, std::slice::from_raw_parts(groups, n)) };
        match client.predict(groups, Duration::from_nanos(timeout_ns)) {
            Ok(view) => {
                // SAFETY: `out` has room for `n` predictions and the response holds exactly `n`.
                unsafe { std::ptr::copy_nonoverlapping(view.predictions().as_ptr(), out, n) };
                LANECAST_OK
            }
            Err(e) => fail(&e),
        }
    })
}

/// Disconnects and frees a client (NULL is ignored).
///
/// # Safety
/// `client` comes from `lanecast_connect` and is not used afterwards.
#[no_mangle]
pub unsafe extern "C" fn lanecast_free(client: *mut lanecast_client) {
    if !client.is_null() {
        // SAFETY: allocated by `lanecast_connect` with `Box::into_raw`.
        guard((), || drop(unsafe { Box::from_raw(client) }));
    }
}

/// The readiness probe: waits up to `timeout_ns` for a status record of the daemon serving
/// `service` (NULL for the default) and copies it to `out`. `LANECAST_OK`: ready;
/// `LANECAST_E_NO_DAEMON`: not served; `LANECAST_E_TIMEOUT`: a daemon holds the service but
/// does not answer (hung or stopped).
///
/// # Safety
/// `service` is NULL or a NUL-terminated string; `out` points to a `lanecast_daemon_status` record.
#[no_mangle]
pub unsafe extern "C" fn lanecast_probe(
    service: *const c_char,
    timeout_ns: u64,
    out: *mut DaemonStatus,
) -> i32 {
    quiet_iceoryx2();
    if out.is_null() {
        return set_error(LANECAST_E_ARGUMENT, "null status pointer");
    }
    guard(LANECAST_E_INTERNAL, || {
        // SAFETY: forwarded from the caller.
        let service = match unsafe { service_name(service) } {
            Ok(s) => s,
            Err(code) => return code,
        };
        match read_status(&service, Duration::from_nanos(timeout_ns)) {
            Ok(status) => {
                // SAFETY: the caller passes room for one status record.
                unsafe { out.write(status) };
                LANECAST_OK
            }
            Err(e) => fail(&e),
        }
    })
}

/// The last error message of the calling thread (never NULL; valid until the next call).
#[no_mangle]
pub extern "C" fn lanecast_last_error() -> *const c_char {
    LAST_ERROR.with(|e| e.borrow().1.as_ptr())
}

/// The `LANECAST_E_*` code of the calling thread's last failure (`LANECAST_OK` if none), for
/// the calls that return a pointer.
#[no_mangle]
pub extern "C" fn lanecast_last_error_code() -> i32 {
    LAST_ERROR.with(|e| e.borrow().0)
}

/// What a `LANECAST_*` return code means (never NULL; a static string).
#[no_mangle]
pub extern "C" fn lanecast_strerror(code: i32) -> *const c_char {
    CODES
        .iter()
        .find(|(c, _, _)| *c == code)
        .map_or(c"unknown lanecast return code".as_ptr(), |(_, _, text)| text.as_ptr())
}

/// Writes why a prediction is not `LANECAST_STATUS_OK` ("ok" when it is; for
/// `LANECAST_STATUS_INVALID` the validation error with its step and node) into `buf`
/// (`len` bytes, always NUL-terminated when `len > 0`). Returns the message length without
/// the NUL, as `snprintf` does, so a return value `>= len` means it was cut.
///
/// # Safety
/// `p` points to a prediction; `buf` is NULL with `len == 0` or has room for `len` bytes.
#[no_mangle]
pub unsafe extern "C" fn lanecast_prediction_error(
    p: *const Prediction,
    buf: *mut c_char,
    len: usize,
) -> usize {
    if p.is_null() {
        if !buf.is_null() && len > 0 {
            // SAFETY: `buf` has room for `len >= 1` bytes.
            unsafe { buf.write(0) };
        }
        set_error(LANECAST_E_ARGUMENT, "prediction is NULL");
        return 0;
    }
    guard(0, || {
        // SAFETY: the caller passes a valid prediction.
        let text = ::lanecast_client::status_text(unsafe { &*p });
        if !buf.is_null() && len > 0 {
            let n = text.len().min(len - 1);
            // SAFETY: `buf` has room for `len >= n + 1` bytes.
            unsafe {
                std::ptr::copy_nonoverlapping(text.as_ptr().cast::<c_char>(), buf, n);
                buf.add(n).write(0);
            }
        }
        text.len()
    })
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

/// `sizeof(lanecast_daemon_status)` as Rust sees it.
#[no_mangle]
pub extern "C" fn lanecast_sizeof_daemon_status() -> usize {
    std::mem::size_of::<DaemonStatus>()
}

#[cfg(test)]
mod tests;
