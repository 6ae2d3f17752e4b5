//! A process's CPU time and memory, read from Linux's `/proc`: what the
//! host's `/stats` endpoint reports of itself, and what `livingspace load`
//! reports of the host.

use serde::{Deserialize, Serialize};

/// Clock ticks per second of `/proc/PID/stat`'s times (`USER_HZ`, which
/// Linux fixes at 100 on every architecture we run on).
const USER_HZ: f64 = 100.0;

/// One reading of a process.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct Usage {
    /// User plus system CPU time since the process started, seconds.
    pub cpu_s: f64,
    /// Resident memory now, bytes.
    pub rss_bytes: u64,
    /// The most resident memory it has had, bytes.
    pub peak_rss_bytes: u64,
}

#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum ProcError {
    #[error("cannot read /proc/{pid}: {source} (is process {pid} running, on this machine?)")]
    Read { pid: u32, source: std::io::Error },
    #[error("/proc/{pid}/{file} is not in the format Linux writes")]
    Format { pid: u32, file: &'static str },
}

/// Reads `pid`'s CPU time and memory now.
pub fn usage(pid: u32) -> Result<Usage, ProcError> {
    let read = |file: &str| {
        std::fs::read_to_string(format!("/proc/{pid}/{file}"))
            .map_err(|source| ProcError::Read { pid, source })
    };
    let cpu_s = cpu_seconds(&read("stat")?).ok_or(ProcError::Format { pid, file: "stat" })?;
    let (rss_bytes, peak_rss_bytes) = memory(&read("status")?).ok_or(ProcError::Format {
        pid,
        file: "status",
    })?;
    Ok(Usage {
        cpu_s,
        rss_bytes,
        peak_rss_bytes,
    })
}

/// User plus system time from a `/proc/PID/stat` line. The command name
/// (field 2) may hold spaces and parentheses, so fields are counted from
/// its last `)`.
#[must_use]
pub fn cpu_seconds(stat: &str) -> Option<f64> {
    let rest = &stat[stat.rfind(')')? + 1..];
    let fields: Vec<&str> = rest.split_whitespace().collect();
    // After the name: state is field 3, utime 14 and stime 15.
    let utime: u64 = fields.get(14 - 3)?.parse().ok()?;
    let stime: u64 = fields.get(15 - 3)?.parse().ok()?;
    Some((utime + stime) as f64 / USER_HZ)
}

/// `VmRSS` and `VmHWM` from `/proc/PID/status`, bytes.
#[must_use]
pub fn memory(status: &str) -> Option<(u64, u64)> {
    let kib = |key: &str| -> Option<u64> {
        let line = status.lines().find(|l| l.starts_with(key))?;
        line[key.len()..]
            .trim()
            .trim_end_matches("kB")
            .trim()
            .parse()
            .ok()
    };
    Some((kib("VmRSS:")? * 1024, kib("VmHWM:")? * 1024))
}

/// The whole machine's CPU time by kind, from `/proc/stat`'s first line,
/// in clock ticks summed over the cores.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct MachineTimes {
    pub busy: u64,
    pub idle: u64,
    /// Time the hypervisor gave this virtual machine's cores to others.
    pub steal: u64,
}

/// The `cpu` line of `/proc/stat`: user nice system idle iowait irq
/// softirq steal (guest time is counted in user already).
#[must_use]
pub fn machine_times(stat: &str) -> Option<MachineTimes> {
    let line = stat.lines().find(|l| l.starts_with("cpu "))?;
    let v: Vec<u64> = line
        .split_whitespace()
        .skip(1)
        .take(8)
        .map(str::parse)
        .collect::<Result<_, _>>()
        .ok()?;
    let at = |i: usize| v.get(i).copied().unwrap_or(0);
    if v.len() < 4 {
        return None;
    }
    Some(MachineTimes {
        busy: at(0) + at(1) + at(2) + at(5) + at(6),
        idle: at(3) + at(4),
        steal: at(7),
    })
}

/// Reads the machine's CPU times now (`None` off Linux).
#[must_use]
pub fn machine() -> Option<MachineTimes> {
    machine_times(&std::fs::read_to_string("/proc/stat").ok()?)
}

/// The machine over a window, percent of all its cores' time.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct MachineFigures {
    pub cores: usize,
    pub busy_percent: f64,
    pub idle_percent: f64,
    /// Taken by the hypervisor for other machines: a run with much of
    /// this measured a starved machine, not the host.
    pub steal_percent: f64,
}

impl MachineFigures {
    /// From readings at a window's start and end (`None` when nothing
    /// was counted between them).
    #[must_use]
    pub fn between(a: MachineTimes, b: MachineTimes) -> Option<Self> {
        let d = |x: u64, y: u64| y.saturating_sub(x) as f64;
        let (busy, idle, steal) = (d(a.busy, b.busy), d(a.idle, b.idle), d(a.steal, b.steal));
        let all = busy + idle + steal;
        (all > 0.0).then(|| Self {
            cores: std::thread::available_parallelism().map_or(1, usize::from),
            busy_percent: 100.0 * busy / all,
            idle_percent: 100.0 * idle / all,
            steal_percent: 100.0 * steal / all,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reads_the_machine_and_its_stolen_time() {
        let a = "cpu  100 0 50 800 10 0 40 0 0 0\ncpu0 50 0 25 400 5 0 20 0 0 0\n";
        let b = "cpu  160 0 70 900 10 0 50 10 0 0\nintr 1\n";
        let (a, b) = (machine_times(a).unwrap(), machine_times(b).unwrap());
        assert_eq!(
            a,
            MachineTimes {
                busy: 190,
                idle: 810,
                steal: 0
            }
        );
        let f = MachineFigures::between(a, b).unwrap();
        // 90 busy, 100 idle, 10 stolen of 200.
        assert!((f.busy_percent - 45.0).abs() < 1e-9, "{f:?}");
        assert!((f.idle_percent - 50.0).abs() < 1e-9 && (f.steal_percent - 5.0).abs() < 1e-9);
        assert_eq!(machine_times("intr 1\n"), None);
        assert_eq!(MachineFigures::between(a, a), None);
        assert!(machine().is_some(), "this machine's /proc/stat");
    }

    #[test]
    fn reads_times_after_an_awkward_command_name() {
        let stat = "4242 (my (odd) prog) S 1 4242 4242 0 -1 4194560 1795 0 0 0 250 37 0 0 20 0 4 0 123 0 0";
        assert_eq!(cpu_seconds(stat), Some(2.87));
        assert_eq!(cpu_seconds("4242 (x) S 1"), None);
    }

    #[test]
    fn reads_resident_and_peak_memory() {
        let status = "Name:\tlivingspace\nVmHWM:\t   20480 kB\nVmRSS:\t   10240 kB\n";
        assert_eq!(memory(status), Some((10240 * 1024, 20480 * 1024)));
        assert_eq!(memory("Name: x\n"), None);
    }

    #[test]
    fn this_process_can_be_read() {
        let u = usage(std::process::id()).unwrap();
        assert!(u.rss_bytes > 0 && u.peak_rss_bytes >= u.rss_bytes, "{u:?}");
        assert!(usage(u32::MAX).unwrap_err().to_string().contains("running"));
    }
}
