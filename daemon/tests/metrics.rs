//! The Prometheus exporter of a real `lanecastd` (`--metrics-addr`), scraped over TCP.
#![allow(clippy::unwrap_used)]

mod common;

use std::io::{Read, Write};
use std::net::{TcpListener, TcpStream};
use std::time::{Duration, Instant};

use common::{predict_eventually, sample_group, unique_service, Daemon};

/// One HTTP/1.0 GET; the whole response (head and body).
fn get(port: u16, path: &str) -> String {
    let mut stream = TcpStream::connect(("127.0.0.1", port)).unwrap();
    stream.set_read_timeout(Some(Duration::from_secs(10))).unwrap();
    write!(stream, "GET {path} HTTP/1.0\r\nHost: localhost\r\n\r\n").unwrap();
    let mut text = String::new();
    stream.read_to_string(&mut text).unwrap();
    text
}

/// The value of the sample line `name` (with its labels) in a scrape.
fn sample(scrape: &str, name: &str) -> Option<f64> {
    scrape.lines().find_map(|l| l.strip_prefix(name)?.strip_prefix(' ')?.parse().ok())
}

#[test]
fn metrics_are_scraped_in_prometheus_text_format() {
    let port = TcpListener::bind("127.0.0.1:0").unwrap().local_addr().unwrap().port();
    let addr = format!("127.0.0.1:{port}");
    let daemon = Daemon::spawn(&unique_service("metrics"), &["--metrics-addr", &addr]);
    let mut client = daemon.client();
    let (requests, groups_per_request) = (20, 3);
    for r in 0..requests {
        let groups: Vec<_> = (0..groups_per_request).map(|i| sample_group(r, 1, i)).collect();
        predict_eventually(&mut client, &groups);
    }
    let want = (requests * groups_per_request) as f64;
    let start = Instant::now();
    let scrape = loop {
        let scrape = get(port, "/metrics");
        if sample(&scrape, "lanecast_groups_total{status=\"ok\"}") == Some(want) {
            break scrape;
        }
        assert!(start.elapsed() < Duration::from_secs(30), "the counters never reached {want}:\n{scrape}");
        std::thread::sleep(Duration::from_millis(100));
    };
    assert!(scrape.starts_with("HTTP/1.0 200") || scrape.starts_with("HTTP/1.1 200"), "{scrape}");
    assert!(scrape.contains("text/plain; version=0.0.4"), "{scrape}");
    assert!(scrape.contains("# TYPE lanecast_request_latency_seconds histogram"), "{scrape}");
    assert_eq!(sample(&scrape, "lanecast_requests_total"), Some(requests as f64));
    assert_eq!(sample(&scrape, "lanecast_groups_total{status=\"invalid\"}"), Some(0.0));
    assert_eq!(sample(&scrape, "lanecast_connected_clients"), Some(1.0));
    // 20 small requests one after another are no overload.
    assert_eq!(sample(&scrape, "lanecast_overloaded"), Some(0.0));
    assert_eq!(sample(&scrape, "lanecast_overload_episodes_total"), Some(0.0));
    assert!(sample(&scrape, "lanecast_offered_load").is_some_and(|l| (0.0..1.0).contains(&l)), "{scrape}");
    let count = sample(&scrape, "lanecast_request_latency_seconds_count").unwrap();
    assert_eq!(count, requests as f64, "one latency sample per request");
    assert_eq!(sample(&scrape, "lanecast_request_latency_seconds_bucket{le=\"+Inf\"}"), Some(count));
    assert!(sample(&scrape, "lanecast_request_latency_seconds_sum").unwrap() > 0.0);
    let batches = sample(&scrape, "lanecast_batches_total").unwrap();
    assert!(batches >= 1.0 && sample(&scrape, "lanecast_batch_compute_seconds_count") == Some(batches));
    assert!(scrape.contains("lanecast_model_info{model_version=\""), "{scrape}");
    assert!(get(port, "/other").starts_with("HTTP/1.0 404") || get(port, "/other").contains(" 404 "));
}

