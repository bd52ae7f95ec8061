//! Overload.
//!
//! - Two processes flood the daemon with 64-group requests while a well-behaved client sends one
//!   group at 10 Hz. Every group is answered `ok`, `overloaded` or `deadline_exceeded`; the
//!   well-behaved client, under its fair share, is never refused; the daemon's memory stays
//!   within its 64 MB budget; requests with a short budget are shed, not answered late.
//! - Four equal open-loop clients offer several times what the engine computes (32-group
//!   requests at 80 Hz each, more than the engine's cost per group allows). Requests are served
//!   whole, one after another: almost every answer is all `ok` or all refused, very few are
//!   computed in part and then shed (what round robin in small slices did to every request).
//!
//! Latencies are printed beside the unloaded ones of the same run (not asserted: the machine is
//! shared). Short: 10 s of flood. Long (`LANECAST_LONG=1`): 5 min (`LANECAST_FLOOD_SECS`).
#![allow(clippy::unwrap_used)]

use std::time::{Duration, Instant};

use lanecast_client::{Client, ClientConfig};
use lanecast_load::{LoadConfig, Row};
use lanecast_schema::Status;
use lanecast_system_tests::{
    client_exe, daemon_exe, highway_group, scale, unique_service, ChildClient, Daemon,
};

const TIMEOUT: Duration = Duration::from_secs(30);

/// `n` requests of one group at 10 Hz; returns the round trips and the statuses seen.
fn light_client(client: &mut Client, n: u64) -> (Vec<Duration>, [u64; 6]) {
    let mut times = Vec::new();
    let mut statuses = [0u64; 6];
    let mut next = Instant::now();
    for i in 0..n {
        std::thread::sleep(next.saturating_duration_since(Instant::now()));
        next += Duration::from_millis(100);
        let start = Instant::now();
        let view = client.predict(&[highway_group(i, 77, i)], TIMEOUT).unwrap();
        times.push(start.elapsed());
        let p = &view[0];
        assert_eq!((p.stream_id, p.sequence), (77, i));
        statuses[p.status().unwrap() as usize] += 1;
    }
    (times, statuses)
}

fn percentiles(mut v: Vec<Duration>) -> String {
    v.sort();
    let at = |q: f64| v[((v.len() - 1) as f64 * q).round() as usize].as_secs_f64() * 1e3;
    format!("p50 {:.1} ms, p99 {:.1} ms, max {:.1} ms", at(0.5), at(0.99), at(1.0))
}

#[test]
fn a_flood_is_shed_fairly_within_bounded_memory() {
    let daemon = Daemon::spawn(daemon_exe!(), &unique_service("flood"), &[]);
    let mut light = daemon.client();
    let (unloaded, _) = light_client(&mut light, 20);
    let secs = scale("LANECAST_FLOOD_SECS", 10, 300);
    let floods: Vec<_> =
        (0..2).map(|_| ChildClient::spawn(client_exe!(), "flood", &daemon.service, &["64"])).collect();
    let mut peak = lanecast_load::probe::Sample::default();
    let (loaded, statuses) = std::thread::scope(|s| {
        let sampler = s.spawn(|| {
            let start = Instant::now();
            let mut peak = lanecast_load::probe::Sample::default();
            while start.elapsed() < Duration::from_secs(secs) {
                let s = daemon.sample();
                if s.rss_kb > peak.rss_kb {
                    peak = s;
                }
                std::thread::sleep(Duration::from_millis(200));
            }
            peak
        });
        let result = light_client(&mut light, secs * 10);
        peak = sampler.join().unwrap();
        result
    });
    // A request with a 1 ms budget in the middle of the flood: shed, not computed late.
    let mut hurried =
        Client::connect(ClientConfig::new().service(&daemon.service).budget(Duration::from_millis(1)))
            .unwrap();
    let shed = hurried.predict(&[highway_group(1, 78, 1)], TIMEOUT).unwrap();
    let status = daemon.sample();
    drop(floods);
    let record = lanecast_client::read_status(&daemon.service, TIMEOUT).unwrap();
    println!("light client unloaded: {}; under the flood: {}", percentiles(unloaded), percentiles(loaded));
    println!(
        "light client statuses under the flood {statuses:?}; daemon groups by status {:?}",
        record.groups_by_status
    );
    println!("daemon at its peak RSS {peak:?}; after the flood {status:?}");
    assert_eq!(
        statuses[Status::Overloaded as usize],
        0,
        "the light client is under its share: never refused"
    );
    assert_eq!(statuses[Status::Internal as usize] + statuses[Status::Invalid as usize], 0);
    assert!(
        matches!(shed[0].status(), Some(Status::DeadlineExceeded | Status::Ok)),
        "a 1 ms budget: {:?}",
        shed[0].status()
    );
    let g = record.groups_by_status;
    assert_eq!(
        g[Status::Invalid as usize] + g[Status::ModelNotReady as usize] + g[Status::Internal as usize],
        0,
        "{g:?}"
    );
    assert!(
        g[Status::Overloaded as usize] + g[Status::DeadlineExceeded as usize] > 0,
        "the flood was shed: {g:?}"
    );
    assert!(peak.rss_kb <= 64 * 1024, "peak RSS {peak:?}");
}

