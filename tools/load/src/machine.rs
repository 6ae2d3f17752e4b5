//! The whole machine's CPU time, read from Linux's `/proc/stat` at a
//! window's start and end: how busy the machine was while the load ran,
//! and how much of it the hypervisor took (stolen time, docs/load.md).

use serde::{Deserialize, Serialize};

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
}
