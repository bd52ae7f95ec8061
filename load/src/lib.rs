//! Open-loop load for `lanecastd`: `clients` client threads, each sending a request of `groups`
//! groups `rate_hz` times a second whatever the answers do, checking that every answer belongs
//! to its request, and a report per interval (sent, answered, failed by reason, groups by status,
//! latency percentiles, the daemon's RSS, fds, shared-memory files and CPU share, and the CPU
//! time the hypervisor stole from the machine).
//!
//! Used by `lanecast soak` and by the system tests in `tests/`.

pub mod groups;
pub mod probe;
mod report;

use std::collections::VecDeque;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use lanecast_client::{Client, ClientConfig, ClientError, Ticket, Unserved};
use lanecast_schema::{Status, VehicleGroup};
use probe::CpuClock;

pub use report::{Failures, Latency, Report, Row};

/// One load run.
#[derive(Debug, Clone)]
pub struct LoadConfig {
    /// The client configuration of every client (service, wait strategy, iceoryx2 config...).
    pub client: ClientConfig,
    pub clients: usize,
    pub rate_hz: f64,
    pub groups: usize,
    pub duration: Duration,
    /// A request not answered within this is counted lost (`timeout`).
    pub timeout: Duration,
    /// Requests each client may have in flight.
    pub max_in_flight: usize,
    /// Length of a report row.
    pub interval: Duration,
    /// CPUs to pin the client threads to (round robin); empty = no pinning.
    pub cpus: Vec<usize>,
    /// The first client id; stream ids are `first_stream + client index`.
    pub first_stream: u64,
    /// Before the measured load, every client sends this many rounds of `max_in_flight`
    /// requests at once and waits for their answers (not counted): the daemon reaches the
    /// deepest queue this load can give it, so the memory that depth touches once (response
    /// chunks, queue slots) is in place before the RSS drift is measured.
    pub warmup_rounds: usize,
}

impl Default for LoadConfig {
    fn default() -> Self {
        Self {
            client: ClientConfig::new(),
            clients: 4,
            rate_hz: 10.0,
            groups: 32,
            duration: Duration::from_secs(60),
            timeout: Duration::from_secs(1),
            max_in_flight: 4,
            interval: Duration::from_secs(60),
            cpus: Vec::new(),
            first_stream: 0,
            warmup_rounds: 3,
        }
    }
}

/// Counts of one interval, filled by the client threads.
#[derive(Debug, Default)]
struct Tally {
    sent: u64,
    answered: u64,
    failures: Failures,
    groups_by_status: [u64; 6],
    latencies_ns: Vec<u64>,
    /// Of the answered requests, those with every group `ok` (accepted, not shed).
    accepted_ns: Vec<u64>,
    /// Answered requests with some groups `ok` and some not (computed in part, then shed).
    partial: u64,
    /// The message of the first failed request: the counts say how many, this says why.
    first_failure: Option<String>,
}

impl Tally {
    fn fail(&mut self, e: &ClientError) {
        self.first_failure.get_or_insert_with(|| e.to_string());
        let f = &mut self.failures;
        match e {
            ClientError::Timeout { .. } => f.timeout += 1,
            // A ticket is unknown when its connection was dropped with its daemon.
            ClientError::NoDaemon { .. } | ClientError::UnknownTicket(_) => f.no_daemon += 1,
            ClientError::Limit { message, .. } if message.contains("in flight") => f.in_flight_limit += 1,
            ClientError::Limit { .. } | ClientError::PermissionDenied { .. } => f.limit += 1,
            ClientError::Rejected { .. } => f.rejected += 1,
            ClientError::BadRequest(_)
            | ClientError::Forked { .. }
            | ClientError::Transport { .. }
            | ClientError::Interrupted
            | ClientError::Mismatch { .. } => f.transport += 1,
        }
    }
}

/// Runs the load; `daemon_pid` (if known) is probed at every row; `on_row` sees each row as it
/// is made (for a live table). Client threads that cannot connect count their requests as
/// failed (`no_daemon`, `limit`) and keep trying.
pub fn run(config: &LoadConfig, daemon_pid: Option<u32>, on_row: impl FnMut(&Row)) -> Report {
    run_until(config, daemon_pid, || false, on_row)
}

