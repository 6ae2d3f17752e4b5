//! The load tool's figures as plain code: a latency histogram that many
//! participants add to at once, and the report `livingspace load` prints
//! and writes (docs/load.md).

use std::collections::BTreeMap;
use std::sync::atomic::{AtomicU64, Ordering};

use serde::{Deserialize, Serialize};

/// Buckets per doubling: a quantile read off the histogram is within 3% of
/// the true one.
const PER_OCTAVE: f64 = 24.0;
/// 1 µs to about 70 s.
const BUCKETS: usize = 26 * 24;

/// Latencies in microseconds, logarithmically bucketed, lock-free.
#[derive(Debug)]
pub struct Histogram {
    counts: Vec<AtomicU64>,
    max_us: AtomicU64,
}

impl Default for Histogram {
    fn default() -> Self {
        Self {
            counts: (0..BUCKETS).map(|_| AtomicU64::new(0)).collect(),
            max_us: AtomicU64::new(0),
        }
    }
}

fn bucket(us: u64) -> usize {
    let b = ((us.max(1) as f64).log2() * PER_OCTAVE) as usize;
    b.min(BUCKETS - 1)
}

/// The middle of a bucket, microseconds.
fn value(b: usize) -> f64 {
    ((b as f64 + 0.5) / PER_OCTAVE).exp2()
}

impl Histogram {
    pub fn record(&self, us: u64) {
        self.counts[bucket(us)].fetch_add(1, Ordering::Relaxed);
        self.max_us.fetch_max(us, Ordering::Relaxed);
    }

    #[must_use]
    pub fn count(&self) -> u64 {
        self.counts.iter().map(|c| c.load(Ordering::Relaxed)).sum()
    }

    /// The `q` quantile (0–1), milliseconds; 0 when empty.
    #[must_use]
    pub fn quantile_ms(&self, q: f64) -> f64 {
        let n = self.count();
        if n == 0 {
            return 0.0;
        }
        let rank = ((n - 1) as f64 * q.clamp(0.0, 1.0)).round() as u64;
        let mut seen = 0;
        for (b, c) in self.counts.iter().enumerate() {
            seen += c.load(Ordering::Relaxed);
            if seen > rank {
                let max = self.max_us.load(Ordering::Relaxed) as f64;
                return value(b).min(max) / 1000.0;
            }
        }
        self.max_us.load(Ordering::Relaxed) as f64 / 1000.0
    }

    #[must_use]
    pub fn summary(&self) -> Latency {
        Latency {
            samples: self.count(),
            p50_ms: self.quantile_ms(0.5),
            p90_ms: self.quantile_ms(0.9),
            p99_ms: self.quantile_ms(0.99),
            max_ms: self.max_us.load(Ordering::Relaxed) as f64 / 1000.0,
        }
    }
}

/// Sender's send to receiver's receipt of avatar updates.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Latency {
    pub samples: u64,
    pub p50_ms: f64,
    pub p90_ms: f64,
    pub p99_ms: f64,
    pub max_ms: f64,
}

