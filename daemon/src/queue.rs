//! The requests the daemon holds, and private copies of their groups, in storage allocated once
//! at start-up and sized by the limits: memory is bounded by construction.
//!
//! - A table of [`DaemonConfig::max_held_requests`](crate::DaemonConfig::max_held_requests)
//!   request slots, each with room for `max_groups_per_request` pending groups.
//! - A pool of `max_queue_groups` group copies with a free list (last freed, first reused, so
//!   only the pages of the busiest moment are ever touched).
//!
//! `H` is whatever the server keeps per request (the iceoryx2 request and its loaned response);
//! the bookkeeping here does not look into it, so it is tested with a plain value.

use std::time::{Duration, Instant};

use lanecast_schema::VehicleGroup;

use crate::admission::{Candidate, ClientLoad, Tag};

/// A held request.
#[derive(Debug)]
pub struct Held<H> {
    pub handle: H,
    pub client: u128,
    pub request_id: u64,
    pub received: Instant,
    /// Until its compute starts: the shorter of its client's budget and the daemon's
    /// `max_queue_delay_ms` (the queueing limit).
    pub deadline: Option<Duration>,
    /// Once its compute has started: its client's budget only. The daemon finishes what it has
    /// started rather than send half an answer.
    pub budget: Option<Duration>,
    /// Arrival order (set by [`Queue::insert`]).
    pub seq: u64,
    /// Groups of the request whose answer is not written yet.
    pub undecided: usize,
    /// Its place in fair queueing, once its groups are queued ([`Queue::tag`]).
    pub tag: Option<Tag>,
}

/// One slot of the table. `pending` keeps its capacity while the slot is free.
#[derive(Debug)]
struct Slot<H> {
    held: Option<Held<H>>,
    /// (index in the request, pool slot) of the groups waiting for compute, oldest first from `next`.
    pending: Vec<(u16, u16)>,
    next: usize,
}

/// A group taken out of the queue for a batch.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Queued {
    pub slot: usize,
    /// Index of the group in its request (and in its response).
    pub index: usize,
    /// Where its private copy is.
    pub copy: u16,
}

#[derive(Debug)]
pub struct Queue<H> {
    slots: Vec<Slot<H>>,
    pool: Vec<VehicleGroup>,
    free: Vec<u16>,
    queued: usize,
    next_seq: u64,
    /// SFQ's virtual time: the start tag of the latest request a batch served.
    virtual_time: u64,
    /// Each client's last finish tag while it is ahead of the virtual time, kept after its
    /// requests are answered: a client that sends again at once queues behind what it got.
    finishes: Vec<(u128, u64)>,
}

impl<H> Queue<H> {
    /// Storage for `max_requests` requests of up to `max_groups_per_request` groups and for
    /// `max_groups` queued groups (at most `u16::MAX`).
    pub fn new(max_requests: usize, max_groups_per_request: usize, max_groups: usize) -> Self {
        let max_groups = max_groups.min(usize::from(u16::MAX));
        let slots = (0..max_requests)
            .map(|_| Slot { held: None, pending: Vec::with_capacity(max_groups_per_request), next: 0 })
            .collect();
        Self {
            slots,
            pool: zeroed_groups(max_groups),
            // Reversed so that slot 0 is used first.
            free: (0..max_groups as u16).rev().collect(),
            queued: 0,
            next_seq: 0,
            virtual_time: 0,
            finishes: Vec::with_capacity(max_requests),
        }
    }

    /// Groups waiting for compute.
    pub fn queued(&self) -> usize {
        self.queued
    }

    pub fn free_groups(&self) -> usize {
        self.free.len()
    }

    pub fn has_free_slot(&self) -> bool {
        self.slots.iter().any(|s| s.held.is_none())
    }

    pub fn capacity(&self) -> usize {
        self.slots.len()
    }

