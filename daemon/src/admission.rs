//! Admission, shedding and batch forming as pure functions over copies of the queue's
//! bookkeeping (no shared memory, no iceoryx2), so each rule is unit-tested on its own.
//!
//! - [`admit`]: max-min fair admission into a bounded queue. A client may always queue up to its
//!   share (capacity / clients with queued work); beyond the capacity, a client under its share
//!   pushes out the newest request of the client furthest over its share, and a client over its
//!   share is told `overloaded`.
//! - [`capacity`]: the queue holds at most what can be computed within the maximum queueing
//!   delay (or `overload_delay_ms` under overload), so what is admitted is not shed by age later.
//! - [`deadline`] / [`expired`]: shedding by age, re-checked before every batch; a request
//!   whose compute has started answers only to its client's [`budget`].
//! - [`Pressure`]: whether clients offer more than the engine computes, or keep a standing
//!   queue (sustained overload), when the queue is cut to `overload_delay_ms`.
//! - [`Tag`] / [`plan_batch`]: start-time fair queueing over clients at request granularity.

use std::time::{Duration, Instant};

/// Groups one client has waiting for compute.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ClientLoad {
    pub client: u128,
    pub queued: usize,
}

/// What to do with a request that asks for queue room.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Admission {
    Admit,
    /// Answer the newest queued request of this client `overloaded` to make room, then ask again.
    Evict(u128),
    /// Answer the request `overloaded`.
    Overloaded,
}

/// Admission of `n` groups from `client` into a queue of `capacity` groups, where `loads` lists
/// every client that has groups queued (at most once each). An empty queue takes any request,
/// however large, so the capacity may be smaller than one request.
pub fn admit(loads: &[ClientLoad], client: u128, n: usize, capacity: usize) -> Admission {
    let queued: usize = loads.iter().map(|l| l.queued).sum();
    if queued == 0 || queued + n <= capacity {
        return Admission::Admit;
    }
    let own = loads.iter().find(|l| l.client == client).map(|l| l.queued);
    let active = loads.len() + usize::from(own.is_none());
    let share = capacity / active;
    if own.unwrap_or(0) + n > share {
        return Admission::Overloaded;
    }
    // Everyone at or under the share would leave room, so someone else is over it.
    loads
        .iter()
        .filter(|l| l.client != client && l.queued > share)
        .max_by_key(|l| l.queued)
        .map_or(Admission::Overloaded, |l| Admission::Evict(l.client))
}

/// Groups the queue may hold: `max_queue_groups`, and no more than the forward pass gets
/// through within `max_delay` at the measured `ns_per_group` (at least one; [`admit`] lets a
/// larger request into an empty queue).
pub fn capacity(max_queue_groups: usize, max_delay: Option<Duration>, ns_per_group: Option<f64>) -> usize {
    match (max_delay, ns_per_group) {
        (Some(delay), Some(cost)) if cost > 0.0 => {
            ((delay.as_nanos() as f64 / cost) as usize).clamp(1, max_queue_groups)
        }
        _ => max_queue_groups,
    }
}

/// Groups in the next batch: `max_batch`, or when other clients may be waiting (`shared`), no
/// more than the forward pass computes in `slice` at the measured `ns_per_group`, but at least
/// one group per compute thread (a one-group batch leaves the second thread idle).
/// A forward pass is not interrupted, so a short request that arrives during one waits for it:
/// the slice bounds that wait, at little cost in throughput where the cost per group hardly
/// falls with the batch size.
pub fn batch_limit(
    max_batch: usize,
    threads: usize,
    shared: bool,
    slice: Option<Duration>,
    ns_per_group: Option<f64>,
) -> usize {
    match (shared, slice, ns_per_group) {
        (true, Some(slice), Some(cost)) if cost > 0.0 => {
            ((slice.as_nanos() as f64 / cost) as usize).clamp(threads.clamp(1, max_batch), max_batch)
        }
        _ => max_batch,
    }
}

