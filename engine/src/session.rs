//! A [`Session`]: staged inputs and answers for `max_batch` groups, the scratch of each compute
//! thread, and the optional second compute thread. Nothing is allocated after construction.

use std::sync::Arc;

use lanecast_model::config::{N_MODES, N_NODES};
use lanecast_model::fusion::M_CHANNELS;
use lanecast_model::graph::Adj;
use lanecast_model::NodeState;
use lanecast_vocab::VehicleClass;
use parking_lot::{Condvar, Mutex};

use crate::error::{EngineError, Result};
use crate::forward::Scratch;
use crate::network::{Network, PASSES};
use crate::GroupOutput;

const N: usize = N_NODES;

/// How a [`Session`] is sized and run.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct SessionOptions {
    /// Most groups one [`Session::run`] takes; answers and staging are preallocated for it.
    pub max_batch: usize,
    /// Compute threads: 1, or 2 (the calling thread and one worker, each on half the groups).
    pub threads: usize,
    /// Groups per forward chunk (the scratch holds one chunk per thread); `None`: 4.
    pub chunk: Option<usize>,
    /// Pin the worker thread (threads = 2) to this CPU.
    pub worker_cpu: Option<usize>,
}

impl Default for SessionOptions {
    fn default() -> Self {
        Self { max_batch: 64, threads: 1, chunk: None, worker_cpu: None }
    }
}

/// Staged inputs of `max_batch` groups.
#[derive(Debug)]
pub(crate) struct Staged {
    t: usize,
    f: usize,
    history: Vec<[NodeState; N]>,
    over: Vec<[f32; M_CHANNELS]>,
    has_over: Vec<bool>,
    /// Group `i` passed [`Staged::validate`] and has not been staged again since.
    checked: Vec<bool>,
}

impl Staged {
    pub(crate) fn history(&self, i: usize) -> &[[NodeState; N]] {
        &self.history[i * self.t..(i + 1) * self.t]
    }

    pub(crate) fn intention_override(&self, i: usize) -> Option<&[[f32; M_CHANNELS]]> {
        self.has_over[i].then(|| &self.over[i * self.f..(i + 1) * self.f])
    }

    fn validate(&self, i: usize) -> Result<()> {
        let err = |m: String| Err(EngineError::Input(format!("group {i}: {m}")));
        for (t, step) in self.history(i).iter().enumerate() {
            for (n, node) in step.iter().enumerate() {
                if VehicleClass::from_index(node.class).is_none() {
                    return err(format!("step {t} node {n}: vehicle class {} is not 0, 1 or 2", node.class));
                }
                let finite = node.pos.is_finite() && node.vel.is_finite();
                if node.present && !finite {
                    return err(format!("step {t} node {n}: non-finite position or velocity"));
                }
            }
        }
        Ok(())
    }

    /// [`Staged::validate`], once per staging of group `i`.
    fn check(&mut self, i: usize) -> Result<()> {
        if !self.checked[i] {
            self.validate(i)?;
            self.checked[i] = true;
        }
        Ok(())
    }
}

/// Where one group is staged: fill its history (and optionally an intention override).
#[derive(Debug)]
pub struct StagedGroup<'a> {
    history: &'a mut [[NodeState; N]],
    over: &'a mut [[f32; M_CHANNELS]],
    has_over: &'a mut bool,
}

impl StagedGroup<'_> {
    /// The `t_hist` steps, oldest first, target-at-T frame (absent nodes: `NodeState::default()`).
    pub fn history_mut(&mut self) -> &mut [[NodeState; N]] {
        self.history
    }

    /// Sets the what-if intentions of the fused pass: `f_fut` steps each.
    pub fn set_override(&mut self, lateral: &[[f32; 3]], longitudinal: &[[f32; 3]]) -> Result<()> {
        let f = self.over.len();
        for (name, v) in [("lateral", lateral), ("longitudinal", longitudinal)] {
            if v.len() != f {
                return Err(EngineError::Input(format!(
                    "{name} override has {} steps, the model needs f_fut = {f}",
                    v.len()
                )));
            }
            if v.iter().flatten().any(|x| !x.is_finite() || *x < 0.0) {
                return Err(EngineError::Input(format!(
                    "{name} override holds negative or non-finite probabilities"
                )));
            }
        }
        for (dst, (a, b)) in self.over.iter_mut().zip(lateral.iter().zip(longitudinal)) {
            *dst = [a[0], a[1], a[2], b[0], b[1], b[2]];
        }
        *self.has_over = true;
        Ok(())
    }

    /// No override: the fused pass uses the predicted intentions.
    pub fn clear_override(&mut self) {
        *self.has_over = false;
    }
}