/// One run against one server (the host, or the floor).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct RunReport {
    /// `host` or `floor`.
    pub server: String,
    pub url: String,
    pub clients: usize,
    pub joined: usize,
    pub talkers: usize,
    /// Participants acting on the slideboard.
    pub actors: usize,
    /// The measured window, seconds (after every participant joined and a
    /// warm-up).
    pub duration_s: f64,
    pub updates_sent: u64,
    pub updates_received: u64,
    /// Updates each participant sent per second, on average.
    pub updates_per_client_s: f64,
    /// The participants that walk (all but the presenters), joined.
    pub walkers: usize,
    /// Course changes per second each walker's path made, on average: what
    /// the walkers were asked to send an update for (`rate_asked_hz` on
    /// average over a long run).
    pub walker_changes_per_s: f64,
    /// Updates each walker sent per second. Below the changes asked, the
    /// load process fell behind (late wakes fold several changes into one
    /// update), and its lag is in every latency figure.
    pub walker_updates_per_s: f64,
    /// `--rate`.
    pub rate_asked_hz: f32,
    /// How late participants woke for their timers in the window: the load
    /// process's own lag.
    pub load_wake_lag: Latency,
    /// Threads the participants ran on.
    pub load_threads: usize,
    /// What makes the figures doubtful (the load falling behind).
    pub warnings: Vec<String>,
    /// Receivers within `near_m` of the sender: the host relays every
    /// update to them at once (the figure to judge).
    pub relay_latency: Latency,
    /// Every receiver: farther ones get held-back states (the far band, or
    /// a fresh state on coming into range) by design.
    pub relay_latency_all: Latency,
    pub near_m: f32,
    /// Per participant, WebSocket payload bytes per second.
    pub bytes_up_per_client_s: f64,
    pub bytes_down_per_client_s: f64,
    pub voice: VoiceFigures,
    pub intents: IntentFigures,
    /// Every error, by kind, with how often it happened.
    pub errors: BTreeMap<String, u64>,
    pub error_count: u64,
    /// The server process over the window, when it could be read (with
    /// several hosts: their sum, pid the first's).
    pub server_process: Option<ProcessFigures>,
    /// With several hosts: each one's process.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub per_host: Vec<ProcessFigures>,
    /// The whole machine over the window (Linux): how busy, and how much
    /// of it the hypervisor gave to other machines.
    #[serde(default)]
    pub machine: Option<crate::machine::MachineFigures>,
}

#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct VoiceFigures {
    pub frames_sent: u64,
    pub frames_received: u64,
    /// The host's own figure: a packet's arrival to its mixes leaving,
    /// 99th percentile over its latest 3000 packets.
    pub server_added_p99_ms: Option<f64>,
    pub mixer_ticks: u64,
    pub mixer_overruns: u64,
    /// Overruns per tick in the window, percent.
    pub mixer_overrun_percent: f64,
    /// The overruns in the window by kind.
    #[serde(flatten)]
    pub overrun_kinds: actors::OverrunKinds,
    /// The mixes' encoder complexity at the window's end (the lowest of
    /// the hosts'), and how often it stepped in the window.
    #[serde(default)]
    pub encoder_complexity: Option<u8>,
    #[serde(default)]
    pub complexity_steps: u64,
}

#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct IntentFigures {
    pub sent: u64,
    pub applied: u64,
    pub refused: u64,
}

#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct ProcessFigures {
    pub pid: u32,
    /// CPU time over wall time in the window: 100 is one core.
    pub cpu_percent: f64,
    pub rss_mib: f64,
    pub peak_rss_mib: f64,
}

/// What `livingspace load --report FILE` writes.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct LoadReport {
    pub host: RunReport,
    /// The same walkers against the bare relay, when `--floor` was given.
    pub floor: Option<RunReport>,
    /// Host's relay p99 over the floor's.
    pub p99_ratio: Option<f64>,
    /// How latency is measured, in words.
    pub clock: String,
}

impl LoadReport {
    /// The readable summary `livingspace load` prints.
    #[must_use]
    pub fn summary(&self) -> String {
        let mut s = String::new();
        for r in std::iter::once(&self.host).chain(self.floor.as_ref()) {
            s += &run_summary(r);
        }
        if let Some(x) = self.p99_ratio {
            s += &format!("host p99 / floor p99: {x:.2}\n");
        }
        s
    }
}

