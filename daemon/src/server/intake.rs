//! Intake: requests from iceoryx2 into the table, waiting requests into the compute queue
//! (admission, eviction, the overload cut), and the copy and validation of admitted groups.

use std::time::{Duration, Instant};

use lanecast_schema::{ResponseStatus, Status, ValidationError, PROTOCOL_VERSION};
use tracing::info;

use super::{answer, Pending, Server};
use crate::admission::{self, Admission};
use crate::alloc_audit::{self, Scope};
use crate::ports::Active;
use crate::queue::Held;
use crate::shm::{self, Identity, ReadError};

impl Server {
    /// Takes in every request iceoryx2 has for us (as far as the table has room), then admits
    /// what fits into the compute queue.
    pub(super) fn intake(&mut self) {
        self.receive_all();
        self.admit_waiting();
    }

    fn receive_all(&mut self) {
        while self.queue.has_free_slot() {
            let received = {
                let _accepted = alloc_audit::enter(Scope::Iceoryx2);
                self.ports.receive()
            };
            match received {
                Ok(Some(active)) => self.receive(active),
                Ok(None) => return,
                Err(e) => {
                    self.warnings.transport.warn(|| format!("receiving a request failed: {e:?}"));
                    return;
                }
            }
        }
    }

    /// Reads one request (its count once, bounded by the client's real chunks), answers at once
    /// a request rejected as a whole, and holds the rest (with its loaned response) to be
    /// admitted.
    fn receive(&mut self, active: Active) {
        let received = Instant::now();
        self.stats.status.requests += 1;
        let header = *active.user_header();
        let client = active.origin().value();
        if header.protocol_version != PROTOCOL_VERSION {
            self.warnings.rejected.warn(|| {
                format!(
                    "request with protocol {} rejected (daemon speaks {PROTOCOL_VERSION})",
                    header.protocol_version
                )
            });
            return self.reject(active, header.request_id, received, ResponseStatus::ProtocolMismatch);
        }
        let max = self.config.max_groups_per_request;
        let ports = &mut self.ports;
        let groups = match shm::locate(&active, max, |n| ports.client_capacity(client, n), &mut self.regions)
        {
            Ok(groups) => groups,
            Err(e) => {
                self.warnings.rejected.warn(|| match e {
                    ReadError::TooMany { count, max } => {
                        format!("request with {count} groups rejected (max_groups_per_request {max})")
                    }
                    ReadError::Forged { count, capacity } => format!(
                        "request claiming {count} groups rejected: its client's chunks hold {capacity} \
                         (forged or corrupted chunk header)"
                    ),
                });
                let status = match e {
                    ReadError::TooMany { .. } => ResponseStatus::TooManyGroups,
                    ReadError::Forged { .. } => ResponseStatus::Malformed,
                };
                return self.reject(active, header.request_id, received, status);
            }
        };
        let n = groups.len();
        self.stats.status.groups += n as u64;
        self.pressure.offer(n);
        let loaned = {
            let _accepted = alloc_audit::enter(Scope::Iceoryx2);
            active.loan_slice_uninit(n)
        };
        let response = match loaned {
            Ok(r) => r,
            Err(e) => return self.lost(header.request_id, &format_args!("loaning its response: {e:?}")),
        };
        let held = Held {
            handle: Pending { active, response, waiting: Some(groups) },
            client,
            request_id: header.request_id,
            received,
            deadline: admission::deadline(header.budget_ns, self.max_delay),
            budget: admission::budget(header.budget_ns),
            seq: 0,
            undecided: n,
            tag: None,
        };
        match self.queue.insert(held) {
            Ok(slot) => self.send_if_complete(slot),
            // `intake` only receives while the table has room.
            Err(held) => self.lost(held.request_id, &"the request table is full"),
        }
    }

