//! Client processes for the system suites: `lanecast-test-client MODE SERVICE [N]`. Prints `ready`
//! once (and nothing after), then runs until killed or, in `idle` mode, until stdin closes.
//!
//! - `hammer`: 16-group requests, three in flight at all times (a kill lands mid-request).
//! - `flood [N]`: N-group requests (default 64) as fast as answers come, four in flight.
//! - `never-read`: fills its in-flight slots and never reads an answer.
//! - `idle [N]`: N connections (N iceoryx2 nodes) that send one request each, then wait;
//!   all leave at once when stdin closes.
//! - `connect`: one connection attempt; prints `connected` or `error: ...` (no `ready`), exits
//!   0 or 1.
//! - `status`: one read of the status record, as the probe does; prints `status of pid N` or
//!   `error: ...`, exits 0 or 1.

use std::io::Read;
use std::time::Duration;

use lanecast_client::{Client, ClientConfig, Ticket};
use lanecast_load::groups::highway_group;

const TIMEOUT: Duration = Duration::from_secs(30);

fn connect(service: &str, groups: usize, in_flight: usize) -> Client {
    let config = ClientConfig::new().service(service).max_groups_per_request(groups).max_in_flight(in_flight);
    loop {
        match Client::connect(config.clone()) {
            Ok(c) => return c,
            Err(e) => {
                eprintln!("lanecast-test-client: {e}");
                std::thread::sleep(Duration::from_millis(50));
            }
        }
    }
}

fn ready() {
    println!("ready");
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let (Some(mode), Some(service)) = (args.get(1), args.get(2)) else {
        eprintln!("usage: lanecast-test-client hammer|flood|never-read|idle|connect SERVICE [N]");
        std::process::exit(2);
    };
    let n: usize = args.get(3).and_then(|v| v.parse().ok()).unwrap_or(64);
    let stream = u64::from(std::process::id());
    match mode.as_str() {
        "hammer" => keep_busy(service, 16, 3, stream),
        "flood" => keep_busy(service, n, 4, stream),
        "never-read" => {
            let mut client = connect(service, 8, 4);
            let groups: Vec<_> = (0..8).map(|i| highway_group(i, stream, i)).collect();
            let tickets: Vec<Ticket> = (0..4).filter_map(|_| client.submit(&groups).ok()).collect();
            ready();
            loop {
                std::thread::sleep(Duration::from_secs(3600));
                let _ = &tickets;
            }
        }
        "idle" => {
            let mut clients: Vec<Client> = (0..n).map(|_| connect(service, 1, 1)).collect();
            for (i, c) in clients.iter_mut().enumerate() {
                let _ = c.predict(&[highway_group(i as u64, stream, 0)], TIMEOUT);
            }
            ready();
            let _ = std::io::stdin().read_to_end(&mut Vec::new());
            drop(clients);
        }
        "connect" => match Client::connect(ClientConfig::new().service(service)) {
            Ok(_) => println!("connected"),
            Err(e) => {
                println!("error: {e}");
                std::process::exit(1);
            }
        },
        "status" => match lanecast_client::read_status(service, TIMEOUT) {
            Ok(s) => println!("status of pid {}", s.pid),
            Err(e) => {
                println!("error: {e}");
                std::process::exit(1);
            }
        },
        other => {
            eprintln!("lanecast-test-client: unknown mode {other}");
            std::process::exit(2);
        }
    }
}

/// `in_flight` requests of `n` groups always in flight; waits for the oldest, sends the next.
fn keep_busy(service: &str, n: usize, in_flight: usize, stream: u64) -> ! {
    let mut client = connect(service, n, in_flight);
    let groups: Vec<_> = (0..n as u64).map(|i| highway_group(i, stream, i)).collect();
    let _ = client.predict(&groups, TIMEOUT);
    ready();
    let mut tickets = std::collections::VecDeque::new();
    loop {
        while tickets.len() < in_flight {
            match client.submit(&groups) {
                Ok(t) => tickets.push_back(t),
                Err(_) => break,
            }
        }
        match tickets.pop_front() {
            Some(t) => {
                let _ = client.wait(t, TIMEOUT);
            }
            None => std::thread::sleep(Duration::from_millis(10)),
        }
    }
}
