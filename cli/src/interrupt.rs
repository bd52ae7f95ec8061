//! Ctrl-C and SIGTERM for the long commands (simulate, train, soak): they end the work at a
//! safe point and say what was kept. The flag is our own, set by signal-hook beside iceoryx2's
//! handler, as in lanecastd: iceoryx2 forgets the last signal whenever it zeroes new shared
//! memory, and polling its record lost a Ctrl-C pressed while `lanecast soak` started its daemon.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;

use anyhow::Context;
use iceoryx2_bb_posix::signal::SignalHandler;

/// Set once SIGINT or SIGTERM arrived, and never cleared.
#[derive(Debug, Clone)]
pub struct Interrupt(Arc<AtomicBool>);

impl Interrupt {
    /// From now on SIGINT and SIGTERM set the flag instead of ending the process; earlier ones
    /// are not counted.
    pub fn catch() -> anyhow::Result<Self> {
        // iceoryx2 installs its handlers at its first use and would replace ours then: it goes
        // first, and signal-hook calls it on.
        let _ = SignalHandler::last_signal();
        let flag = Arc::new(AtomicBool::new(false));
        for signal in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
            signal_hook::flag::register(signal, flag.clone())
                .context("installing the SIGINT/SIGTERM handlers")?;
        }
        Ok(Self(flag))
    }

    pub fn requested(&self) -> bool {
        self.0.load(Ordering::Relaxed)
    }
}
