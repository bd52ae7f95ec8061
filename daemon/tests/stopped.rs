//! A stopped daemon (SIGSTOP): the client's shortest waits still return. iceoryx2 turns a wait
//! under a microsecond into a zero `SO_RCVTIMEO`, which the kernel reads as no timeout at all:
//! `lanecast soak`, behind schedule, called `wait_any(0)` and hung for the whole stop, counting
//! no request as lost.
#![allow(clippy::unwrap_used)]

mod common;

use std::process::Command;
use std::time::Duration;

use common::{sample_group, unique_service, Daemon};
use lanecast_client::{Client, ClientError};

fn signal(daemon: &Daemon, which: &str) {
    assert!(Command::new("kill").args([which, &daemon.child.id().to_string()]).status().unwrap().success());
}

#[test]
fn the_shortest_waits_return_while_the_daemon_is_stopped() {
    let daemon = Daemon::spawn(&unique_service("stopped"), &[]);
    let config = daemon.client_config();
    signal(&daemon, "-STOP");
    let (tx, rx) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        let mut client = Client::connect(config).unwrap();
        let ticket = client.submit(&[sample_group(1, 1, 0)]).unwrap();
        for _ in 0..100 {
            client.wait_any(Duration::ZERO).unwrap();
        }
        let waited = client.wait(ticket, Duration::from_nanos(500));
        let _ = tx.send(matches!(waited, Err(ClientError::Timeout { .. })));
    });
    let answered = rx.recv_timeout(Duration::from_secs(30));
    signal(&daemon, "-CONT");
    assert_eq!(answered, Ok(true), "a zero or sub-microsecond wait blocked on a stopped daemon");
}
