//! Where one run's participants report: the counters and histograms they
//! add to at once, and what each participant is (its server, its role).

use std::collections::BTreeMap;
use std::sync::Mutex;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::time::Instant;

use crate::stats::Histogram;

/// Where one run's participants report.
pub(crate) struct Shared {
    pub(crate) clock: Instant,
    pub(crate) measuring: AtomicBool,
    /// Receivers within the near band.
    pub(crate) latency: Histogram,
    /// Every receiver.
    pub(crate) latency_all: Histogram,
    pub(crate) updates_sent: AtomicU64,
    /// Updates sent by the participants that walk (not the presenters).
    pub(crate) walker_updates: AtomicU64,
    /// Course changes the walkers' paths made: what they were asked to
    /// send an update for.
    pub(crate) walker_changes: AtomicU64,
    /// Walking participants that joined.
    pub(crate) walkers_joined: AtomicU64,
    /// How late participants woke for their timers (the load process's
    /// own lag).
    pub(crate) wake_lag: Histogram,
    pub(crate) updates_received: AtomicU64,
    pub(crate) bytes_up: AtomicU64,
    pub(crate) bytes_down: AtomicU64,
    pub(crate) voice_sent: AtomicU64,
    pub(crate) voice_received: AtomicU64,
    pub(crate) intents: [AtomicU64; 3],
    pub(crate) errors: Mutex<BTreeMap<String, u64>>,
}

impl Shared {
    pub(crate) fn new() -> Self {
        Self {
            clock: Instant::now(),
            measuring: AtomicBool::new(false),
            latency: Histogram::default(),
            latency_all: Histogram::default(),
            updates_sent: AtomicU64::new(0),
            walker_updates: AtomicU64::new(0),
            walker_changes: AtomicU64::new(0),
            walkers_joined: AtomicU64::new(0),
            wake_lag: Histogram::default(),
            updates_received: AtomicU64::new(0),
            bytes_up: AtomicU64::new(0),
            bytes_down: AtomicU64::new(0),
            voice_sent: AtomicU64::new(0),
            voice_received: AtomicU64::new(0),
            intents: Default::default(),
            errors: Mutex::new(BTreeMap::new()),
        }
    }

    pub(crate) fn now_us(&self) -> u64 {
        u64::try_from(self.clock.elapsed().as_micros()).unwrap_or(u64::MAX)
    }

    pub(crate) fn measuring(&self) -> bool {
        self.measuring.load(Ordering::Relaxed)
    }

    pub(crate) fn count(&self, c: &AtomicU64, n: u64) {
        if self.measuring() {
            c.fetch_add(n, Ordering::Relaxed);
        }
    }

    pub(crate) fn error(&self, what: String) {
        let mut e = self.errors.lock().unwrap_or_else(|p| p.into_inner());
        *e.entry(what).or_default() += 1;
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Server {
    Host,
    Floor,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Role {
    Walker,
    Talker,
    Actor,
}