/// The answers of `max_batch` groups.
#[derive(Debug)]
pub(crate) struct Outputs {
    lateral: Vec<[f32; 3]>,
    longitudinal: Vec<[f32; 3]>,
    passes: Vec<[f32; 5]>,
    mode_probability: Vec<[f32; N_MODES]>,
    future_states: Vec<[[f32; 4]; N]>,
    interaction_history: Vec<Adj>,
    interaction_future: Vec<Adj>,
}

/// Mutable answers of a contiguous range of groups (index 0 = the range's first group).
#[derive(Debug)]
pub(crate) struct OutView<'a> {
    pub lateral: &'a mut [[f32; 3]],
    pub longitudinal: &'a mut [[f32; 3]],
    pub passes: &'a mut [[f32; 5]],
    pub mode_probability: &'a mut [[f32; N_MODES]],
    pub future_states: &'a mut [[[f32; 4]; N]],
    pub interaction_history: &'a mut [Adj],
    pub interaction_future: &'a mut [Adj],
}

impl Outputs {
    fn new(max_batch: usize, f: usize) -> Self {
        Self {
            lateral: vec![[0.0; 3]; max_batch * f],
            longitudinal: vec![[0.0; 3]; max_batch * f],
            passes: vec![[0.0; 5]; max_batch * PASSES * f],
            mode_probability: vec![[0.0; N_MODES]; max_batch],
            future_states: vec![[[0.0; 4]; N]; max_batch * f],
            interaction_history: vec![[[0.0; N]; N]; max_batch],
            interaction_future: vec![[[0.0; N]; N]; max_batch],
        }
    }

    fn view(&mut self, f: usize, n: usize) -> OutView<'_> {
        OutView {
            lateral: &mut self.lateral[..n * f],
            longitudinal: &mut self.longitudinal[..n * f],
            passes: &mut self.passes[..n * PASSES * f],
            mode_probability: &mut self.mode_probability[..n],
            future_states: &mut self.future_states[..n * f],
            interaction_history: &mut self.interaction_history[..n],
            interaction_future: &mut self.interaction_future[..n],
        }
    }
}

impl<'a> OutView<'a> {
    /// Splits into groups `..at` and `at..`.
    fn split(self, f: usize, at: usize) -> (OutView<'a>, OutView<'a>) {
        let (a0, b0) = self.lateral.split_at_mut(at * f);
        let (a1, b1) = self.longitudinal.split_at_mut(at * f);
        let (a2, b2) = self.passes.split_at_mut(at * PASSES * f);
        let (a3, b3) = self.mode_probability.split_at_mut(at);
        let (a4, b4) = self.future_states.split_at_mut(at * f);
        let (a5, b5) = self.interaction_history.split_at_mut(at);
        let (a6, b6) = self.interaction_future.split_at_mut(at);
        (
            OutView {
                lateral: a0,
                longitudinal: a1,
                passes: a2,
                mode_probability: a3,
                future_states: a4,
                interaction_history: a5,
                interaction_future: a6,
            },
            OutView {
                lateral: b0,
                longitudinal: b1,
                passes: b2,
                mode_probability: b3,
                future_states: b4,
                interaction_history: b5,
                interaction_future: b6,
            },
        )
    }
}

/// Runs groups `first..first + n` in chunks of the scratch's capacity.
fn run_range(
    net: &Network,
    scratch: &mut Scratch,
    staged: &Staged,
    first: usize,
    n: usize,
    out: OutView,
    graph: bool,
) {
    let f = net.cfg.f_fut;
    let mut rest = out;
    let mut done = 0;
    while done < n {
        let g = scratch.capacity().min(n - done);
        let (mut head, tail) = rest.split(f, g);
        net.run_chunk(scratch, staged, first + done, g, &mut head, graph);
        rest = tail;
        done += g;
    }
}

/// A batch for the worker: pointers into the session, valid until the session has waited for
/// the job (the session does not touch them, or return, before that).
struct Job {
    net: *const Network,
    staged: *const Staged,
    out: OutView<'static>,
    first: usize,
    n: usize,
    graph: bool,
}

// SAFETY: the pointees are Sync (read-only during the job) and `out` is disjoint from every
// slice the submitting thread uses until it has waited for the job.
unsafe impl Send for Job {}

#[derive(Default)]
struct WorkerState {
    job: Option<Job>,
    done: bool,
    failed: bool,
    quit: bool,
}

#[derive(Default)]
struct Shared {
    state: Mutex<WorkerState>,
    cv: Condvar,
}

struct Worker {
    shared: Arc<Shared>,
    handle: Option<std::thread::JoinHandle<()>>,
}