/// Length of the windows in which [`Pressure`] counts offered groups.
const PRESSURE_WINDOW: Duration = Duration::from_millis(100);
/// Time constant of its moving average, seconds: a burst of one window does not count as
/// overload, a flood of half a second does.
const PRESSURE_TAU_S: f64 = 0.5;
/// Offered load (1 = the engine busy all the time) above which the daemon counts as
/// overloaded, and below which it no longer does.
const PRESSURE_ENTER: f64 = 1.25;
const PRESSURE_LEAVE: f64 = 1.0;
/// Windows in a row whose every request waited longer than the target before its compute
/// started: a standing queue (CoDel's signal, Nichols and Jacobson 2012), half a second.
const STANDING_WINDOWS: u32 = 5;

/// Sustained overload: each window's offered groups per second times that window's compute
/// cost per group, as a moving average. (Averaging the rate and the cost apart and multiplying
/// them read 1.3 after the engine's speed changed under clients paced by their answers: the
/// two averages lag together.) A client that pipelines requests back to back offers at most
/// what the engine computes (a load near 1), so only clients offering more than the engine can
/// compute, for longer than a burst, make the daemon overloaded. The cost is
/// the window's compute time over the groups computed in it, not the serving loop's estimate
/// of the last few batches (one batch slowed by preemption or a page fault made a daemon at
/// 60 % of its capacity count as overloaded). A window's compute time is at most its length,
/// so while the engine computes what is offered the load stays near or below 1 however slow
/// single batches are.
///
/// Clients that wait for their answers before sending again never offer more than the engine
/// computes, however many there are: their flood shows as a standing queue instead. So the
/// daemon is also overloaded when, for five windows in a row (half a second), no request of
/// several clients started its compute within `target` of arriving (a burst leaves some request
/// that starts at once; a standing queue does not).
#[derive(Debug, Clone)]
pub struct Pressure {
    window_start: Instant,
    window_groups: u64,
    /// The shortest wait before compute of the requests that started in the window.
    window_min_wait: Option<Duration>,
    target: Duration,
    standing: u32,
    /// Groups computed and their compute time (ns) in the window.
    window_computed: (u64, u64),
    /// Compute cost per group, ns (for windows in which nothing finished computing).
    cost: Option<f64>,
    /// Moving average of each window's offered groups times that window's cost per group.
    load: f64,
    overloaded: bool,
}

impl Pressure {
    /// `target`: the longest wait before compute that is not a standing queue.
    pub fn new(now: Instant, target: Duration) -> Self {
        Self {
            window_start: now,
            window_groups: 0,
            window_min_wait: None,
            target,
            standing: 0,
            window_computed: (0, 0),
            cost: None,
            load: 0.0,
            overloaded: false,
        }
    }

    /// Counts the groups of a request taken in (admitted or not).
    pub fn offer(&mut self, groups: usize) {
        self.window_groups += groups as u64;
    }

    /// Takes back groups counted by [`Pressure::offer`] that validation rejected: they cost no
    /// compute, so a client sending invalid groups does not make the daemon look overloaded.
    pub fn withdraw(&mut self, groups: usize) {
        self.window_groups = self.window_groups.saturating_sub(groups as u64);
    }

    /// Counts the start of a request's compute after `wait` in the daemon, while several clients
    /// are served.
    pub fn started(&mut self, wait: Duration) {
        self.window_min_wait = Some(self.window_min_wait.map_or(wait, |w| w.min(wait)));
    }

    /// Counts a batch of `groups` computed in `ns` nanoseconds.
    pub fn computed(&mut self, groups: usize, ns: u64) {
        self.window_computed.0 += groups as u64;
        self.window_computed.1 += ns;
    }

