//! The header against the Rust side: layouts, the error table, and that the headers compile
//! as every C and C++ standard they promise.

use std::mem::{offset_of, size_of};
use std::path::Path;
use std::process::Command;

use ::lanecast_client::DaemonStatus;
use lanecast_schema::{Gaussian2, IntentionOverride, ModeTrajectory, Prediction, VehicleGroup, VehicleState};

use super::CODES;

const INCLUDE: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/include");

/// The numbers pinned by the static asserts in `include/lanecast.h`.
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
    assert_eq!(size_of::<DaemonStatus>(), 496);
    assert_eq!(offset_of!(DaemonStatus, groups_by_status), 56);
    assert_eq!(offset_of!(DaemonStatus, latency_p50_ns), 152);
    assert_eq!(offset_of!(DaemonStatus, max_batch), 192);
    assert_eq!(offset_of!(DaemonStatus, last_reload_error), 224);
    assert_eq!(offset_of!(DaemonStatus, overload_episodes), 480);
}

/// Every code of the Rust table is defined in the header with the same value, and
/// `lanecast_strerror` knows it.
#[test]
fn header_error_table_matches_the_library() {
    let header = std::fs::read_to_string(Path::new(INCLUDE).join("lanecast.h")).expect("header");
    for (code, name, text) in CODES {
        let define = if code == 0 { format!("#define {name} 0") } else { format!("#define {name} ({code})") };
        assert!(header.contains(&define), "lanecast.h lacks `{define}`");
        // SAFETY: lanecast_strerror returns a static NUL-terminated string.
        let got = unsafe { std::ffi::CStr::from_ptr(super::lanecast_strerror(code)) };
        assert_eq!(got, text);
    }
    assert_eq!(header.matches("#define LANECAST_E_").count(), CODES.len() - 1, "a code the library lacks");
}

fn compile(compiler: &str, args: &[&str], source: &str) -> Result<(), String> {
    let out = Command::new(compiler)
        .args(["-fsyntax-only", "-Wall", "-Wextra", "-Werror", "-pedantic-errors", "-I", INCLUDE])
        .args(args)
        .arg(source)
        .output()
        .map_err(|e| format!("{compiler}: {e}"))?;
    match out.status.success() {
        true => Ok(()),
        false => Err(format!("{compiler} {args:?}: {}", String::from_utf8_lossy(&out.stderr))),
    }
}

#[test]
fn headers_compile_as_c99_c11_and_cxx11_to_cxx23() {
    let c_only = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/predict.c");
    let cxx = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/predict.cpp");
    for std in ["-std=c99", "-std=c11", "-std=c17"] {
        compile("cc", &[std], c_only).unwrap_or_else(|e| panic!("{e}"));
    }
    for std in ["-std=c++11", "-std=c++14", "-std=c++17", "-std=c++20", "-std=c++23"] {
        // lanecast.h as C++ on its own, then the wrapper through the test program.
        compile("c++", &[std, "-x", "c++"], &format!("{INCLUDE}/lanecast.h"))
            .unwrap_or_else(|e| panic!("{e}"));
        compile("c++", &[std], cxx).unwrap_or_else(|e| panic!("{e}"));
    }
}
