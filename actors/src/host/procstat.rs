//! A process's CPU time and memory, read from Linux's `/proc`: what the
//! host's `/stats` endpoint reports of itself, and what `livingspace load`
//! reports of the host (and of the floor, read by its pid). The whole
//! machine's times, which only the load tool reports, are read there
//! (`tools/load`, `machine`).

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

#[cfg(test)]
mod tests {
    use super::*;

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
