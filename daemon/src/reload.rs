//! Hot reload: SIGHUP, or a notification on [`reload_service_name`] (`lanecast reload`), loads
//! the configured weights file again on the reload thread, which validates it completely
//! (parse, packed network, a self-check forward pass, the same history/future/sample period as
//! the serving model) and only then offers the ready [`Engine`] to the serving thread. That
//! thread swaps it in between batches without waiting (a `try_lock`) and hands the old engine
//! back to be dropped here, so it never blocks on a reload nor frees a model. A bad file keeps
//! the old model serving; the reason goes to the log and to the status record.

use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use iceoryx2::node::NodeBuilder;
use iceoryx2::port::listener::ListenerWaitError;
use iceoryx2::prelude::*;
use lanecast_schema::protocol::{reload_service_name, DaemonStatus, Ipc, StatusText};
use lanecast_schema::ModelLimits;
use parking_lot::Mutex;
use tracing::{info, warn};

use crate::engine::{Engine, EngineOptions};

/// How often the reload thread looks at the SIGHUP flag, the stop flag and retired engines.
const POLL: Duration = Duration::from_millis(50);
/// Processes that may hold a notifier on the reload service at once.
const MAX_RELOADERS: usize = 8;

/// What the reload thread and the serving thread share.
#[derive(Debug, Default)]
struct Shared {
    /// A validated engine waiting to be swapped in.
    ready: Option<Engine>,
    /// The engine the serving thread swapped out, to be dropped off the serving thread.
    retired: Option<Engine>,
    failures: u64,
    last_error: StatusText,
}

/// The serving thread's end: swaps a ready engine in, copies the reload outcome into the
/// status record. Neither waits for the reload thread.
#[derive(Debug, Clone)]
pub struct ReloadSlot(Arc<Mutex<Shared>>);

impl ReloadSlot {
    /// Swaps a validated engine into `engine` if one is ready (and the last retired one is
    /// gone); true when it did. Never blocks, never allocates or frees.
    pub fn swap_into(&self, engine: &mut Engine) -> bool {
        let Some(mut shared) = self.0.try_lock() else { return false };
        if shared.retired.is_some() {
            return false;
        }
        let Some(new) = shared.ready.take() else { return false };
        shared.retired = Some(std::mem::replace(engine, new));
        true
    }

    /// Copies the failure count and the last error into `status` (skipped if contended).
    pub fn report(&self, status: &mut DaemonStatus) {
        if let Some(shared) = self.0.try_lock() {
            status.reload_failures = shared.failures;
            status.last_reload_error = shared.last_error;
        }
    }
}

/// The reload thread; stops when dropped.
#[derive(Debug)]
pub struct Reloader {
    slot: ReloadSlot,
    stop: Arc<AtomicBool>,
    thread: Option<std::thread::JoinHandle<()>>,
}

/// What a reload loads and must match.
#[derive(Debug, Clone)]
pub struct ReloadSpec {
    /// The configured weights file (`None`: the embedded default weights).
    pub weights: Option<PathBuf>,
    pub options: EngineOptions,
    /// The serving model's limits: clients size their frames by them, and queued groups were
    /// validated against them.
    pub limits: ModelLimits,
}

/// Installs the SIGHUP handler: from now on SIGHUP sets the returned flag instead of killing
/// the process. Call it first thing, before loading the model.
pub fn catch_sighup() -> anyhow::Result<Arc<AtomicBool>> {
    let flag = Arc::new(AtomicBool::new(false));
    signal_hook::flag::register(signal_hook::consts::SIGHUP, flag.clone())
        .map_err(|e| anyhow::anyhow!("installing the SIGHUP handler: {e}"))?;
    Ok(flag)
}

/// Installs flags for SIGINT and SIGTERM beside iceoryx2's handlers (signal-hook calls them
/// too): from now on either sets the returned flag, which nothing else clears.
pub fn catch_termination() -> anyhow::Result<Arc<AtomicBool>> {
    let flag = Arc::new(AtomicBool::new(false));
    for signal in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
        signal_hook::flag::register(signal, flag.clone())
            .map_err(|e| anyhow::anyhow!("installing the SIGINT/SIGTERM handlers: {e}"))?;
    }
    Ok(flag)
}