impl Worker {
    fn spawn(net: Arc<Network>, chunk: usize, cpu: Option<usize>) -> Result<Self> {
        let shared = Arc::new(Shared::default());
        let theirs = Arc::clone(&shared);
        let (pinned_tx, pinned) = std::sync::mpsc::channel();
        let handle = std::thread::Builder::new()
            .name("lanecast-compute".into())
            .spawn(move || {
                let pin = cpu.map_or(Ok(()), crate::pin_current_thread);
                let failed = pin.is_err();
                let _ = pinned_tx.send(pin);
                if !failed {
                    let mut scratch = Scratch::new(&net, chunk);
                    worker_loop(&theirs, &mut scratch);
                }
            })
            .map_err(|e| EngineError::Worker(format!("cannot start the compute thread: {e}")))?;
        let pin = pinned
            .recv()
            .unwrap_or_else(|_| Err(EngineError::Worker("the compute thread died at start".into())));
        if let Err(e) = pin {
            let _ = handle.join();
            return Err(e);
        }
        Ok(Self { shared, handle: Some(handle) })
    }

    fn submit(&self, job: Job) {
        let mut st = self.shared.state.lock();
        st.job = Some(job);
        st.done = false;
        self.shared.cv.notify_all();
    }

    fn wait(&self) -> Result<()> {
        let mut st = self.shared.state.lock();
        while !st.done && !st.quit {
            self.shared.cv.wait(&mut st);
        }
        if st.failed || st.quit {
            return Err(EngineError::Worker("the compute thread panicked".into()));
        }
        Ok(())
    }
}

fn worker_loop(shared: &Shared, scratch: &mut Scratch) {
    loop {
        let job = {
            let mut st = shared.state.lock();
            loop {
                if st.quit {
                    return;
                }
                if let Some(job) = st.job.take() {
                    break job;
                }
                shared.cv.wait(&mut st);
            }
        };
        let Job { net, staged, out, first, n, graph } = job;
        let ok = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
            // SAFETY: see `Job`.
            let (net, staged) = unsafe { (&*net, &*staged) };
            run_range(net, scratch, staged, first, n, out, graph);
        }))
        .is_ok();
        let mut st = shared.state.lock();
        st.done = true;
        st.failed = !ok;
        shared.cv.notify_all();
        if !ok {
            st.quit = true;
        }
    }
}

impl Drop for Worker {
    fn drop(&mut self) {
        self.shared.state.lock().quit = true;
        self.shared.cv.notify_all();
        if let Some(h) = self.handle.take() {
            let _ = h.join();
        }
    }
}

/// Inputs, answers and scratch for up to `max_batch` groups on one packed [`Network`].
pub struct Session {
    net: Arc<Network>,
    max_batch: usize,
    staged: Staged,
    out: Outputs,
    scratch: Scratch,
    worker: Option<Worker>,
    last_run: usize,
}

impl std::fmt::Debug for Session {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Session")
            .field("max_batch", &self.max_batch)
            .field("chunk", &self.scratch.capacity())
            .field("threads", &(1 + usize::from(self.worker.is_some())))
            .finish_non_exhaustive()
    }
}

/// Groups per chunk when the options do not say, for both presets. Larger chunks give the
/// kernels more rows but push the decoder's buffers (250 rows per group) out of L2: on the Zen 4
/// VM of 2026-12-21 the small network took 12.0 ms at batch 32 in chunks of 4 against 15.4 in
/// chunks of 16, and the paper's was within noise from 1 to 8 (`CHUNK=n profile_forward`).
const DEFAULT_CHUNK: usize = 4;

impl Session {
    /// Allocates everything `opts` asks for (and starts the worker thread for `threads = 2`).
    pub fn new(net: Arc<Network>, opts: &SessionOptions) -> Result<Self> {
        if opts.max_batch == 0 {
            return Err(EngineError::Input("max_batch must be at least 1".into()));
        }
        if !(1..=2).contains(&opts.threads) {
            return Err(EngineError::Unsupported(format!(
                "{} compute threads: the engine runs on 1 or 2 (this machine class has 2 cores)",
                opts.threads
            )));
        }
        let per_thread = opts.max_batch.div_ceil(opts.threads);
        let chunk = opts.chunk.unwrap_or(DEFAULT_CHUNK).clamp(1, per_thread);
        let (t, f) = (net.cfg.t_hist, net.cfg.f_fut);
        let worker = if opts.threads == 2 {
            Some(Worker::spawn(Arc::clone(&net), chunk, opts.worker_cpu)?)
        } else {
            None
        };
        Ok(Self {
            staged: Staged {
                t,
                f,
                history: vec![[NodeState::default(); N]; opts.max_batch * t],
                over: vec![[0.0; M_CHANNELS]; opts.max_batch * f],
                has_over: vec![false; opts.max_batch],
                checked: vec![false; opts.max_batch],
            },
            out: Outputs::new(opts.max_batch, f),
            scratch: Scratch::new(&net, chunk),
            worker,
            max_batch: opts.max_batch,
            last_run: 0,
            net,
        })
    }

