//! The serving loop. Each turn: take in every waiting request and answer at once what needs no
//! compute (whole-request rejections, invalid and `overloaded` groups); drop requests nobody
//! waits for; shed groups that waited past their deadline; run one batch formed by fair queueing
//! over the clients (whole requests in start-tag order); send every request that is now
//! complete. Only an empty queue waits.
//!
//! Each request's response is loaned when the request is taken in and every group's answer is
//! written into it exactly once, when that group is decided; it is sent when the last one is.
//! One thread, one node (iceoryx2 ports are not `Send`); nothing on this path allocates after
//! warm-up apart from the marked calls in [`crate::alloc_audit`].

use anyhow::Context;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use iceoryx2_bb_posix::signal::SignalHandler;
use lanecast_schema::protocol::{iceoryx2_config, DaemonStatus, WaitStrategy};
use lanecast_schema::{Prediction, ResponseHeader, ResponseStatus, Status, Timing, PROTOCOL_VERSION};
use tracing::{debug, info};

use crate::admission::{self, Candidate, ClientLoad, Pressure, Take};
use crate::alloc_audit::{self, Scope};
use crate::config::DaemonConfig;
use crate::engine::Engine;
use crate::housekeeping::{Housekeeping, Warnings};
use crate::ports::{Active, Loaned, Ports};
use crate::queue::{Queue, Queued};
use crate::reload::ReloadSlot;
use crate::shm::{Identity, SharedGroups, SharedRegions};
use crate::stats::{Published, Stats, StatusHandle};

mod intake;

/// How often the status record is refreshed for the housekeeping thread.
const STATUS_PERIOD: Duration = Duration::from_millis(250);
/// Weight of the newest batch in the compute cost estimate behind the queue capacity.
const COST_SMOOTHING: f64 = 0.2;

/// A request taken in: its iceoryx2 handle, the response being written for it, and, until it is
/// admitted to the compute queue, where its groups lie in the client's shared memory.
struct Pending {
    // Before `active`, whose chunk it points into.
    waiting: Option<SharedGroups>,
    active: Active,
    response: Loaned,
}

impl std::fmt::Debug for Pending {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Pending").finish_non_exhaustive()
    }
}

/// Buffers the serving path reuses, allocated once with the capacity of the limits.
#[derive(Debug)]
struct Scratch {
    loads: Vec<ClientLoad>,
    candidates: Vec<Candidate>,
    takes: Vec<Take>,
    batch: Vec<Queued>,
    valid: Vec<(u16, u16)>,
    waiting: Vec<(u64, usize)>,
}

/// The running daemon. Owns its [`Engine`]; [`Server::replace_engine`] swaps it between batches.
pub struct Server {
    config: DaemonConfig,
    wait: WaitStrategy,
    max_delay: Option<Duration>,
    engine: Engine,
    stats: Stats,
    status: StatusHandle,
    warnings: Warnings,
    regions: SharedRegions,
    scratch: Scratch,
    started: Instant,
    last_status: Instant,
    /// Smoothed forward-pass cost per group, once measured.
    ns_per_group: Option<f64>,
    /// Whether clients offer more than the engine computes.
    pressure: Pressure,
    /// Where the reload thread offers a validated engine, if reloads are enabled.
    reload: Option<ReloadSlot>,
    // Held requests before the ports they came from, the ports before the housekeeping thread.
    queue: Queue<Pending>,
    ports: Ports,
    _housekeeping: Housekeeping,
}

impl std::fmt::Debug for Server {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Server").field("config", &self.config).finish_non_exhaustive()
    }
}