    /// Closes the counting window if it is over and returns whether the daemon is overloaded.
    pub fn update(&mut self, now: Instant) -> bool {
        let dt = now.saturating_duration_since(self.window_start);
        if dt < PRESSURE_WINDOW {
            return self.overloaded;
        }
        let dt = dt.as_secs_f64();
        let alpha = 1.0 - (-dt / PRESSURE_TAU_S).exp();
        let (groups, ns) = std::mem::take(&mut self.window_computed);
        let window_cost = (groups > 0).then(|| ns as f64 / groups as f64);
        if let Some(cost) = window_cost {
            self.cost = Some(self.cost.map_or(cost, |c| c + alpha * (cost - c)));
        }
        // The window's own load, then averaged (see the type's doc).
        let offered = self.window_groups as f64 / dt;
        if let Some(cost) = window_cost.or(self.cost) {
            self.load += alpha * (offered * cost * 1e-9 - self.load);
        }
        self.window_start = now;
        self.window_groups = 0;
        // A window in which nothing started (one long batch) neither builds nor clears it.
        match self.window_min_wait.take() {
            Some(w) if w > self.target => self.standing = self.standing.saturating_add(1),
            Some(_) => self.standing = 0,
            None => {}
        }
        if self.cost.is_some() {
            let limit = if self.overloaded { PRESSURE_LEAVE } else { PRESSURE_ENTER };
            self.overloaded = self.load > limit || self.standing >= STANDING_WINDOWS;
        }
        self.overloaded
    }

    /// Whether the daemon counted as overloaded at the last closed window.
    pub fn overloaded(&self) -> bool {
        self.overloaded
    }

    /// The offered load, averaged over the last windows (1 = what the engine computes), once a
    /// cost per group is measured.
    pub fn load(&self) -> Option<f64> {
        self.cost.map(|_| self.load)
    }
}

/// A request's own budget (`budget_ns`, 0 = none).
pub fn budget(budget_ns: u64) -> Option<Duration> {
    (budget_ns > 0).then(|| Duration::from_nanos(budget_ns))
}

/// How long a request's groups may wait: its own budget (`budget_ns`, 0 = none) or the daemon's
/// maximum queueing delay, whichever is shorter.
pub fn deadline(budget_ns: u64, max_delay: Option<Duration>) -> Option<Duration> {
    match (budget(budget_ns), max_delay) {
        (Some(a), Some(b)) => Some(a.min(b)),
        (a, b) => a.or(b),
    }
}

/// Whether a request received at `received` has waited past its deadline at `now`.
pub fn expired(received: Instant, deadline: Option<Duration>, now: Instant) -> bool {
    deadline.is_some_and(|d| now.saturating_duration_since(received) > d)
}

/// Where a request stands in start-time fair queueing (SFQ, Goyal, Vin and Cheng 1996), in
/// groups of service: it starts when the virtual time reaches `start` and, once computed, its
/// client has received service up to `finish`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Tag {
    pub start: u64,
    pub finish: u64,
}

impl Tag {
    /// The tag of a request of `groups` admitted at `virtual_time`, after its client's queued
    /// request that finishes last (`client_finish`): a client is never ahead of the others by
    /// more than what it has queued, and a client that was idle starts at the current time.
    pub fn new(virtual_time: u64, client_finish: Option<u64>, groups: usize) -> Self {
        let start = client_finish.map_or(virtual_time, |f| f.max(virtual_time));
        Self { start, finish: start + groups as u64 }
    }
}

/// A queued request as the batch former sees it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Candidate {
    /// Where the request lives in the queue.
    pub slot: usize,
    /// Arrival order.
    pub seq: u64,
    /// Its SFQ start tag.
    pub start: u64,
    /// Groups still waiting for compute.
    pub pending: usize,
}

/// `groups` of the request in `slot` go into the batch (its oldest pending ones).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Take {
    pub slot: usize,
    pub groups: usize,
}