    /// Moves waiting requests into the compute queue in arrival order, each as admission allows
    /// (fair shares of a queue bounded by `max_queue_groups` and the queueing delay). A request
    /// not admitted yet keeps waiting, uncopied, and holds one of its client's few in-flight
    /// requests: a flooding client is slowed by its own backlog instead of being answered
    /// `overloaded` as fast as it can send. It is answered `deadline_exceeded` when its deadline
    /// passes, `overloaded` once it has waited `overload_delay_ms` while the daemon is
    /// overloaded (when the queue is cut to that delay too), or `overloaded` at once if it has
    /// no deadline.
    fn admit_waiting(&mut self) {
        let now = Instant::now();
        let patience = self.overload_patience(now);
        let capacity =
            admission::capacity(self.config.max_queue_groups, patience.or(self.max_delay), self.ns_per_group);
        let s = &mut self.scratch;
        s.waiting.clear();
        s.waiting.extend(self.queue.slots().filter_map(|slot| {
            self.queue.held(slot).filter(|h| h.handle.waiting.is_some()).map(|h| (h.seq, slot))
        }));
        s.waiting.sort_unstable();
        for i in 0..self.scratch.waiting.len() {
            let slot = self.scratch.waiting[i].1;
            let Some(held) = self.queue.held(slot) else { continue };
            let (client, deadline, received) = (held.client, held.deadline, held.received);
            let n = held.undecided;
            if admission::expired(held.received, deadline, now) {
                self.answer_waiting(slot, Status::DeadlineExceeded);
                continue;
            }
            let admitted = loop {
                self.queue.loads(&mut self.scratch.loads);
                match admission::admit(&self.scratch.loads, client, n, capacity) {
                    Admission::Admit => break true,
                    Admission::Overloaded => break false,
                    // Nothing of the heaviest client left unstarted: its share is in service
                    // already, so this client's share is taken from the queue's slack.
                    Admission::Evict(heaviest) if !self.evict(heaviest) => break true,
                    Admission::Evict(_) => {}
                }
            };
            if admitted {
                self.take_in(slot);
            } else if admission::expired(received, patience, now) {
                self.answer_waiting(slot, Status::Overloaded);
            } else if deadline.is_none() {
                self.warnings.overloaded.warn(|| {
                    format!("overloaded: {n} groups refused, the queue holds {capacity} (max_queue_groups)")
                });
                self.answer_waiting(slot, Status::Overloaded);
            }
        }
    }

    /// Under sustained overload, how long the queue and the admission wait may be
    /// (`overload_delay_ms`); `None` otherwise. Says so when the state changes.
    fn overload_patience(&mut self, now: Instant) -> Option<Duration> {
        let was = self.pressure.overloaded();
        let overloaded = self.pressure.update(now);
        let cut = self.config.overload_delay();
        if overloaded != was && cut.is_some() {
            let load = self.pressure.load().unwrap_or(0.0);
            if overloaded {
                self.stats.status.overload_episodes += 1;
                self.warnings.overloaded.warn(|| {
                    format!(
                        "overloaded: clients offer {load:.1}x what the engine computes; queueing at most \
                         {} ms of compute and refusing what cannot be admitted within it",
                        self.config.overload_delay_ms
                    )
                });
            } else {
                info!("no longer overloaded: clients offer {load:.1}x what the engine computes");
            }
        }
        self.stats.status.overloaded = u32::from(overloaded);
        self.stats.status.offered_load_permille =
            self.pressure.load().map_or(0, |l| (l * 1e3).round().clamp(0.0, f64::from(u32::MAX)) as u32);
        cut.filter(|_| overloaded)
    }

    /// Copies every group of the waiting request in `slot` out, validates the copy, answers the
    /// invalid ones now and queues the rest.
    fn take_in(&mut self, slot: usize) {
        let mv = self.engine.model_version();
        let limits = self.engine.limits();
        let Some(held) = self.queue.held_mut(slot) else { return };
        let Some(groups) = held.handle.waiting.take() else { return };
        let request_id = held.request_id;
        self.scratch.valid.clear();
        let mut first_invalid: Option<ValidationError> = None;
        let (mut invalid, mut refused) = (0usize, 0usize);
        for i in 0..groups.len() {
            let Some(copy) = self.queue.take_copy() else {
                // Admission keeps the pool large enough; answer rather than trust that.
                self.write(slot, i, answer(groups.identity(i), Status::Overloaded, mv));
                refused += 1;
                continue;
            };
            groups.copy(i, self.queue.group_mut(copy));
            let group = self.queue.group(copy);
            match group.validate(&limits) {
                Ok(()) => self.scratch.valid.push((i as u16, copy)),
                Err(e) => {
                    let mut p = answer(Identity::of(group), Status::Invalid, mv);
                    p.set_invalid(&e);
                    self.queue.release(copy);
                    self.write(slot, i, p);
                    first_invalid.get_or_insert(e);
                    invalid += 1;
                }
            }
        }
        for &(i, copy) in &self.scratch.valid {
            self.queue.enqueue(slot, usize::from(i), copy);
        }
        self.queue.tag(slot);
        self.pressure.withdraw(invalid);
        self.stats.count(Status::Overloaded, refused as u64);
        if let Some(first) = first_invalid {
            self.stats.count(Status::Invalid, invalid as u64);
            self.warnings
                .invalid
                .warn(|| format!("{invalid} invalid group(s) in request {request_id}: {first}"));
        }
        self.send_if_complete(slot);
    }

    /// Makes room: the newest queued request of `client` not yet started is answered
    /// `overloaded`. Returns whether there was one.
    fn evict(&mut self, client: u128) -> bool {
        let Some(slot) = self.queue.newest_unstarted_of(client) else { return false };
        let n = self.answer_pending(slot, Status::Overloaded);
        self.stats.count(Status::Overloaded, n);
        self.warnings.overloaded.warn(|| {
            format!("overloaded: {n} queued groups of client {client:032x} pushed out for a client under its share")
        });
        self.send_if_complete(slot);
        true
    }
}
