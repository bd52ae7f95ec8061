//! Work kept off the serving path (the housekeeping thread: status record, dead-node cleanup,
//! the systemd watchdog) and rate-limited warnings.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use iceoryx2::node::NodeBuilder;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::prelude::*;
use lanecast_schema::protocol::{DaemonStatus, Ipc};
use lanecast_schema::status_service_name;
use tracing::{info, warn};

use crate::stats::StatusHandle;

const CLEANUP_PERIOD: Duration = Duration::from_secs(1);
/// Status record period (the status service promises at least once a second).
const STATUS_PERIOD: Duration = Duration::from_millis(500);
/// A serving thread that has not handed over a record for this long is hung or gone: the record
/// is then no longer published, so probes report the daemon as not answering.
const SERVING_STALE: Duration = Duration::from_secs(3);
/// Status readers (`lanecast stats`) the status service admits at once.
const MAX_STATUS_READERS: usize = 16;

/// A thread with a node of its own for what the serving thread must not do (it would allocate
/// or scan directories): publish the status record from the [`StatusHandle`] twice a second, and
/// remove the resources of dead iceoryx2 nodes (clients killed with -9) once a second. Stops,
/// after a last status record, when dropped.
#[derive(Debug)]
pub struct Housekeeping {
    stop: Arc<AtomicBool>,
    thread: Option<std::thread::JoinHandle<()>>,
}

struct Keeper {
    // Port before service before node (drop order).
    publisher: Publisher<Ipc, DaemonStatus, ()>,
    _status: iceoryx2::service::port_factory::publish_subscribe::PortFactory<Ipc, DaemonStatus, ()>,
    node: Node<Ipc>,
}

impl Keeper {
    fn new(config: &iceoryx2::config::Config, base: &str) -> anyhow::Result<Self> {
        let node = NodeBuilder::new()
            .config(config)
            .signal_handling_mode(SignalHandlingMode::Disabled)
            .create::<Ipc>()
            .map_err(|e| anyhow::anyhow!("creating the housekeeping node: {e:?}"))?;
        let name = status_service_name(base);
        let status = node
            .service_builder(
                &ServiceName::new(&name).map_err(|e| anyhow::anyhow!("service name '{name}': {e:?}"))?,
            )
            .publish_subscribe::<DaemonStatus>()
            .history_size(1)
            .subscriber_max_buffer_size(1)
            .max_publishers(1)
            .max_subscribers(MAX_STATUS_READERS)
            .max_nodes(MAX_STATUS_READERS + 2)
            .open_or_create()
            .map_err(|e| anyhow::anyhow!("status service: {e:?}"))?;
        let publisher =
            status.publisher_builder().create().map_err(|e| anyhow::anyhow!("status publisher: {e:?}"))?;
        Ok(Self { publisher, _status: status, node })
    }

    fn publish(
        &self,
        status: &StatusHandle,
        started: Instant,
        serving: &mut Serving,
        warning: &mut RateLimited,
    ) {
        let mut record = status.get();
        if !serving.alive(record.uptime_ns) {
            return;
        }
        record.uptime_ns = started.elapsed().as_nanos() as u64;
        if let Err(e) = self.publisher.send_copy(record) {
            warning.warn(|| format!("publishing status failed: {e:?}"));
        }
    }
}

/// Whether the serving thread still hands over records (its own uptime advances).
struct Serving {
    stale: Duration,
    last_uptime_ns: u64,
    advanced: Instant,
    checked: Instant,
    stale_reported: bool,
}

impl Serving {
    fn new(stale: Duration) -> Self {
        let now = Instant::now();
        Self { stale, last_uptime_ns: 0, advanced: now, checked: now, stale_reported: false }
    }

    fn alive(&mut self, uptime_ns: u64) -> bool {
        let now = Instant::now();
        // This thread was not running either (the process was stopped, or starved): the serving
        // thread gets the same grace as at start, or every SIGCONT would report it hung.
        if now.duration_since(self.checked) > self.stale / 2 {
            self.advanced = now;
        }
        self.checked = now;
        if uptime_ns > self.last_uptime_ns {
            self.last_uptime_ns = uptime_ns;
            self.advanced = Instant::now();
            self.stale_reported = false;
        }
        let alive = self.advanced.elapsed() < self.stale;
        if !alive && !self.stale_reported {
            self.stale_reported = true;
            warn!(
                "the serving thread has not reported for {:?}: the status record is no longer \
                 published, so probes see this daemon as not answering",
                self.stale
            );
        }
        alive
    }
}