#[test]
fn equal_clients_beyond_capacity_get_whole_answers() {
    let daemon = Daemon::spawn(daemon_exe!(), &unique_service("equal"), &[]);
    let secs = scale("LANECAST_FLOOD_SECS", 10, 300);
    let load = |rate_hz: f64, secs: u64| LoadConfig {
        client: daemon.client_config(),
        clients: 4,
        rate_hz,
        groups: 32,
        duration: Duration::from_secs(secs),
        interval: Duration::from_secs(secs.min(60)),
        timeout: Duration::from_secs(5),
        warmup_rounds: 0,
        ..LoadConfig::default()
    };
    let unloaded = lanecast_load::run(&load(2.0, 5), Some(daemon.pid()), |_| {});
    let flood = lanecast_load::run(&load(80.0, secs), Some(daemon.pid()), |_| {});
    let record = lanecast_client::read_status(&daemon.service, TIMEOUT).unwrap();
    println!("{}", Row::HEADER);
    println!("unloaded {}\nflood    {}", unloaded.total.line(), flood.total.line());
    let (t, u) = (&flood.total, &unloaded.total);
    println!(
        "daemon: {} overload episode(s), offered load at the end {:.2}",
        record.overload_episodes,
        f64::from(record.offered_load_permille) / 1e3
    );
    println!(
        "requests with every group ok: unloaded {} (p99 {:.1} ms), under the flood {} (p99 {:.1} ms); \
         {} computed in part; peak RSS {:?} kB",
        u.accepted,
        u.accepted_latency.p99_ms,
        t.accepted,
        t.accepted_latency.p99_ms,
        t.partial,
        flood.peak_rss_kb
    );
    assert_eq!(t.failed.crossed, 0, "answers crossed between requests or clients");
    let g = t.groups_by_status;
    assert_eq!(
        g[Status::Invalid as usize] + g[Status::ModelNotReady as usize] + g[Status::Internal as usize],
        0
    );
    assert!(
        g[Status::Overloaded as usize] + g[Status::DeadlineExceeded as usize] > 0,
        "not overloaded: {g:?}"
    );
    assert!(t.accepted > 0, "nothing got through: {g:?}");
    assert!(record.overload_episodes >= 1, "the daemon never saw the flood as overload: {record:?}");
    assert!(
        t.partial * 10 <= t.answered,
        "{} of {} answers computed in part, then shed",
        t.partial,
        t.answered
    );
    assert!(flood.peak_rss_kb.unwrap() <= 64 * 1024, "peak RSS {:?} kB", flood.peak_rss_kb);
}
