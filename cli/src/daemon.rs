//! The daemon of `lanecast demo` and `lanecast soak`: a running `lanecastd`, or one started
//! here and stopped at the end.

use std::path::{Path, PathBuf};
use std::process::{Child, Command};
use std::time::{Duration, Instant};

use anyhow::Context;
use lanecast_client::{Client, ClientConfig, ClientError};

use crate::interrupt::Interrupt;

/// How long a freshly started daemon may take to load its model and open the service.
const START_TIMEOUT: Duration = Duration::from_secs(60);

/// A `lanecastd` this process started; stopped with SIGTERM when dropped.
#[derive(Debug)]
pub struct OwnedDaemon {
    child: Child,
}

/// How long a SIGTERM'd daemon may take to shut down before it is killed.
const STOP_TIMEOUT: Duration = Duration::from_secs(10);

impl Drop for OwnedDaemon {
    fn drop(&mut self) {
        let terminated = Command::new("kill")
            .args(["-TERM", &self.child.id().to_string()])
            .status()
            .is_ok_and(|s| s.success());
        let start = Instant::now();
        while terminated && start.elapsed() < STOP_TIMEOUT {
            if !matches!(self.child.try_wait(), Ok(None)) {
                return;
            }
            std::thread::sleep(Duration::from_millis(20));
        }
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// How to start a daemon when none serves: extra flags, CPUs to pin it to, and the Ctrl-C that
/// gives up waiting for it.
#[derive(Debug, Clone, Default)]
pub struct Start {
    pub args: Vec<String>,
    pub cpus: Vec<usize>,
    pub interrupt: Option<Interrupt>,
}

/// Connects to the daemon serving `config`'s service, starting `lanecastd` (with `start`) first
/// if none does.
pub fn connect_or_start(
    config: &ClientConfig,
    daemon: Option<&Path>,
    start: &Start,
) -> anyhow::Result<(Client, Option<OwnedDaemon>)> {
    match Client::connect(config.clone()) {
        Ok(client) => {
            println!("using the lanecastd already serving '{}'", config.service_name());
            return Ok((client, None));
        }
        Err(ClientError::NoDaemon { .. }) => {}
        Err(e) => return Err(e.into()),
    }
    let exe = daemon.map_or_else(find_lanecastd, |p| Ok(p.to_path_buf()))?;
    println!("starting {} on '{}'", exe.display(), config.service_name());
    let mut command = Command::new(&exe);
    command.args(["--service", config.service_name()]).args(&start.args);
    if !start.cpus.is_empty() {
        let cpus = start.cpus.clone();
        // SAFETY: the hook only calls sched_setaffinity(2), which is async-signal-safe.
        unsafe {
            std::os::unix::process::CommandExt::pre_exec(&mut command, move || {
                lanecast_load::pin_all_to(&cpus);
                Ok(())
            });
        }
    }
    let child = command.spawn().with_context(|| format!("starting {}", exe.display()))?;
    let mut owned = OwnedDaemon { child };
    let client = wait_until_serving(config, &mut owned, start.interrupt.as_ref())?;
    Ok((client, Some(owned)))
}

fn wait_until_serving(
    config: &ClientConfig,
    daemon: &mut OwnedDaemon,
    interrupt: Option<&Interrupt>,
) -> anyhow::Result<Client> {
    let start = Instant::now();
    loop {
        match Client::connect(config.clone()) {
            Ok(client) => return Ok(client),
            Err(ClientError::NoDaemon { .. }) if start.elapsed() < START_TIMEOUT => {
                // Dropping the daemon on the way out stops it.
                anyhow::ensure!(
                    !interrupt.is_some_and(Interrupt::requested),
                    "interrupted while lanecastd started"
                );
                if let Some(status) = daemon.child.try_wait()? {
                    anyhow::bail!("lanecastd exited during start-up ({status}); its log is above");
                }
                std::thread::sleep(Duration::from_millis(50));
            }
            Err(e) => return Err(e).context("waiting for the started lanecastd"),
        }
    }
}

/// `lanecastd` next to this executable (both land in `target/release`), else on `PATH`.
fn find_lanecastd() -> anyhow::Result<PathBuf> {
    let sibling = std::env::current_exe()?.with_file_name("lanecastd");
    if sibling.is_file() {
        return Ok(sibling);
    }
    let on_path = std::env::var_os("PATH")
        .into_iter()
        .flat_map(|p| std::env::split_paths(&p).collect::<Vec<_>>())
        .map(|dir| dir.join("lanecastd"))
        .find(|p| p.is_file());
    on_path.with_context(|| {
        format!(
            "no lanecastd serves the service and none was found at {} or on PATH: \
             build it with `cargo build --release`, pass --daemon PATH, or start one yourself",
            sibling.display()
        )
    })
}