impl Server {
    /// Creates the services and ports and allocates everything the serving path will use.
    pub fn new(config: DaemonConfig, mut engine: Engine) -> anyhow::Result<Self> {
        config.check()?;
        let wait = config.wait_strategy()?;
        let iox = iceoryx2_config(config.iceoryx2_config.as_deref())?;
        // Before the server port exists: clients that connect at once are answered at once.
        // Weights that fail it would answer every request internal: refused, as a reload does.
        engine
            .self_check()
            .with_context(|| format!("the start-up self-check failed on {}", engine.source()))?;
        let ports = Ports::open(&config, &iox)?;
        let record = DaemonStatus {
            protocol_version: PROTOCOL_VERSION,
            wait_strategy: wait.code(),
            pid: u64::from(std::process::id()),
            max_batch: config.max_batch as u32,
            max_clients: config.max_clients as u32,
            max_groups_per_request: config.max_groups_per_request as u32,
            model_version: engine.model_version(),
            config_hash: engine.config_hash(),
            ..DaemonStatus::default()
        };
        let status = StatusHandle::default();
        status.set(Published { status: record, ..Published::default() });
        let housekeeping = Housekeeping::spawn(iox, &config.service, status.clone())?;
        let held = config.max_held_requests();
        let per_request = config.max_groups_per_request;
        let scratch = Scratch {
            loads: Vec::with_capacity(held),
            candidates: Vec::with_capacity(held),
            takes: Vec::with_capacity(held.max(config.max_batch)),
            batch: Vec::with_capacity(config.max_batch),
            valid: Vec::with_capacity(per_request),
            waiting: Vec::with_capacity(held),
        };
        Ok(Self {
            wait,
            max_delay: config.max_queue_delay(),
            engine,
            stats: Stats::new(record),
            status,
            warnings: Warnings::default(),
            regions: SharedRegions::default(),
            scratch,
            started: Instant::now(),
            last_status: Instant::now(),
            ns_per_group: None,
            pressure: Pressure::new(Instant::now(), config.standing_queue_target()),
            reload: None,
            queue: Queue::new(held, per_request, config.max_queue_groups),
            ports,
            _housekeeping: housekeeping,
            config,
        })
    }

    /// Serves until SIGINT or SIGTERM: `terminate` ([`crate::reload::catch_termination`]) or
    /// iceoryx2's record of the last signal, which iceoryx2 itself clears whenever it zeroes new
    /// shared memory, so a SIGTERM landing just before that was lost and the daemon kept serving.
    pub fn run(&mut self, terminate: &AtomicBool) -> anyhow::Result<()> {
        self.run_until(|| terminate.load(Ordering::Relaxed) || SignalHandler::termination_requested());
        info!("termination requested: shutting down");
        Ok(())
    }

    /// Serves until `stop` returns true (checked at least every 100 ms). Requests still held
    /// then are answered `overloaded` (try again), so none is left without an answer.
    pub fn run_until(&mut self, stop: impl Fn() -> bool) {
        self.publish_status();
        while !stop() {
            self.swap_reloaded();
            self.intake();
            if self.queue.queued() > 0 {
                self.serve_batch();
            } else if let Err(e) = self.ports.wait(self.wait) {
                self.warnings.transport.warn(|| e);
            }
            if self.last_status.elapsed() >= STATUS_PERIOD {
                self.publish_status();
            }
        }
        for slot in 0..self.queue.capacity() {
            let n = self.answer_pending(slot, Status::Overloaded);
            self.stats.count(Status::Overloaded, n);
            self.answer_waiting(slot, Status::Overloaded);
            self.send_if_complete(slot);
        }
        self.publish_status();
    }

    /// Swaps the model between batches (the queue is untouched) and returns the old one.
    pub fn replace_engine(&mut self, engine: Engine) -> Engine {
        let old = std::mem::replace(&mut self.engine, engine);
        self.engine_swapped();
        old
    }

    /// Takes the engines the reload thread validates from now on ([`crate::reload`]).
    pub fn accept_reloads(&mut self, slot: ReloadSlot) {
        self.reload = Some(slot);
    }

    /// Between batches: swaps in a reloaded engine if one is ready, without waiting.
    fn swap_reloaded(&mut self) {
        if self.reload.as_ref().is_some_and(|r| r.swap_into(&mut self.engine)) {
            self.stats.status.reloads += 1;
            self.engine_swapped();
        }
    }

    fn engine_swapped(&mut self) {
        self.stats.status.model_version = self.engine.model_version();
        self.stats.status.config_hash = self.engine.config_hash();
    }

    /// The status record as of the last status period, for other threads.
    pub fn status_handle(&self) -> StatusHandle {
        self.status.clone()
    }

    pub fn status(&self) -> &DaemonStatus {
        &self.stats.status
    }

    pub fn wait_strategy(&self) -> WaitStrategy {
        self.wait
    }