    /// Takes a table slot for a request and numbers it (its `seq`); hands it back when the
    /// table is full.
    pub fn insert(&mut self, mut held: Held<H>) -> Result<usize, Held<H>> {
        let Some(slot) = self.slots.iter().position(|s| s.held.is_none()) else { return Err(held) };
        held.seq = self.next_seq;
        self.next_seq += 1;
        let s = &mut self.slots[slot];
        s.pending.clear();
        s.next = 0;
        s.held = Some(held);
        Ok(slot)
    }

    pub fn held(&self, slot: usize) -> Option<&Held<H>> {
        self.slots.get(slot)?.held.as_ref()
    }

    pub fn held_mut(&mut self, slot: usize) -> Option<&mut Held<H>> {
        self.slots.get_mut(slot)?.held.as_mut()
    }

    /// A free group copy, for `enqueue` or `release`.
    pub fn take_copy(&mut self) -> Option<u16> {
        self.free.pop()
    }

    pub fn release(&mut self, copy: u16) {
        self.free.push(copy);
    }

    pub fn group(&self, copy: u16) -> &VehicleGroup {
        &self.pool[usize::from(copy)]
    }

    pub fn group_mut(&mut self, copy: u16) -> &mut VehicleGroup {
        &mut self.pool[usize::from(copy)]
    }

    /// Queues group `index` of the request in `slot`, copied into `copy`.
    pub fn enqueue(&mut self, slot: usize, index: usize, copy: u16) {
        let s = &mut self.slots[slot];
        debug_assert!(s.held.is_some() && s.pending.len() < s.pending.capacity());
        s.pending.push((index as u16, copy));
        self.queued += 1;
    }

    /// Gives the request in `slot` its fair-queueing tag for the groups it has queued, after
    /// its client's last tagged request (answered or not, while ahead of the virtual time).
    pub fn tag(&mut self, slot: usize) {
        let groups = self.pending(slot);
        let Some(client) = self.held(slot).map(|h| h.client) else { return };
        let entry = self.finishes.iter().position(|&(c, _)| c == client);
        let tag = Tag::new(self.virtual_time, entry.map(|i| self.finishes[i].1), groups);
        match entry {
            Some(i) => self.finishes[i].1 = tag.finish,
            // Full only with more clients than request slots: the client then starts at the
            // virtual time, as one that was idle.
            None if self.finishes.len() < self.finishes.capacity() => {
                self.finishes.push((client, tag.finish))
            }
            None => {}
        }
        if let Some(h) = self.held_mut(slot) {
            h.tag = Some(tag);
        }
    }

    /// Moves the virtual time to the start tag of a request a batch serves (it never goes back).
    pub fn advance(&mut self, start: u64) {
        self.virtual_time = self.virtual_time.max(start);
        let now = self.virtual_time;
        self.finishes.retain(|&(_, f)| f > now);
    }

    /// Whether some group of the request in `slot` has gone into a batch.
    pub fn started(&self, slot: usize) -> bool {
        self.slots.get(slot).is_some_and(|s| s.next > 0)
    }

    /// How long the request in `slot` may have waited by now: its deadline until its compute
    /// starts, its budget after.
    pub fn limit(&self, slot: usize) -> Option<Duration> {
        let held = self.held(slot)?;
        if self.started(slot) {
            held.budget
        } else {
            held.deadline
        }
    }

    /// Groups of the request in `slot` still waiting for compute.
    pub fn pending(&self, slot: usize) -> usize {
        self.slots.get(slot).map_or(0, |s| s.pending.len() - s.next)
    }

    /// Takes the oldest pending group of the request in `slot`. The caller answers it and
    /// releases its copy.
    pub fn pop(&mut self, slot: usize) -> Option<Queued> {
        let s = self.slots.get_mut(slot)?;
        let &(index, copy) = s.pending.get(s.next)?;
        s.next += 1;
        self.queued -= 1;
        Some(Queued { slot, index: usize::from(index), copy })
    }