/// Forms the next batch of at most `max_batch` groups into `out` (cleared first) and returns
/// the start tag of the first request served: the new virtual time.
///
/// Requests are served whole in the order of their start tags (fewest pending groups first
/// among equal tags, then arrival), so under overload requests finish one after another instead
/// of all advancing together and all finishing late, while a client with little queued work
/// gets the smallest tag and goes into the next batch beside a flooder. `candidates` is
/// reordered; nothing allocates when `out` has the capacity of the queue.
pub fn plan_batch(candidates: &mut [Candidate], max_batch: usize, out: &mut Vec<Take>) -> Option<u64> {
    out.clear();
    candidates.sort_unstable_by_key(|c| (c.start, c.pending, c.seq));
    let mut room = max_batch;
    let mut first = None;
    for c in candidates.iter().filter(|c| c.pending > 0) {
        if room == 0 {
            break;
        }
        let groups = c.pending.min(room);
        room -= groups;
        out.push(Take { slot: c.slot, groups });
        first.get_or_insert(c.start);
    }
    first
}

#[cfg(test)]
mod tests {
    use super::*;

    fn load(client: u128, queued: usize) -> ClientLoad {
        ClientLoad { client, queued }
    }

    #[test]
    fn admits_while_there_is_room() {
        assert_eq!(admit(&[], 1, 64, 64), Admission::Admit);
        assert_eq!(admit(&[load(1, 32)], 2, 32, 64), Admission::Admit);
        assert_eq!(admit(&[load(1, 32)], 2, 33, 64), Admission::Overloaded);
    }

    #[test]
    fn a_flooder_is_pushed_back_to_its_share() {
        // One client filled the whole queue; a newcomer under its share evicts the flooder.
        assert_eq!(admit(&[load(1, 256)], 2, 1, 256), Admission::Evict(1));
        // The flooder itself gets nothing more.
        assert_eq!(admit(&[load(1, 256)], 1, 1, 256), Admission::Overloaded);
        // Two clients at their share: a third one takes from the heavier of them.
        assert_eq!(admit(&[load(1, 100), load(2, 156)], 3, 10, 256), Admission::Evict(2));
        // A request larger than the newcomer's share is refused instead.
        assert_eq!(admit(&[load(1, 100), load(2, 156)], 3, 90, 256), Admission::Overloaded);
    }

    #[test]
    fn clients_under_their_share_are_not_evicted() {
        // Shares are 64 each; client 3 already holds its share.
        assert_eq!(
            admit(&[load(1, 64), load(2, 64), load(3, 64), load(4, 64)], 3, 1, 256),
            Admission::Overloaded
        );
    }

    #[test]
    fn capacity_follows_the_delay_budget() {
        let delay = Some(Duration::from_millis(100));
        // 1 ms per group: 100 groups fit in 100 ms.
        assert_eq!(capacity(512, delay, Some(1e6)), 100);
        // Slow: never below one group; fast: never above max_queue_groups.
        assert_eq!(capacity(512, delay, Some(1e9)), 1);
        assert_eq!(capacity(512, delay, Some(1e3)), 512);
        // Not measured yet, or no delay limit.
        assert_eq!(capacity(512, delay, None), 512);
        assert_eq!(capacity(512, None, Some(1e6)), 512);
        // A queue smaller than a request still takes one when it is empty, and only then.
        assert_eq!(admit(&[], 1, 64, 20), Admission::Admit);
        assert_eq!(admit(&[load(2, 1)], 1, 64, 20), Admission::Overloaded);
    }

    #[test]
    fn batches_are_sliced_only_when_shared() {
        let slice = Some(Duration::from_millis(10));
        // 1 ms per group: 10 groups fit a 10 ms slice.
        assert_eq!(batch_limit(64, 1, true, slice, Some(1e6)), 10);
        assert_eq!(batch_limit(64, 1, false, slice, Some(1e6)), 64);
        assert_eq!(batch_limit(64, 1, true, slice, Some(1e8)), 1);
        assert_eq!(batch_limit(64, 1, true, slice, Some(1e3)), 64);
        assert_eq!(batch_limit(64, 1, true, None, Some(1e6)), 64);
        assert_eq!(batch_limit(64, 1, true, slice, None), 64);
        // Two compute threads get at least a group each; never more than max_batch.
        assert_eq!(batch_limit(64, 2, true, slice, Some(1e8)), 2);
        assert_eq!(batch_limit(64, 2, true, slice, Some(1e6)), 10);
        assert_eq!(batch_limit(1, 2, true, slice, Some(1e8)), 1);
    }