    /// The network.
    pub fn network(&self) -> &Arc<Network> {
        &self.net
    }

    /// Most groups per [`Session::run`].
    pub fn max_batch(&self) -> usize {
        self.max_batch
    }

    /// Where group `i` (< `max_batch`) is staged for the next [`Session::run`].
    pub fn stage(&mut self, i: usize) -> Result<StagedGroup<'_>> {
        if i >= self.max_batch {
            return Err(EngineError::BatchTooLarge { got: i + 1, max: self.max_batch });
        }
        let (t, f) = (self.staged.t, self.staged.f);
        self.staged.checked[i] = false;
        Ok(StagedGroup {
            history: &mut self.staged.history[i * t..(i + 1) * t],
            over: &mut self.staged.over[i * f..(i + 1) * f],
            has_over: &mut self.staged.has_over[i],
        })
    }

    /// Stages a [`lanecast_model::GroupInput`] as group `i`.
    pub fn stage_input(&mut self, i: usize, input: &lanecast_model::GroupInput) -> Result<()> {
        let t = self.staged.t;
        if input.history.len() != t {
            return Err(EngineError::Input(format!(
                "history has {} steps, the model needs t_hist = {t}",
                input.history.len()
            )));
        }
        let mut slot = self.stage(i)?;
        slot.history_mut().copy_from_slice(&input.history);
        match &input.intention_override {
            Some(o) => slot.set_override(&o.lateral, &o.longitudinal),
            None => {
                slot.clear_override();
                Ok(())
            }
        }
    }

    /// Checks staged group `i` as [`Session::run`] will (known classes, finite positions and
    /// velocities), so a caller can answer a group that fails alone instead of failing its batch.
    /// A group that passes is not checked again by the run, unless it is staged anew.
    pub fn check_staged(&mut self, i: usize) -> Result<()> {
        if i >= self.max_batch {
            return Err(EngineError::BatchTooLarge { got: i + 1, max: self.max_batch });
        }
        self.staged.check(i)
    }

    /// Runs the network on staged groups `0..n`; their answers are then [`Session::output`].
    pub fn run(&mut self, n: usize) -> Result<()> {
        self.run_inner(n, true)
    }

    /// The region ONNX Runtime's reference is timed on: the network on staged groups with the
    /// supports of the previous run (no graph construction, no interaction weights). For
    /// benchmarks; the answers are those of a stale graph.
    pub fn run_network_only(&mut self, n: usize) -> Result<()> {
        self.run_inner(n, false)
    }

    fn run_inner(&mut self, n: usize, graph: bool) -> Result<()> {
        if n > self.max_batch {
            return Err(EngineError::BatchTooLarge { got: n, max: self.max_batch });
        }
        self.last_run = 0;
        for i in 0..n {
            self.staged.check(i)?;
        }
        if n == 0 {
            return Ok(());
        }
        let f = self.net.cfg.f_fut;
        let view = self.out.view(f, n);
        match &self.worker {
            Some(worker) if n >= 2 => {
                let mine = n.div_ceil(2);
                let (head, tail) = view.split(f, mine);
                // SAFETY: the worker only uses `tail` until `wait` returns below, and this
                // function neither touches it nor returns before that (see `Job`).
                let tail: OutView<'static> = unsafe { std::mem::transmute(tail) };
                worker.submit(Job {
                    net: &*self.net,
                    staged: &self.staged,
                    out: tail,
                    first: mine,
                    n: n - mine,
                    graph,
                });
                let (net, scratch, staged) = (&self.net, &mut self.scratch, &self.staged);
                let mine_done = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
                    run_range(net, scratch, staged, 0, mine, head, graph);
                }));
                let theirs = worker.wait();
                if let Err(panic) = mine_done {
                    std::panic::resume_unwind(panic);
                }
                theirs?;
            }
            _ => run_range(&self.net, &mut self.scratch, &self.staged, 0, n, view, graph),
        }
        self.last_run = n;
        Ok(())
    }

    /// The answer of group `i` of the last [`Session::run`].
    pub fn output(&self, i: usize) -> Option<GroupOutput<'_>> {
        if i >= self.last_run {
            return None;
        }
        let f = self.net.cfg.f_fut;
        let future =
            if self.net.future.is_some() { &self.out.future_states[i * f..(i + 1) * f] } else { &[] };
        Some(GroupOutput {
            lateral: &self.out.lateral[i * f..(i + 1) * f],
            longitudinal: &self.out.longitudinal[i * f..(i + 1) * f],
            passes: &self.out.passes[i * PASSES * f..(i + 1) * PASSES * f],
            mode_probability: &self.out.mode_probability[i],
            future_states: future,
            interaction_history: &self.out.interaction_history[i],
            interaction_future: &self.out.interaction_future[i],
        })
    }
}