    /// Frees the slot and hands back what was held. Groups still pending are released.
    pub fn remove(&mut self, slot: usize) -> Option<Held<H>> {
        while let Some(q) = self.pop(slot) {
            self.release(q.copy);
        }
        self.slots.get_mut(slot)?.held.take()
    }

    /// Slots of held requests.
    pub fn slots(&self) -> impl Iterator<Item = usize> + '_ {
        self.slots.iter().enumerate().filter(|(_, s)| s.held.is_some()).map(|(i, _)| i)
    }

    /// Every held request with pending groups, for the batch former (into `out`, cleared first).
    pub fn candidates(&self, out: &mut Vec<Candidate>) {
        out.clear();
        for (slot, s) in self.slots.iter().enumerate() {
            if let Some(h) = &s.held {
                let pending = s.pending.len() - s.next;
                if pending > 0 {
                    let start = h.tag.map_or(self.virtual_time, |t| t.start);
                    out.push(Candidate { slot, seq: h.seq, start, pending });
                }
            }
        }
    }

    /// Queued groups per client (into `out`, cleared first), for admission.
    pub fn loads(&self, out: &mut Vec<ClientLoad>) {
        out.clear();
        for s in &self.slots {
            let Some(h) = &s.held else { continue };
            let pending = s.pending.len() - s.next;
            if pending == 0 {
                continue;
            }
            match out.iter_mut().find(|l| l.client == h.client) {
                Some(l) => l.queued += pending,
                None => out.push(ClientLoad { client: h.client, queued: pending }),
            }
        }
    }

    /// The newest request of `client` whose compute has not started (evicting one that has
    /// would throw away work already done).
    pub fn newest_unstarted_of(&self, client: u128) -> Option<usize> {
        self.slots
            .iter()
            .enumerate()
            .filter(|(_, s)| s.held.as_ref().is_some_and(|h| h.client == client))
            .filter(|(_, s)| s.next == 0 && !s.pending.is_empty())
            .max_by_key(|(_, s)| s.held.as_ref().map_or(0, |h| h.seq))
            .map(|(i, _)| i)
    }
}