/// [`run`], stopped early once `stop()` returns true (checked every 20 ms, e.g. on Ctrl-C):
/// the clients send nothing more, wait for what is in flight, and the report covers the time
/// until then (`Report::interrupted`).
pub fn run_until(
    config: &LoadConfig,
    daemon_pid: Option<u32>,
    stop: impl Fn() -> bool,
    mut on_row: impl FnMut(&Row),
) -> Report {
    let tally = Arc::new(Mutex::new(Tally::default()));
    let stopping = Arc::new(AtomicBool::new(false));
    let first = daemon_pid.and_then(probe::sample);
    // Every client warms up, then all start the measured load at one instant: the first wait
    // on `ready` ends the warm-up, the second publishes `start`.
    let ready = Arc::new(std::sync::Barrier::new(config.clients + 1));
    let start_at = Arc::new(std::sync::OnceLock::<Instant>::new());
    let threads: Vec<_> = (0..config.clients)
        .map(|k| {
            let (config, tally, stopping) = (config.clone(), tally.clone(), stopping.clone());
            let (ready, start_at) = (ready.clone(), start_at.clone());
            std::thread::spawn(move || {
                let mut client = ClientLoop::new(k, &config);
                client.warm_up();
                ready.wait();
                ready.wait();
                let start = *start_at.get_or_init(Instant::now);
                client.run(start, start + config.duration, &stopping, &tally)
            })
        })
        .collect();
    ready.wait();
    let start = *start_at.get_or_init(|| Instant::now() + Duration::from_millis(200));
    ready.wait();
    let mut rows = Vec::new();
    let mut total = Tally::default();
    let mut next = start + config.interval;
    let first_clock = CpuClock::now(daemon_pid);
    let mut clock = first_clock;
    loop {
        if !stopping.load(Ordering::Relaxed) && stop() {
            stopping.store(true, Ordering::Relaxed);
        }
        let done = threads.iter().all(|t| t.is_finished());
        let now = Instant::now();
        if now >= next || done {
            let mut t = std::mem::take(&mut *tally.lock().unwrap_or_else(|e| e.into_inner()));
            let now_clock = CpuClock::now(daemon_pid);
            let cpu = now_clock.since(&clock);
            clock = now_clock;
            let row = Row::new(rows.len() + 1, now.saturating_duration_since(start), &mut t, daemon_pid, cpu);
            on_row(&row);
            rows.push(row);
            merge(&mut total, t);
            next += config.interval;
        }
        if done {
            break;
        }
        std::thread::sleep(Duration::from_millis(20).min(next.saturating_duration_since(now)));
    }
    let mut crossed = 0;
    for t in threads {
        crossed += t.join().unwrap_or(1);
    }
    let cpu = CpuClock::now(daemon_pid).since(&first_clock);
    let first_failure = total.first_failure.take();
    let summary = Row::new(0, Instant::now().saturating_duration_since(start), &mut total, daemon_pid, cpu);
    let mut report = Report::new(config, rows, summary, crossed, first);
    report.interrupted = stopping.load(Ordering::Relaxed);
    report.first_failure = first_failure;
    report
}

fn merge(total: &mut Tally, t: Tally) {
    total.sent += t.sent;
    total.answered += t.answered;
    total.failures.add(&t.failures);
    for (a, b) in total.groups_by_status.iter_mut().zip(t.groups_by_status) {
        *a += b;
    }
    total.latencies_ns.extend(t.latencies_ns);
    total.accepted_ns.extend(t.accepted_ns);
    total.partial += t.partial;
    if total.first_failure.is_none() {
        total.first_failure = t.first_failure;
    }
}

struct InFlight {
    ticket: Ticket,
    sent: Instant,
    request: u64,
}

/// One open-loop client: its connection, its groups and what it has in flight.
struct ClientLoop<'a> {
    config: &'a LoadConfig,
    stream: u64,
    client_config: ClientConfig,
    client: Option<Client>,
    groups: Vec<VehicleGroup>,
    in_flight: VecDeque<InFlight>,
    request: u64,
}

impl<'a> ClientLoop<'a> {
    fn new(k: usize, config: &'a LoadConfig) -> Self {
        if let Some(&cpu) = config.cpus.get(k % config.cpus.len().max(1)) {
            pin_to(cpu);
        }
        let stream = config.first_stream + k as u64;
        Self {
            config,
            stream,
            client_config: config
                .client
                .clone()
                .max_groups_per_request(config.groups)
                .max_in_flight(config.max_in_flight),
            client: None,
            groups: (0..config.groups)
                .map(|i| groups::highway_group(stream * 1000 + i as u64, stream, 0))
                .collect(),
            in_flight: VecDeque::new(),
            request: 0,
        }
    }

    /// The next request: numbers its groups' sequences and submits them (connecting first).
    fn submit(&mut self) -> Result<(), ClientError> {
        self.request += 1;
        for (i, g) in self.groups.iter_mut().enumerate() {
            g.sequence = self.request << 8 | i as u64;
        }
        let sent = Instant::now();
        let ticket = match self.client.as_mut() {
            Some(c) => c.submit(&self.groups)?,
            None => {
                let c = self.client.insert(Client::connect(self.client_config.clone())?);
                c.submit(&self.groups)?
            }
        };
        self.in_flight.push_back(InFlight { ticket, sent, request: self.request });
        Ok(())
    }

    /// [`LoadConfig::warmup_rounds`] rounds of a full window of requests; nothing is counted.
    fn warm_up(&mut self) {
        for _ in 0..self.config.warmup_rounds {
            for _ in 0..self.config.max_in_flight {
                if self.submit().is_err() {
                    break;
                }
            }
            let until = Instant::now() + self.config.timeout;
            while !self.in_flight.is_empty() && Instant::now() < until {
                self.poll_all(None);
                if let Some(c) = self.client.as_mut() {
                    let _ = c.wait_any(Duration::from_millis(5));
                }
            }
            self.cancel_all();
        }
    }

