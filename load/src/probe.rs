//! What a process holds and uses, from `/proc`: resident memory, open file descriptors,
//! shared-memory files, CPU time; and the CPU time the hypervisor steals from the machine.
//! Counting the daemon's own `/dev/shm` files (mapped or open) is unaffected by other programs
//! on the machine.

use std::collections::BTreeSet;

/// One reading of a process.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize)]
pub struct Sample {
    pub rss_kb: u64,
    /// Of which private memory (heap, stacks) and pages of shared memory.
    pub rss_anon_kb: u64,
    pub rss_shmem_kb: u64,
    pub fds: u64,
    pub shm_files: u64,
}

/// The `/dev/shm` files process `pid` has open or mapped (deleted ones marked so).
pub fn shm_files(pid: u32) -> BTreeSet<String> {
    let mut shm = BTreeSet::new();
    if let Ok(dir) = std::fs::read_dir(format!("/proc/{pid}/fd")) {
        for entry in dir.flatten() {
            if let Ok(target) = std::fs::read_link(entry.path()) {
                let target = target.to_string_lossy().into_owned();
                if target.starts_with("/dev/shm/") {
                    shm.insert(target);
                }
            }
        }
    }
    if let Ok(maps) = std::fs::read_to_string(format!("/proc/{pid}/maps")) {
        for line in maps.lines() {
            let mut fields = line.split_ascii_whitespace().skip(5);
            if let Some(path) = fields.next().filter(|p| p.starts_with("/dev/shm/")) {
                let deleted = fields.next() == Some("(deleted)");
                shm.insert(if deleted { format!("{path} (deleted)") } else { path.to_string() });
            }
        }
    }
    shm
}

/// Reads process `pid`; `None` once it has exited.
pub fn sample(pid: u32) -> Option<Sample> {
    let status = std::fs::read_to_string(format!("/proc/{pid}/status")).ok()?;
    let field = |name: &str| {
        status
            .lines()
            .find_map(|l| l.strip_prefix(name))
            .and_then(|v| v.trim().trim_end_matches("kB").trim().parse().ok())
            .unwrap_or(0)
    };
    let (rss_kb, rss_anon_kb, rss_shmem_kb) = (field("VmRSS:"), field("RssAnon:"), field("RssShmem:"));
    let fds = std::fs::read_dir(format!("/proc/{pid}/fd")).map_or(0, |d| d.count() as u64);
    let shm = shm_files(pid);
    Some(Sample { rss_kb, rss_anon_kb, rss_shmem_kb, fds, shm_files: shm.len() as u64 })
}

/// Cumulative CPU counters at one instant: what the daemon has used, and what the hypervisor
/// has taken from this machine (steal; 0 on bare metal).
#[derive(Debug, Clone, Copy)]
pub struct CpuClock {
    at: std::time::Instant,
    daemon_ticks: Option<u64>,
    steal_ticks: Option<u64>,
}

/// CPU use between two [`CpuClock`] readings.
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize)]
pub struct CpuUse {
    /// Daemon CPU time (user + system) over the wall time, in % of one CPU.
    pub daemon_pct: Option<f64>,
    /// CPU time the hypervisor took from the machine (all CPUs summed), in ms: a latency
    /// outlier in a row without steal is the daemon's or its clients'.
    pub steal_ms: Option<f64>,
}

impl CpuUse {
    /// The daemon's share and the steal as table cells, whole numbers, `-` where unknown.
    pub fn cells(&self) -> [String; 2] {
        [self.daemon_pct, self.steal_ms].map(|v| v.map_or("-".into(), |v| format!("{v:.0}")))
    }
}

impl CpuClock {
    pub fn now(pid: Option<u32>) -> Self {
        Self {
            at: std::time::Instant::now(),
            daemon_ticks: pid.and_then(cpu_ticks),
            steal_ticks: steal_ticks(),
        }
    }

    pub fn since(&self, earlier: &CpuClock) -> CpuUse {
        let wall = self.at.saturating_duration_since(earlier.at).as_secs_f64();
        let ms = |a: Option<u64>, b: Option<u64>| Some(a?.checked_sub(b?)? as f64 * 1e3 / ticks_per_second());
        let daemon_ms = ms(self.daemon_ticks, earlier.daemon_ticks);
        CpuUse {
            daemon_pct: daemon_ms.filter(|_| wall > 0.0).map(|ms| 100.0 * ms / (wall * 1e3)),
            steal_ms: ms(self.steal_ticks, earlier.steal_ticks),
        }
    }
}

fn ticks_per_second() -> f64 {
    // SAFETY: sysconf only reads a constant of the system.
    let hz = unsafe { libc::sysconf(libc::_SC_CLK_TCK) };
    if hz > 0 {
        hz as f64
    } else {
        100.0
    }
}

/// User + system time of process `pid` in clock ticks (`/proc/<pid>/stat` fields 14 and 15).
pub fn cpu_ticks(pid: u32) -> Option<u64> {
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).ok()?;
    // The command name (field 2) may hold spaces and parentheses: count from after its ')'.
    let rest = &stat[stat.rfind(')')? + 1..];
    let mut fields = rest.split_ascii_whitespace().skip(11);
    let utime: u64 = fields.next()?.parse().ok()?;
    let stime: u64 = fields.next()?.parse().ok()?;
    Some(utime + stime)
}

/// Steal time of all CPUs in clock ticks (`/proc/stat`, the 8th value of the `cpu` line).
pub fn steal_ticks() -> Option<u64> {
    let stat = std::fs::read_to_string("/proc/stat").ok()?;
    let line = stat.lines().find(|l| l.starts_with("cpu "))?;
    line.split_ascii_whitespace().nth(8)?.parse().ok()
}

#[cfg(test)]
mod tests {
    #[test]
    fn reads_this_process() {
        let s = super::sample(std::process::id()).expect("this process exists");
        assert!(s.rss_kb > 0 && s.fds >= 3, "{s:?}");
        assert_eq!(super::sample(u32::MAX), None);
    }

    #[test]
    fn counts_this_process_cpu_time() {
        let me = Some(std::process::id());
        let start = super::CpuClock::now(me);
        let spin = std::time::Instant::now();
        let mut x = 0u64;
        while spin.elapsed() < std::time::Duration::from_millis(100) {
            x = std::hint::black_box(x.wrapping_add(1));
        }
        let used = super::CpuClock::now(me).since(&start);
        let pct = used.daemon_pct.expect("this process has a /proc/<pid>/stat");
        assert!(pct > 20.0 && pct < 250.0, "a 100 ms spin used {pct} % of a CPU");
        assert!(used.steal_ms.is_some_and(|s| s >= 0.0), "{used:?}");
        assert_eq!(super::cpu_ticks(u32::MAX), None);
    }
}