impl Reloader {
    /// Starts the reload thread, listening on the reload event service of `base` and to
    /// `sighup`.
    pub fn spawn(
        iox: iceoryx2::config::Config,
        base: &str,
        spec: ReloadSpec,
        sighup: Arc<AtomicBool>,
    ) -> anyhow::Result<Self> {
        let slot = ReloadSlot(Arc::default());
        let stop = Arc::new(AtomicBool::new(false));
        let (shared, flag, base) = (slot.0.clone(), stop.clone(), base.to_string());
        let (ready_tx, ready_rx) = std::sync::mpsc::channel();
        let thread = std::thread::Builder::new().name("lanecastd-reload".into()).spawn(move || {
            let node = NodeBuilder::new()
                .config(&iox)
                .signal_handling_mode(SignalHandlingMode::Disabled)
                .create::<Ipc>();
            let opened =
                node.map_err(|e| anyhow::anyhow!("creating the reload node: {e:?}")).and_then(|node| {
                    let name = reload_service_name(&base);
                    let service = node
                        .service_builder(
                            &ServiceName::new(&name)
                                .map_err(|e| anyhow::anyhow!("service name '{name}': {e:?}"))?,
                        )
                        .event()
                        .max_notifiers(MAX_RELOADERS)
                        .max_listeners(1)
                        .max_nodes(MAX_RELOADERS + 2)
                        .open_or_create()
                        .map_err(|e| anyhow::anyhow!("reload event service '{name}': {e:?}"))?;
                    let listener = service
                        .listener_builder()
                        .create()
                        .map_err(|e| anyhow::anyhow!("reload listener: {e:?}"))?;
                    Ok((node, service, listener))
                });
            let (_node, _service, listener) = match opened {
                Ok(ports) => {
                    let _ = ready_tx.send(Ok(()));
                    ports
                }
                Err(e) => {
                    let _ = ready_tx.send(Err(e));
                    return;
                }
            };
            while !flag.load(Ordering::Relaxed) {
                drop(shared.lock().retired.take());
                let notified = match listener.timed_wait(|_| {}, POLL) {
                    Ok(n) => n > 0,
                    Err(ListenerWaitError::InterruptSignal) => false,
                    Err(e) => {
                        warn!("waiting on the reload listener failed: {e:?}");
                        std::thread::sleep(POLL);
                        false
                    }
                };
                if sighup.swap(false, Ordering::Relaxed) | notified {
                    reload(&spec, &shared);
                }
            }
        })?;
        ready_rx.recv().map_err(|_| anyhow::anyhow!("the reload thread died at start"))??;
        Ok(Self { slot, stop, thread: Some(thread) })
    }

    pub fn slot(&self) -> ReloadSlot {
        self.slot.clone()
    }
}

/// How long a shutdown waits for a reload in progress (a read of a hung network file can
/// block for ever; the process then ends without it).
const STOP_WAIT: Duration = Duration::from_secs(2);

impl Drop for Reloader {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        let Some(t) = self.thread.take() else { return };
        let start = Instant::now();
        while !t.is_finished() && start.elapsed() < STOP_WAIT {
            std::thread::sleep(Duration::from_millis(10));
        }
        match t.is_finished() {
            true => drop(t.join()),
            false => warn!("a reload is still reading its weights after {STOP_WAIT:?}: stopping without it"),
        }
    }
}

/// Loads and validates the weights of `spec`; offers the engine or records why not.
fn reload(spec: &ReloadSpec, shared: &Mutex<Shared>) {
    let what = spec
        .weights
        .as_ref()
        .map_or("the embedded default weights".to_string(), |p| format!("weights file {}", p.display()));
    info!("reload requested: loading {what}");
    match load(spec) {
        Ok(engine) => {
            info!("reload: {what} validated (model version {:016x}), swapping it in", engine.model_version());
            let mut s = shared.lock();
            // A reload not swapped in yet is superseded; it is dropped here, off the serving thread.
            let superseded = s.ready.replace(engine);
            s.last_error = StatusText::default();
            drop(s);
            drop(superseded);
        }
        Err(e) => {
            let why = format!("{what}: {e:#}");
            warn!("reload failed, the old model keeps serving: {why}");
            let mut s = shared.lock();
            s.failures += 1;
            s.last_error = StatusText::new(&why);
        }
    }
}

/// A complete engine from `spec`, or why the weights cannot replace the serving model.
pub fn load(spec: &ReloadSpec) -> anyhow::Result<Engine> {
    let mut engine = Engine::load_with(spec.weights.as_deref(), &spec.options)?;
    let limits = engine.limits();
    if limits != spec.limits {
        anyhow::bail!(
            "the model's limits changed ({} history steps, {} future steps, {} ns sample period; \
             serving {}, {}, {}): restart lanecastd to change them",
            limits.history_steps,
            limits.future_steps,
            limits.sample_period_ns,
            spec.limits.history_steps,
            spec.limits.future_steps,
            spec.limits.sample_period_ns
        );
    }
    engine.self_check()?;
    Ok(engine)
}