    /// Writes the answer of group `index` of the request in `slot` (exactly once per group).
    fn write(&mut self, slot: usize, index: usize, p: Prediction) {
        if let Some(held) = self.queue.held_mut(slot) {
            held.handle.response.payload_mut()[index].write(p);
            held.undecided -= 1;
        }
    }

    /// Answers every group of a waiting (not yet copied) request with `status` and sends it.
    fn answer_waiting(&mut self, slot: usize, status: Status) {
        let mv = self.engine.model_version();
        let Some(groups) = self.queue.held_mut(slot).and_then(|h| h.handle.waiting.take()) else { return };
        for i in 0..groups.len() {
            self.write(slot, i, answer(groups.identity(i), status, mv));
        }
        self.stats.count(status, groups.len() as u64);
        self.send_if_complete(slot);
    }

    /// One batch: drop what nobody waits for, shed what is too old (a request already in compute
    /// only past its client's budget), compute the next batch.
    fn serve_batch(&mut self) {
        let now = Instant::now();
        for slot in 0..self.queue.capacity() {
            let Some(held) = self.queue.held(slot) else { continue };
            if !held.handle.active.is_connected() {
                // The client is gone or dropped the request: not computed for.
                self.queue.remove(slot);
                self.stats.status.responses_lost += 1;
            } else if self.queue.pending(slot) > 0
                && admission::expired(held.received, self.queue.limit(slot), now)
            {
                let n = self.answer_pending(slot, Status::DeadlineExceeded);
                self.stats.count(Status::DeadlineExceeded, n);
                self.send_if_complete(slot);
            }
        }
        let shared = self.ports.connected_clients() > 1;
        let limit = admission::batch_limit(
            self.config.max_batch,
            self.config.compute_threads,
            shared,
            self.config.batch_slice(),
            self.ns_per_group,
        );
        let s = &mut self.scratch;
        self.queue.candidates(&mut s.candidates);
        if let Some(start) = admission::plan_batch(&mut s.candidates, limit, &mut s.takes) {
            self.queue.advance(start);
        }
        if shared {
            for take in &s.takes {
                if let Some(held) = self.queue.held(take.slot).filter(|_| !self.queue.started(take.slot)) {
                    self.pressure.started(now.saturating_duration_since(held.received));
                }
            }
        }
        s.batch.clear();
        for take in &s.takes {
            for _ in 0..take.groups {
                if let Some(q) = self.queue.pop(take.slot) {
                    s.batch.push(q);
                }
            }
        }
        if s.batch.is_empty() {
            return;
        }
        self.compute();
        for i in 0..self.scratch.takes.len() {
            let slot = self.scratch.takes[i].slot;
            self.send_if_complete(slot);
        }
    }

    /// Runs the forward pass over `scratch.batch` and writes every answer into its response.
    fn compute(&mut self) {
        let mv = self.engine.model_version();
        let start = Instant::now();
        let groups = self.scratch.batch.len();
        let queue = &self.queue;
        let result = self.engine.predict_batch(self.scratch.batch.iter().map(|q| queue.group(q.copy)));
        let compute_ns = start.elapsed().as_nanos() as u64;
        debug!(groups, compute_us = compute_ns / 1000, "forward pass");
        self.stats.record_compute(compute_ns);
        self.stats.status.batches += 1;
        let cost = compute_ns as f64 / groups as f64;
        self.ns_per_group = Some(self.ns_per_group.map_or(cost, |c| c + COST_SMOOTHING * (cost - c)));
        self.pressure.computed(groups, compute_ns);
        let predictions = match result {
            Ok(p) if p.len() == groups => Ok(p),
            Ok(p) => Err(format!("{} predictions for {groups} groups", p.len())),
            Err(e) => Err(e.to_string()),
        };
        if let Err(why) = &predictions {
            self.warnings.model.warn(|| format!("forward pass failed: {why}"));
        }
        let now = Instant::now();
        for (k, q) in self.scratch.batch.iter().enumerate() {
            let identity = Identity::of(self.queue.group(q.copy));
            self.queue.release(q.copy);
            let Some(held) = self.queue.held_mut(q.slot) else { continue };
            let slot = &mut held.handle.response.payload_mut()[q.index];
            let status = match &predictions {
                Ok(p) => {
                    let out = slot.write(p[k]);
                    out.timing = Timing {
                        queue_ns: start.saturating_duration_since(held.received).as_nanos() as u64,
                        compute_ns,
                        total_ns: now.saturating_duration_since(held.received).as_nanos() as u64,
                        batch_groups: groups as u32,
                        reserved: 0,
                    };
                    out.status().unwrap_or(Status::Internal)
                }
                Err(_) => {
                    slot.write(answer(identity, Status::Internal, mv));
                    Status::Internal
                }
            };
            held.undecided -= 1;
            self.stats.count(status, 1);
        }
        if let Some((target, why)) = self.engine.take_refused() {
            self.warnings.model.warn(|| {
                format!("a group of target {target} passed validation but not the network's checks; it alone is answered internal: {why}")
            });
        }
    }