fn run_summary(r: &RunReport) -> String {
    let l = &r.relay_latency;
    let all = &r.relay_latency_all;
    let mut s = format!(
        "{} {}: {} of {} clients joined ({} talking, {} at the board), {:.0} s measured\n",
        r.server, r.url, r.joined, r.clients, r.talkers, r.actors, r.duration_s
    );
    s += &format!(
        "  updates: {} sent ({:.2}/s per client), {} received\n  relay latency within {} m: p50 {:.2} ms, p90 {:.2} ms, p99 {:.2} ms, max {:.1} ms ({} samples)\n  every receiver: p50 {:.2} ms, p99 {:.2} ms, max {:.1} ms\n",
        r.updates_sent,
        r.updates_per_client_s,
        r.updates_received,
        r.near_m,
        l.p50_ms,
        l.p90_ms,
        l.p99_ms,
        l.max_ms,
        l.samples,
        all.p50_ms,
        all.p99_ms,
        all.max_ms
    );
    s += &format!(
        "  walkers: {:.2} updates/s each for {:.2} course changes/s (--rate {}); the load ({} threads) woke late by p50 {:.2} ms, p99 {:.2} ms\n",
        r.walker_updates_per_s,
        r.walker_changes_per_s,
        r.rate_asked_hz,
        r.load_threads,
        r.load_wake_lag.p50_ms,
        r.load_wake_lag.p99_ms
    );
    s += &format!(
        "  bytes per client: {:.0} B/s up, {:.0} B/s down\n",
        r.bytes_up_per_client_s, r.bytes_down_per_client_s
    );
    if r.talkers > 0 {
        let v = &r.voice;
        s += &format!(
            "  voice: {} frames sent, {} received; server-added p99 {}; mixer overruns {} of {} ticks ({:.2}%: {} began late, {} ran long, {} skipped)\n",
            v.frames_sent,
            v.frames_received,
            v.server_added_p99_ms
                .map_or_else(|| "unknown".into(), |x| format!("{x:.2} ms")),
            v.mixer_overruns,
            v.mixer_ticks,
            v.mixer_overrun_percent,
            v.overrun_kinds.overruns_late,
            v.overrun_kinds.overruns_long,
            v.overrun_kinds.ticks_skipped
        );
        if let Some(c) = v.encoder_complexity {
            s += &format!(
                "  mixes encoded at complexity {c} at the end ({} steps in the window)\n",
                v.complexity_steps
            );
        }
    }
    if r.actors > 0 {
        let i = &r.intents;
        s += &format!(
            "  intents: {} sent, {} applied, {} refused\n",
            i.sent, i.applied, i.refused
        );
    }
    if let Some(p) = &r.server_process {
        s += &format!(
            "  {} process {}: {:.0}% CPU, {:.0} MiB resident (peak {:.0} MiB)\n",
            r.server, p.pid, p.cpu_percent, p.rss_mib, p.peak_rss_mib
        );
    }
    if !r.per_host.is_empty() {
        s += &format!("  {} hosts, summed above; each:", r.per_host.len());
        for p in &r.per_host {
            s += &format!(
                " {}: {:.0}% CPU, {:.0} MiB;",
                p.pid, p.cpu_percent, p.rss_mib
            );
        }
        s += "\n";
    }
    if let Some(m) = &r.machine {
        s += &format!(
            "  machine ({} cores): {:.0}% busy, {:.0}% idle, {:.1}% stolen by the hypervisor\n",
            m.cores, m.busy_percent, m.idle_percent, m.steal_percent
        );
        // Not one of the report's `warnings`, which say the load itself
        // fell behind: this is the machine's doing, and the figures show it.
        if let Some(w) = starved(m) {
            s += &format!("  WARNING: {w}\n");
        }
    }
    for w in &r.warnings {
        s += &format!("  WARNING: {w}\n");
    }
    s += &format!("  errors: {}\n", r.error_count);
    for (what, n) in &r.errors {
        s += &format!("    {n} × {what}\n");
    }
    s
}

/// Fewer updates than this share of the course changes asked means the load
/// process fell behind.
pub const KEPT_UP: f64 = 0.9;

/// A warning when the hypervisor took a noticeable share of the machine
/// in the window: the latencies then measure cores it did not have.
#[must_use]
pub fn starved(m: &crate::machine::MachineFigures) -> Option<String> {
    (m.steal_percent >= STEAL_WARN_PERCENT).then(|| {
        format!(
            "the hypervisor took {:.1}% of this machine's cores during the window: the \
             latencies and overruns measured a starved machine (run again when `steal` in \
             /proc/stat stays still)",
            m.steal_percent
        )
    })
}

/// Stolen time, percent of the machine, from which a run is said to have
/// been starved (2% of two cores is a core gone for 0.4 s a minute).
pub const STEAL_WARN_PERCENT: f64 = 2.0;