    #[test]
    fn deadline_is_the_shorter_of_budget_and_daemon_limit() {
        let daemon = Some(Duration::from_millis(100));
        assert_eq!(deadline(0, daemon), daemon);
        assert_eq!(deadline(5_000_000, daemon), Some(Duration::from_millis(5)));
        assert_eq!(deadline(500_000_000, daemon), daemon);
        assert_eq!(deadline(0, None), None);
        assert_eq!(deadline(7, None), Some(Duration::from_nanos(7)));
        let t0 = Instant::now();
        let later = t0 + Duration::from_millis(101);
        assert!(expired(t0, daemon, later));
        assert!(!expired(t0, daemon, t0 + Duration::from_millis(100)));
        assert!(!expired(t0, None, later));
        // A clock read before `received` (another thread's instant) is not an expiry.
        assert!(!expired(later, daemon, t0));
    }

    /// Requests of one valid group and 31 invalid ones, as fast as the engine computes the valid
    /// ones: the invalid groups cost nothing, so this is not overload.
    #[test]
    fn invalid_groups_are_not_offered_load() {
        let t0 = Instant::now();
        let ms = 1_000_000;
        let mut p = Pressure::new(t0, Duration::from_millis(20));
        for w in 1..=20u64 {
            for _ in 0..100 {
                p.offer(32);
                p.withdraw(31);
            }
            p.computed(100, 100 * ms);
            assert!(!p.update(t0 + Duration::from_millis(100 * w)), "window {w}: load {:?}", p.load());
        }
        assert!(p.load().is_some_and(|l| l <= 1.0), "{:?}", p.load());
    }

    /// Clients paced by their answers while the engine is three times slower for 2 s (the
    /// machine busy), then fast again: every window's load is 1, so this is never overload (the
    /// product of an averaged rate and an averaged cost read 1.3 after the change of speed, and
    /// serve.rs's four closed-loop clients got `overloaded` answers in CI).
    #[test]
    fn a_change_of_engine_speed_is_not_overload() {
        let t0 = Instant::now();
        let mut p = Pressure::new(t0, Duration::from_millis(20));
        for w in 1..=60u64 {
            let (groups, ns_each) = if w <= 20 { (33, 3_000_000) } else { (100, 1_000_000) };
            p.offer(groups);
            p.computed(groups, groups as u64 * ns_each);
            assert!(!p.update(t0 + Duration::from_millis(100 * w)), "window {w}: load {:?}", p.load());
        }
    }

    #[test]
    fn pressure_needs_a_sustained_flood_and_ends_with_it() {
        let t0 = Instant::now();
        let at = |ms: u64| t0 + Duration::from_millis(ms);
        // 1 ms per group: 1,000 groups a second keep the engine busy.
        let ms = 1_000_000;
        let mut p = Pressure::new(t0, Duration::from_millis(20));
        // One burst of 300 groups (three times what a window can compute) is not overload.
        p.offer(300);
        p.computed(100, 100 * ms);
        assert!(!p.update(at(100)));
        p.computed(100, 100 * ms);
        assert!(!p.update(at(200)));
        // Nor is a steady offer of what the engine computes (a pipelining client).
        let mut steady = Pressure::new(t0, Duration::from_millis(20));
        for w in 1..=50 {
            steady.offer(100);
            steady.computed(100, 100 * ms);
            assert!(!steady.update(at(100 * w)), "window {w}");
        }
        let load = steady.load().expect("measured");
        assert!((0.95..=1.0).contains(&load), "{load}");
        // Four times that, for half a second, is; it ends a second or two after the flood.
        let (mut entered, mut left) = (None, None);
        for w in 1..=60u64 {
            if w <= 30 {
                p.offer(400);
            }
            p.computed(100, 100 * ms);
            let over = p.update(at(200 + 100 * w));
            if over && entered.is_none() {
                entered = Some(w);
            }
            if !over && entered.is_some() && left.is_none() {
                left = Some(w);
            }
        }
        assert!(entered.is_some_and(|w| (2..=5).contains(&w)), "entered at window {entered:?}");
        assert!(left.is_some_and(|w| (31..=50).contains(&w)), "left at window {left:?}");
        // Without a measured cost nothing counts as overload; a window not yet over changes nothing.
        let mut unmeasured = Pressure::new(t0, Duration::from_millis(20));
        unmeasured.offer(1_000_000);
        assert!(!unmeasured.update(at(100)));
        assert!(!p.update(at(6_250)));
    }