    fn cancel_all(&mut self) {
        for f in self.in_flight.drain(..) {
            if let Some(c) = self.client.as_mut() {
                c.cancel(f.ticket);
            }
        }
    }

    /// Polls every request in flight; with a tally, counts answers and failures in it.
    /// Returns the number of crossed answers seen.
    fn poll_all(&mut self, tally: Option<&Mutex<Tally>>) -> u64 {
        let lock = || tally.map(|t| t.lock().unwrap_or_else(|e| e.into_inner()));
        let (stream, groups, timeout) = (self.stream, self.config.groups, self.config.timeout);
        let mut crossed = 0;
        let mut i = 0;
        while i < self.in_flight.len() {
            let f = &self.in_flight[i];
            let polled = match self.client.as_mut() {
                Some(c) => c.poll(f.ticket),
                None => Err(ClientError::NoDaemon { service: String::new(), reason: Unserved::NoServer }),
            };
            match polled {
                Ok(None) if f.sent.elapsed() < timeout => i += 1,
                Ok(None) => {
                    if let Some(c) = self.client.as_mut() {
                        c.cancel(f.ticket);
                    }
                    if let Some(mut t) = lock() {
                        t.failures.timeout += 1;
                    }
                    self.in_flight.remove(i);
                }
                Ok(Some(view)) => {
                    let latency = f.sent.elapsed();
                    let mut statuses = [0u64; 6];
                    let mut ok = view.len() == groups;
                    for (g, p) in view.iter().enumerate() {
                        ok &= p.stream_id == stream && p.sequence == f.request << 8 | g as u64;
                        statuses[p.status().unwrap_or(Status::Internal) as usize] += 1;
                        // An ok answer must be finite: counted as crossed (a wrong answer) if not.
                        ok &= p.status() != Some(Status::Ok) || p.is_finite();
                    }
                    crossed += u64::from(!ok);
                    if let Some(mut t) = lock() {
                        t.answered += 1;
                        t.latencies_ns.push(latency.as_nanos() as u64);
                        match statuses[Status::Ok as usize] {
                            0 => {}
                            n if n == groups as u64 => t.accepted_ns.push(latency.as_nanos() as u64),
                            _ => t.partial += 1,
                        }
                        for (a, b) in t.groups_by_status.iter_mut().zip(statuses) {
                            *a += b;
                        }
                        t.failures.crossed += u64::from(!ok);
                    }
                    self.in_flight.remove(i);
                }
                Err(e) => {
                    if let Some(mut t) = lock() {
                        t.fail(&e);
                    }
                    self.in_flight.remove(i);
                }
            }
        }
        crossed
    }

    /// The measured load from `start` to `end` (earlier once `stopping`); returns the number of
    /// crossed answers it saw.
    fn run(mut self, start: Instant, end: Instant, stopping: &AtomicBool, tally: &Mutex<Tally>) -> u64 {
        let period = Duration::from_secs_f64(1.0 / self.config.rate_hz);
        // Clients start spread over one period.
        let clients = self.config.clients.max(1) as f64;
        let mut next = start + period.mul_f64((self.stream - self.config.first_stream) as f64 / clients);
        let mut crossed = 0;
        let mut end = end;
        loop {
            let now = Instant::now();
            if stopping.load(Ordering::Relaxed) {
                end = end.min(now);
            }
            if now >= end && self.in_flight.is_empty() {
                return crossed;
            }
            if now < end && now >= next {
                next += period;
                let result = self.submit();
                let mut t = tally.lock().unwrap_or_else(|e| e.into_inner());
                t.sent += 1;
                if let Err(e) = result {
                    t.fail(&e);
                }
            }
            crossed += self.poll_all(Some(tally));
            let until = if now < end { next } else { now + Duration::from_millis(5) };
            let wait = until.saturating_duration_since(Instant::now());
            match self.client.as_mut() {
                Some(c) if !self.in_flight.is_empty() => {
                    let _ = c.wait_any(wait);
                }
                _ => std::thread::sleep(wait.min(Duration::from_millis(10))),
            }
        }
    }
}

/// Pins the calling thread to `cpu`.
pub fn pin_to(cpu: usize) {
    pin_all_to(&[cpu]);
}

/// Pins the calling thread (or, before exec, the process) to the CPUs in `cpus`. Only a system
/// call: safe to run between fork and exec.
pub fn pin_all_to(cpus: &[usize]) {
    // SAFETY: plain syscall on a zero-initialised cpu_set_t of the calling thread.
    unsafe {
        let mut set: libc::cpu_set_t = std::mem::zeroed();
        for &cpu in cpus {
            libc::CPU_SET(cpu, &mut set);
        }
        libc::sched_setaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &set);
    }
}