/// The warning for a load that sent fewer updates than its walkers' paths
/// asked for (see [`KEPT_UP`]), if it did.
#[must_use]
pub fn fell_behind(updates_per_s: f64, changes_per_s: f64, wake_lag: &Latency) -> Option<String> {
    (changes_per_s > 0.0 && updates_per_s < KEPT_UP * changes_per_s).then(|| {
        format!(
            "the load process fell behind: its walkers sent {updates_per_s:.2} updates/s each for \
             {changes_per_s:.2} course changes/s asked ({:.0}%), and woke late by up to {:.0} ms (p99); \
             the latency figures include its own lag. Run fewer --clients, more --load-threads, or \
             the load on another machine",
            100.0 * updates_per_s / changes_per_s,
            wake_lag.p99_ms
        )
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quantiles_are_within_three_percent() {
        let h = Histogram::default();
        for us in 1..=10_000 {
            h.record(us);
        }
        for (q, want) in [(0.5, 5.0), (0.9, 9.0), (0.99, 9.9)] {
            let got = h.quantile_ms(q);
            assert!(
                (got - want).abs() / want < 0.03,
                "q{q}: {got} ms, want {want}"
            );
        }
        assert_eq!(h.count(), 10_000);
        assert!((h.summary().max_ms - 10.0).abs() < 1e-9);
        assert_eq!(Histogram::default().quantile_ms(0.99), 0.0);
    }

    #[test]
    fn a_quantile_never_exceeds_the_largest_sample() {
        let h = Histogram::default();
        h.record(1000);
        assert!(h.quantile_ms(0.99) <= 1.0);
        h.record(u64::MAX);
        assert!(h.quantile_ms(1.0).is_finite());
    }

    #[test]
    fn a_load_that_sends_less_than_asked_is_told_so() {
        let lag = Latency {
            p99_ms: 420.0,
            ..Latency::default()
        };
        let w = fell_behind(0.21, 1.0, &lag).expect("a warning");
        assert!(
            w.contains("0.21 updates/s") && w.contains("1.00 course changes/s"),
            "{w}"
        );
        assert!(
            w.contains("(21%)") && w.contains("420 ms") && w.contains("--load-threads"),
            "{w}"
        );
        assert_eq!(fell_behind(0.95, 1.0, &lag), None);
        let machine = |steal_percent| crate::machine::MachineFigures {
            cores: 2,
            busy_percent: 60.0,
            idle_percent: 40.0 - steal_percent,
            steal_percent,
        };
        assert!(starved(&machine(4.5)).expect("a warning").contains("4.5%"));
        assert_eq!(starved(&machine(0.3)), None);
        // More than asked (heartbeats) is fine; nothing asked, nothing to say.
        assert_eq!(fell_behind(12.0, 3.0, &lag), None);
        assert_eq!(fell_behind(0.0, 0.0, &lag), None);
    }

    #[test]
    fn the_summary_names_the_figures() {
        let mut r = LoadReport::default();
        r.host.server = "host".into();
        r.host.errors.insert("join refused: zone full".into(), 3);
        r.host.error_count = 3;
        r.floor = Some(RunReport {
            server: "floor".into(),
            ..RunReport::default()
        });
        r.p99_ratio = Some(1.5);
        r.host.warnings.push("the load process fell behind".into());
        r.host.talkers = 8;
        r.host.voice.encoder_complexity = Some(1);
        r.host.voice.complexity_steps = 2;
        (r.host.voice.mixer_overruns, r.host.voice.mixer_ticks) = (5, 3000);
        r.host.voice.mixer_overrun_percent = 100.0 * 5.0 / 3000.0;
        r.host.voice.overrun_kinds = actors::OverrunKinds {
            overruns_late: 4,
            overruns_long: 2,
            ticks_skipped: 0,
        };
        let s = r.summary();
        assert!(
            s.contains("overruns 5 of 3000 ticks (0.17%: 4 began late, 2 ran long, 0 skipped)"),
            "{s}"
        );
        assert!(s.contains("complexity 1 at the end (2 steps"), "{s}");
        assert!(s.contains("WARNING: the load process fell behind"), "{s}");
        assert!(s.contains("course changes/s"), "{s}");
        assert!(s.contains("relay latency within"), "{s}");
        assert!(s.contains("3 × join refused"), "{s}");
        assert!(s.contains("floor") && s.contains("1.50"), "{s}");
    }
}