/// An address already taken stops start-up with a message that names it.
#[test]
fn a_taken_metrics_address_stops_startup() {
    let taken = TcpListener::bind("127.0.0.1:0").unwrap();
    let addr = taken.local_addr().unwrap().to_string();
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_lanecastd"))
        .args(["--service", &unique_service("metrics-taken"), "--metrics-addr", &addr])
        .output()
        .unwrap();
    assert!(!out.status.success());
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(stderr.contains(&format!("--metrics-addr {addr}")), "stderr: {stderr}");
}

/// Descriptors the process `pid` holds.
fn fds(pid: u32) -> usize {
    std::fs::read_dir(format!("/proc/{pid}/fd")).map_or(0, |d| d.count())
}

/// Scrapers that stall, flood or never read cost the daemon nothing: with tiny_http, idle
/// connections each held a thread and a descriptor forever, a huge request line grew its memory,
/// and a connection that never read its answers blocked every other scrape and the shutdown.
#[test]
fn abusive_scrapers_cost_the_daemon_nothing() {
    let port = TcpListener::bind("127.0.0.1:0").unwrap().local_addr().unwrap().port();
    let mut daemon =
        Daemon::spawn(&unique_service("metrics-abuse"), &["--metrics-addr", &format!("127.0.0.1:{port}")]);
    let pid = daemon.child.id();
    let before = fds(pid);
    let connect = || TcpStream::connect(("127.0.0.1", port)).unwrap();
    let idle: Vec<TcpStream> = (0..60)
        .map(|_| {
            let mut s = connect();
            s.write_all(b"GET /metrics HTTP/1.1\r\n").unwrap(); // and never the blank line
            s
        })
        .collect();
    let mut never_reads = connect();
    for _ in 0..2000 {
        if never_reads.write_all(b"GET /metrics HTTP/1.1\r\nHost: x\r\n\r\n").is_err() {
            break;
        }
    }
    let mut huge = connect();
    huge.set_write_timeout(Some(Duration::from_secs(5))).unwrap();
    let line = vec![b'a'; 1 << 20];
    let refused = huge.write_all(b"GET /").and_then(|()| huge.write_all(&line));
    let mut answer = String::new();
    let _ = huge.read_to_string(&mut answer);
    assert!(refused.is_err() || answer.starts_with("HTTP/1.1 431"), "a 1 MiB request line: {answer:.80}");

    assert!(get(port, "/metrics").starts_with("HTTP/1.1 200"), "a scrape among the abusers");
    let mut half_closed = connect();
    half_closed.write_all(b"GET /metrics HTTP/1.0\r\n\r\n").unwrap();
    half_closed.shutdown(std::net::Shutdown::Write).unwrap();
    let mut answer = String::new();
    half_closed.read_to_string(&mut answer).unwrap();
    assert!(answer.starts_with("HTTP/1.1 200"), "a request sent with the write side closed: {answer:.80}");
    for (request, status) in
        [("POST /metrics HTTP/1.1", "405"), ("HEAD /metrics HTTP/1.1", "200"), ("hello", "400")]
    {
        let mut s = connect();
        write!(s, "{request}\r\n\r\n").unwrap();
        let mut answer = String::new();
        s.read_to_string(&mut answer).unwrap();
        assert!(answer.starts_with(&format!("HTTP/1.1 {status}")), "{request}: {answer:.80}");
        assert!(
            request.starts_with("GET") || !answer.contains("lanecast_requests_total"),
            "{request}: a body"
        );
    }
    assert!(fds(pid) <= before + 33, "{} descriptors, {before} before", fds(pid));
    let mut client = daemon.client();
    predict_eventually(&mut client, &[sample_group(1, 1, 0)]);

    // SIGTERM with every abuser still connected: the daemon ends anyway.
    let _ = std::process::Command::new("kill").args(["-TERM", &pid.to_string()]).status();
    let start = Instant::now();
    while daemon.child.try_wait().unwrap().is_none() {
        assert!(start.elapsed() < Duration::from_secs(20), "lanecastd did not end after SIGTERM");
        std::thread::sleep(Duration::from_millis(50));
    }
    drop((idle, never_reads, huge));
}