    /// Answers every pending group of the request in `slot` with `status`; returns how many.
    fn answer_pending(&mut self, slot: usize, status: Status) -> u64 {
        let mv = self.engine.model_version();
        let mut n = 0;
        while let Some(q) = self.queue.pop(slot) {
            let identity = Identity::of(self.queue.group(q.copy));
            self.queue.release(q.copy);
            self.write(slot, q.index, answer(identity, status, mv));
            n += 1;
        }
        n
    }

    fn send_if_complete(&mut self, slot: usize) {
        if self.queue.held(slot).is_some_and(|h| h.undecided == 0) {
            if let Some(h) = self.queue.remove(slot) {
                self.send(h.handle, h.request_id, h.received);
            }
        }
    }

    /// Rejects a request as a whole: an empty response with `status` in its header.
    fn reject(&mut self, active: Active, request_id: u64, received: Instant, status: ResponseStatus) {
        self.stats.reject(status);
        let loaned = {
            let _accepted = alloc_audit::enter(Scope::Iceoryx2);
            active.loan_slice_uninit(0)
        };
        match loaned {
            Ok(response) => {
                self.send_with(Pending { waiting: None, active, response }, request_id, received, status)
            }
            Err(e) => self.lost(request_id, &format_args!("loaning its response: {e:?}")),
        }
    }

    /// Sends a response whose every group has been answered.
    fn send(&mut self, pending: Pending, request_id: u64, received: Instant) {
        self.send_with(pending, request_id, received, ResponseStatus::Ok);
    }

    fn send_with(&mut self, pending: Pending, request_id: u64, received: Instant, status: ResponseStatus) {
        let Pending { active, mut response, .. } = pending;
        *response.user_header_mut() = ResponseHeader {
            protocol_version: PROTOCOL_VERSION,
            status: status as u32,
            request_id,
            model_version: self.engine.model_version(),
        };
        // SAFETY: every element was written: a request is sent only once all its groups are
        // answered (each exactly once: at intake, by eviction, shedding or its batch), and a
        // whole-request rejection has no elements.
        let response = unsafe { response.assume_init() };
        let client = active.origin().value();
        match response.send() {
            Ok(()) => {
                self.stats.record_latency(received.elapsed().as_nanos() as u64);
                if !self.ports.wake(client) {
                    self.warnings
                        .transport
                        .warn(|| format!("no listener for client {client:032x}: response not signalled"));
                }
            }
            Err(e) => self.lost(request_id, &format_args!("sending: {e:?}")),
        }
        drop(active);
    }

    fn lost(&mut self, request_id: u64, why: &dyn std::fmt::Display) {
        self.stats.status.responses_lost += 1;
        self.warnings.transport.warn(|| format!("response to request {request_id} lost: {why}"));
    }

    /// Hands the status record to the housekeeping thread, which publishes it.
    fn publish_status(&mut self) {
        self.last_status = Instant::now();
        self.ports.refresh();
        self.stats.status.connected_clients = self.ports.connected_clients() as u32;
        if let Some(reload) = &self.reload {
            reload.report(&mut self.stats.status);
        }
        let record = self.stats.snapshot(self.started.elapsed().as_nanos() as u64);
        self.status.set(record);
    }
}

/// The answer of a group that was not computed: its identity and `status`.
fn answer(identity: Identity, status: Status, model_version: u64) -> Prediction {
    Prediction {
        stream_id: identity.stream_id,
        target_id: identity.target_id,
        sequence: identity.sequence,
        model_version,
        status: status as u32,
        ..Prediction::default()
    }
}