    #[test]
    fn one_slow_window_is_not_overload() {
        let t0 = Instant::now();
        let at = |ms: u64| t0 + Duration::from_millis(ms);
        let ms = 1_000_000;
        // 60 groups per 100 ms window at 1 ms each: 60 % of the capacity, for 5 s ...
        let mut p = Pressure::new(t0, Duration::from_millis(20));
        for w in 1..=50 {
            p.offer(60);
            // ... with two windows in which preemption kept the engine busy all the time.
            p.computed(60, if w == 25 || w == 26 { 100 * ms } else { 60 * ms });
            assert!(!p.update(at(100 * w)), "window {w}: load {:?}", p.load());
        }
        let load = p.load().expect("measured");
        assert!((0.55..=0.65).contains(&load), "{load}");
    }

    #[test]
    fn a_standing_queue_is_overload_and_a_burst_is_not() {
        let t0 = Instant::now();
        let at = |ms: u64| t0 + Duration::from_millis(ms);
        let ms = 1_000_000;
        let wait = Duration::from_millis;
        // Four clients waiting for their answers: 90 % busy, every request waits 90 ms.
        let mut p = Pressure::new(t0, wait(20));
        let mut entered = None;
        for w in 1..=10 {
            p.offer(90);
            p.computed(90, 90 * ms);
            p.started(wait(90));
            p.started(wait(85));
            if p.update(at(100 * w)) && entered.is_none() {
                entered = Some(w);
            }
        }
        assert_eq!(entered, Some(5), "load {:?}", p.load());
        // Bursts: most requests wait, but one in every window starts at once.
        let mut b = Pressure::new(t0, wait(20));
        for w in 1..=50 {
            b.offer(60);
            b.computed(60, 60 * ms);
            b.started(wait(45));
            b.started(wait(2));
            assert!(!b.update(at(100 * w)), "window {w}");
        }
        // Windows without a start (one long batch) leave the count as it was.
        let mut l = Pressure::new(t0, wait(20));
        for w in 1..=20 {
            l.computed(10, 10 * ms);
            if w % 2 == 1 {
                l.started(wait(50));
            }
            let over = l.update(at(100 * w));
            assert_eq!(over, w >= 9, "window {w}");
        }
    }

    fn cand(slot: usize, seq: u64, start: u64, pending: usize) -> Candidate {
        Candidate { slot, seq, start, pending }
    }

    fn plan(cands: &mut [Candidate], max_batch: usize) -> (Vec<Take>, Option<u64>) {
        let mut out = Vec::new();
        let first = plan_batch(cands, max_batch, &mut out);
        (out, first)
    }

    /// Admits requests of (client, groups) in order at virtual time 0, the way the queue tags
    /// them, and returns their tags.
    fn admit_all(requests: &[(u128, usize)]) -> Vec<Tag> {
        let mut tags: Vec<(u128, Tag)> = Vec::new();
        for &(client, groups) in requests {
            let last = tags.iter().filter(|(c, _)| *c == client).map(|(_, t)| t.finish).max();
            tags.push((client, Tag::new(0, last, groups)));
        }
        tags.into_iter().map(|(_, t)| t).collect()
    }