/// `n` group copies in zeroed memory: the allocator maps it lazily, so an idle daemon does not
/// touch the pages of its whole queue.
fn zeroed_groups(n: usize) -> Vec<VehicleGroup> {
    if n == 0 {
        return Vec::new();
    }
    let layout = std::alloc::Layout::array::<VehicleGroup>(n).expect("the pool size fits a layout");
    // SAFETY: the layout is non-zero; an all-zero `VehicleGroup` is a valid value (every field is
    // a plain number or an array of them); the Vec takes ownership of exactly that allocation.
    unsafe {
        let ptr = std::alloc::alloc_zeroed(layout).cast::<VehicleGroup>();
        if ptr.is_null() {
            std::alloc::handle_alloc_error(layout);
        }
        Vec::from_raw_parts(ptr, n, n)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn held(client: u128) -> Held<()> {
        Held {
            handle: (),
            client,
            request_id: 0,
            received: Instant::now(),
            deadline: None,
            budget: None,
            seq: 0,
            undecided: 0,
            tag: None,
        }
    }

    #[test]
    fn table_and_pool_are_bounded_and_reused() {
        let mut q: Queue<()> = Queue::new(2, 4, 3);
        let a = q.insert(held(1)).expect("room");
        let b = q.insert(held(2)).expect("room");
        assert!(q.insert(held(3)).is_err(), "the table holds two requests");
        for i in 0..3 {
            let copy = q.take_copy().expect("pool has three copies");
            q.group_mut(copy).sequence = i;
            q.enqueue(if i < 2 { a } else { b }, i as usize, copy);
        }
        assert!(q.take_copy().is_none());
        assert_eq!((q.queued(), q.pending(a), q.pending(b)), (3, 2, 1));
        let first = q.pop(a).expect("pending");
        assert_eq!((first.index, q.group(first.copy).sequence), (0, 0));
        q.release(first.copy);
        assert_eq!(q.free_groups(), 1);
        // Removing a request releases its pending copies and frees its slot.
        assert!(q.remove(a).is_some());
        assert_eq!((q.free_groups(), q.queued()), (2, 1));
        assert!(q.insert(held(3)).is_ok());
    }

    #[test]
    fn a_started_request_answers_to_its_budget_only() {
        let mut q: Queue<()> = Queue::new(1, 2, 2);
        let (deadline, budget) = (Some(Duration::from_millis(100)), Some(Duration::from_millis(500)));
        let slot = q.insert(Held { deadline, budget, ..held(1) }).expect("room");
        for i in 0..2 {
            let copy = q.take_copy().expect("room");
            q.enqueue(slot, i, copy);
        }
        assert_eq!(q.limit(slot), deadline);
        let first = q.pop(slot).expect("pending");
        q.release(first.copy);
        assert_eq!(q.limit(slot), budget);
        assert_eq!(q.limit(7), None);
    }

    #[test]
    fn tags_queue_a_client_behind_its_own_work() {
        let mut q: Queue<()> = Queue::new(4, 4, 16);
        let enqueue = |q: &mut Queue<()>, client: u128, n: usize| {
            let slot = q.insert(held(client)).expect("room");
            for i in 0..n {
                let copy = q.take_copy().expect("room");
                q.enqueue(slot, i, copy);
            }
            q.tag(slot);
            q.held(slot).and_then(|h| h.tag).expect("tagged")
        };
        assert_eq!(enqueue(&mut q, 1, 4), Tag { start: 0, finish: 4 });
        assert_eq!(enqueue(&mut q, 1, 2), Tag { start: 4, finish: 6 });
        assert_eq!(enqueue(&mut q, 2, 3), Tag { start: 0, finish: 3 });
        q.advance(5);
        q.advance(2);
        assert_eq!(enqueue(&mut q, 3, 1), Tag { start: 5, finish: 6 }, "virtual time never goes back");
        let mut cands = Vec::new();
        q.candidates(&mut cands);
        let mut starts: Vec<u64> = cands.iter().map(|c| c.start).collect();
        starts.sort_unstable();
        assert_eq!(starts, vec![0, 0, 4, 5]);
    }

    #[test]
    fn loads_candidates_and_newest() {
        let mut q: Queue<()> = Queue::new(4, 4, 8);
        let slots: Vec<usize> = [7u128, 9, 7].iter().map(|&c| q.insert(held(c)).expect("room")).collect();
        for (&slot, n) in slots.iter().zip([2, 1, 3]) {
            for i in 0..n {
                let copy = q.take_copy().expect("room");
                q.enqueue(slot, i, copy);
            }
        }
        let mut loads = Vec::new();
        q.loads(&mut loads);
        loads.sort_by_key(|l| l.client);
        assert_eq!(loads, vec![ClientLoad { client: 7, queued: 5 }, ClientLoad { client: 9, queued: 1 }]);
        assert!(!q.started(slots[2]));
        assert_eq!(q.newest_unstarted_of(7), Some(slots[2]));
        assert_eq!(q.newest_unstarted_of(8), None);
        let mut cands = Vec::new();
        q.candidates(&mut cands);
        assert_eq!(cands.iter().map(|c| c.pending).sum::<usize>(), 6);
        // Once its compute has started, a request is no longer the one to push out.
        let first = q.pop(slots[2]).expect("pending");
        q.release(first.copy);
        assert!(q.started(slots[2]));
        assert_eq!(q.newest_unstarted_of(7), Some(slots[0]));
        let first = q.pop(slots[0]).expect("pending");
        q.release(first.copy);
        assert_eq!(q.newest_unstarted_of(7), None);
    }
}