impl Housekeeping {
    pub fn spawn(config: iceoryx2::config::Config, base: &str, status: StatusHandle) -> anyhow::Result<Self> {
        let stop = Arc::new(AtomicBool::new(false));
        let flag = stop.clone();
        let base = base.to_string();
        let (ready_tx, ready_rx) = std::sync::mpsc::channel();
        let thread = std::thread::Builder::new().name("lanecastd-housekeeping".into()).spawn(move || {
            let keeper = match Keeper::new(&config, &base) {
                Ok(k) => {
                    let _ = ready_tx.send(Ok(()));
                    k
                }
                Err(e) => {
                    let _ = ready_tx.send(Err(e));
                    return;
                }
            };
            let started = Instant::now();
            let mut watchdog = crate::systemd::Watchdog::from_env();
            let mut warning = RateLimited::default();
            let (mut last_status, mut last_cleanup) = (started, started);
            let mut serving = Serving::new(SERVING_STALE);
            keeper.publish(&status, started, &mut serving, &mut warning);
            while !flag.load(Ordering::Relaxed) {
                std::thread::sleep(Duration::from_millis(20));
                let now = Instant::now();
                if now.duration_since(last_status) >= STATUS_PERIOD {
                    last_status = now;
                    keeper.publish(&status, started, &mut serving, &mut warning);
                }
                if let Some(w) = &mut watchdog {
                    w.tick(&status);
                }
                if now.duration_since(last_cleanup) >= CLEANUP_PERIOD {
                    last_cleanup = now;
                    let cleaned = keeper.node.try_cleanup_dead_nodes();
                    if cleaned.cleanups > 0 {
                        info!(cleanups = cleaned.cleanups, "cleaned up dead clients");
                    }
                }
            }
            keeper.publish(&status, started, &mut serving, &mut warning);
        })?;
        ready_rx.recv().map_err(|_| anyhow::anyhow!("the housekeeping thread died at start"))??;
        Ok(Self { stop, thread: Some(thread) })
    }
}

impl Drop for Housekeeping {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

/// At most one warning per kind and second, with the number suppressed in between.
#[derive(Debug, Default)]
pub struct RateLimited {
    last: Option<Instant>,
    suppressed: u64,
}

impl RateLimited {
    /// `message` runs only when the warning is written: the serving path formats nothing else.
    pub fn warn(&mut self, message: impl FnOnce() -> String) {
        let now = Instant::now();
        if self.last.is_some_and(|t| now.duration_since(t) < Duration::from_secs(1)) {
            self.suppressed += 1;
            return;
        }
        let suppressed = std::mem::take(&mut self.suppressed);
        self.last = Some(now);
        if suppressed > 0 {
            warn!("{} ({suppressed} similar warnings suppressed)", message());
        } else {
            warn!("{}", message());
        }
    }
}

#[derive(Debug, Default)]
pub struct Warnings {
    pub invalid: RateLimited,
    pub rejected: RateLimited,
    pub overloaded: RateLimited,
    pub transport: RateLimited,
    pub model: RateLimited,
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The record stamped with a fresh uptime kept a hung or finished serving thread looking
    /// ready to every probe.
    #[test]
    fn a_serving_thread_that_stops_reporting_is_no_longer_published() {
        let mut serving = Serving::new(Duration::from_millis(1000));
        assert!(serving.alive(0), "just started");
        assert!(serving.alive(5));
        for _ in 0..12 {
            std::thread::sleep(Duration::from_millis(100));
            serving.alive(5);
        }
        assert!(!serving.alive(5), "the same record 1.2 s later");
        assert!(serving.alive(6), "a new record");
        // A pause of the checks themselves (SIGSTOP of the whole process) is no hang.
        std::thread::sleep(Duration::from_millis(1100));
        assert!(serving.alive(6), "the first check after a pause");
    }
}