    #[test]
    fn tags_follow_the_client_and_the_virtual_time() {
        assert_eq!(Tag::new(10, None, 4), Tag { start: 10, finish: 14 });
        assert_eq!(Tag::new(10, Some(30), 4), Tag { start: 30, finish: 34 });
        // A client whose queued work finished in the past starts now, with no credit saved up.
        assert_eq!(Tag::new(10, Some(3), 4), Tag { start: 10, finish: 14 });
    }

    #[test]
    fn light_client_gets_into_the_next_batch_beside_a_flooder() {
        // Client 1 floods with four 64-group requests that arrived first; client 2 sends 1 group.
        let tags = admit_all(&[(1, 64), (1, 64), (1, 64), (1, 64), (2, 1)]);
        let mut cands: Vec<Candidate> = tags
            .iter()
            .enumerate()
            .map(|(i, t)| cand(i, i as u64, t.start, (t.finish - t.start) as usize))
            .collect();
        let (takes, first) = plan(&mut cands, 64);
        assert_eq!(takes, vec![Take { slot: 4, groups: 1 }, Take { slot: 0, groups: 63 }]);
        assert_eq!(first, Some(0));
    }

    #[test]
    fn requests_finish_one_after_another_under_overload() {
        // Four clients with two 32-group requests each and batches of 8: the first request of
        // every client is finished before any second one starts, and the batch former stays on
        // one request until it is done instead of advancing all of them.
        let requests: Vec<(u128, usize)> = (0..8).map(|i| (i % 4, 32)).collect();
        let tags = admit_all(&requests);
        let mut pending: Vec<usize> = vec![32; 8];
        let mut finished = Vec::new();
        while pending.iter().any(|&p| p > 0) {
            let mut cands: Vec<Candidate> = (0..8)
                .filter(|&i| pending[i] > 0)
                .map(|i| cand(i, i as u64, tags[i].start, pending[i]))
                .collect();
            let (takes, _) = plan(&mut cands, 8);
            assert_eq!(takes.len(), 1, "one request at a time: {takes:?}");
            pending[takes[0].slot] -= takes[0].groups;
            if pending[takes[0].slot] == 0 {
                finished.push(takes[0].slot);
            }
        }
        assert_eq!(finished, vec![0, 1, 2, 3, 4, 5, 6, 7]);
    }

    #[test]
    fn a_flooder_gets_its_share_not_its_backlog() {
        // Client 1 has queued 4 x 32 groups, client 2 arrives with 2 x 8 later: both of client
        // 2's requests go before client 1's second.
        let tags = admit_all(&[(1, 32), (1, 32), (1, 32), (1, 32), (2, 8), (2, 8)]);
        let order: Vec<u64> = {
            let mut idx: Vec<usize> = (0..6).collect();
            idx.sort_by_key(|&i| (tags[i].start, tags[i].finish - tags[i].start, i));
            idx.into_iter().map(|i| i as u64).collect()
        };
        assert_eq!(order, vec![4, 0, 5, 1, 2, 3]);
    }

    #[test]
    fn batch_is_filled_and_bounded() {
        let mut cands = [cand(0, 0, 0, 3), cand(1, 1, 0, 100)];
        let (takes, first) = plan(&mut cands, 64);
        assert_eq!(takes, vec![Take { slot: 0, groups: 3 }, Take { slot: 1, groups: 61 }]);
        assert_eq!(first, Some(0));
        let mut few = [cand(0, 0, 7, 2)];
        assert_eq!(plan(&mut few, 64), (vec![Take { slot: 0, groups: 2 }], Some(7)));
        assert_eq!(plan(&mut [cand(0, 0, 0, 0)], 64), (vec![], None));
        assert_eq!(plan(&mut [cand(0, 0, 0, 5)], 0), (vec![], None));
    }

    #[test]
    fn arrival_order_breaks_ties() {
        let mut cands = [cand(5, 9, 0, 4), cand(2, 3, 0, 4)];
        let (takes, _) = plan(&mut cands, 6);
        assert_eq!(takes, vec![Take { slot: 2, groups: 4 }, Take { slot: 5, groups: 2 }]);
    }
}
