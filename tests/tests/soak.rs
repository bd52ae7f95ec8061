//! Soak: open-loop clients against a real daemon process (the load of `lanecast soak`).
//!
//! Short (always): 4 clients x 10 Hz x 4 groups for 20 s. Long (`LANECAST_LONG=1`): the target
//! load, 4 clients x 10 Hz x 32 groups for 60 min; `LANECAST_SOAK_SECS`, `LANECAST_SOAK_GROUPS`
//! override either. Asserts: every request answered with its own groups (none lost, none
//! crossed, no non-finite `ok`), the daemon's shared-memory files and fds back to their start
//! counts once the clients left, its RSS within the 64 MB budget and, after the warm-up rounds,
//! growing by less than 1 MB.
#![allow(clippy::unwrap_used)]

use std::time::Duration;

use lanecast_load::{LoadConfig, Row};
use lanecast_system_tests::{daemon_exe, scale, unique_service, Daemon};

#[test]
fn open_loop_clients_lose_nothing() {
    let daemon = Daemon::spawn(daemon_exe!(), &unique_service("soak"), &[]);
    let before = daemon.sample();
    let files_before = lanecast_load::probe::shm_files(daemon.pid());
    let secs = scale("LANECAST_SOAK_SECS", 20, 3600);
    let config = LoadConfig {
        client: daemon.client_config(),
        clients: 4,
        rate_hz: 10.0,
        groups: scale("LANECAST_SOAK_GROUPS", 4, 32) as usize,
        duration: Duration::from_secs(secs),
        interval: Duration::from_secs(if secs > 300 { 60 } else { 5 }),
        // Lost means not answered within 5 s: on a shared CI machine a second is no proof of loss.
        timeout: Duration::from_secs(if secs > 300 { 1 } else { 5 }),
        ..LoadConfig::default()
    };
    println!("{}", Row::HEADER);
    let report = lanecast_load::run(&config, Some(daemon.pid()), |row| println!("{}", row.line()));
    println!("{}", report.total.line());
    assert_eq!(report.total.failed.crossed, 0, "answers crossed between requests or clients");
    assert!(
        report.nothing_lost(),
        "{} of {} requests lost: {:?}, the first: {:?}",
        report.lost,
        report.total.sent,
        report.total.failed,
        report.first_failure
    );
    let after = daemon.sample_until(|s| s.shm_files <= before.shm_files && s.fds <= before.fds);
    println!("daemon before {before:?}, after {after:?}, peak RSS {:?} kB", report.peak_rss_kb);
    assert!(
        after.shm_files <= before.shm_files,
        "shm files {} -> {}: {:#?}",
        before.shm_files,
        after.shm_files,
        lanecast_load::probe::shm_files(daemon.pid()).difference(&files_before).collect::<Vec<_>>()
    );
    assert!(after.fds <= before.fds, "fds {} -> {}", before.fds, after.fds);
    assert!(report.peak_rss_kb.unwrap() <= 64 * 1024, "peak RSS {:?} kB", report.peak_rss_kb);
    // After the warm-up rounds (every client's whole window at once) the daemon has touched the
    // memory its deepest queue needs; what it gains after that is growth.
    let drift = report.rss_drift_after_warmup_kb.unwrap();
    assert!(drift < 1024, "RSS grew {drift} kB after the warm-up");
}
