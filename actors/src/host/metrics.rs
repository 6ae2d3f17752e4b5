//! What the host counts for a monitoring stack's `GET /metrics` (the
//! Prometheus text exposition format, written by the `prometheus` crate).
//!
//! [`Metrics`] holds what is counted as it happens (server-added voice
//! latency, store commits, intents by outcome, rate-limit refusals, errors
//! by code, bytes in and out); `host::stats` writes the exposition from it
//! and the counters read at each scrape. The parts that count hold a clone
//! of [`Metrics`]; this module touches no actor and no other module.

use prometheus::{Histogram, HistogramOpts, IntCounter, IntCounterVec, Opts};

/// The media type of the text exposition format.
pub const CONTENT_TYPE: &str = "text/plain; version=0.0.4; charset=utf-8";

/// What the host counts as it goes. Cloning shares the counts.
#[derive(Debug, Clone)]
pub struct Metrics {
    /// A voice packet's arrival to its mixes leaving, seconds.
    pub voice_latency: Histogram,
    /// One write transaction of the store, begun to committed, seconds.
    pub store_commit: Histogram,
    /// Intents by `outcome` (`applied`, `refused`) and refusal `reason`.
    pub intents: IntCounterVec,
    /// Messages dropped over a per-connection rate limit, by `limit`.
    pub rate_limited: IntCounterVec,
    /// Error messages sent to participants, by `code`.
    pub errors: IntCounterVec,
    /// In a cluster: an entry of the zone's log, published to read here,
    /// seconds.
    pub log_lag: Histogram,
    /// WebSocket payload bytes read from and written to participants.
    pub bytes_in: IntCounter,
    pub bytes_out: IntCounter,
}

/// Latency buckets, seconds: a frame (20 ms) is the unit that matters.
const LATENCY_BUCKETS: [f64; 12] = [
    0.001, 0.002, 0.005, 0.010, 0.015, 0.020, 0.025, 0.030, 0.040, 0.060, 0.100, 0.250,
];

/// Store commit buckets, seconds (an fsync is milliseconds on most disks).
const COMMIT_BUCKETS: [f64; 10] = [
    0.0001, 0.0005, 0.001, 0.002, 0.005, 0.010, 0.025, 0.050, 0.100, 0.500,
];

// The names and label sets below are fixed and valid, so making the
// metrics cannot fail; `expect` says so.
fn histogram(name: &str, help: &str, buckets: &[f64]) -> Histogram {
    Histogram::with_opts(HistogramOpts::new(name, help).buckets(buckets.to_vec()))
        .expect("a valid histogram")
}

fn counters(name: &str, help: &str, labels: &[&str]) -> IntCounterVec {
    IntCounterVec::new(Opts::new(name, help), labels).expect("valid counters")
}

fn counter(name: &str, help: &str) -> IntCounter {
    IntCounter::new(name, help).expect("a valid counter")
}

impl Default for Metrics {
    fn default() -> Self {
        Self {
            voice_latency: histogram(
                "voice_server_latency_seconds",
                "A voice packet's arrival to its mixes leaving",
                &LATENCY_BUCKETS,
            ),
            store_commit: histogram(
                "store_commit_seconds",
                "One write transaction of the host's store, begun to committed",
                &COMMIT_BUCKETS,
            ),
            log_lag: histogram(
                "cluster_log_lag_seconds",
                "In a cluster: an entry of the zone's log, published in JetStream to read by this host",
                &LATENCY_BUCKETS,
            ),
            intents: counters(
                "intents_total",
                "Intents by outcome and refusal reason",
                &["outcome", "reason"],
            ),
            rate_limited: counters(
                "rate_limited_total",
                "Messages dropped over a per-connection rate limit",
                &["limit"],
            ),
            errors: counters(
                "errors_total",
                "Error messages sent to participants, by code",
                &["code"],
            ),
            bytes_in: counter(
                "bytes_in_total",
                "WebSocket payload bytes read from participants",
            ),
            bytes_out: counter(
                "bytes_out_total",
                "WebSocket payload bytes written to participants",
            ),
        }
    }
}

/// The snake_case name serde gives a unit or tagged variant (`not_sitting`,
/// `out_of_range`): a label value that stays the same across messages.
#[must_use]
pub fn variant_name<T: serde::Serialize>(v: &T) -> String {
    match serde_json::to_value(v) {
        Ok(serde_json::Value::String(s)) => s,
        Ok(serde_json::Value::Object(m)) => m.keys().next().cloned().unwrap_or_default(),
        _ => "other".to_string(),
    }
}

impl Metrics {
    /// An intent applied.
    pub fn applied(&self) {
        self.intents.with_label_values(&["applied", ""]).inc();
    }

    /// An intent refused for `reason`.
    pub fn refused(&self, reason: &world::objects::Refusal) {
        self.intents
            .with_label_values(&["refused", &variant_name(reason)])
            .inc();
    }

    /// A message over the per-connection limit `limit`.
    pub fn limited(&self, limit: &str) {
        self.rate_limited.with_label_values(&[limit]).inc();
    }

    /// An error message with `code` sent to a participant.
    pub fn error(&self, code: net::ErrorCode) {
        self.errors.with_label_values(&[&variant_name(&code)]).inc();
    }

    /// Every metric counted as it happens, for a scrape's registry.
    #[must_use]
    pub fn collectors(&self) -> Vec<Box<dyn prometheus::core::Collector>> {
        vec![
            Box::new(self.voice_latency.clone()),
            Box::new(self.store_commit.clone()),
            Box::new(self.log_lag.clone()),
            Box::new(self.intents.clone()),
            Box::new(self.rate_limited.clone()),
            Box::new(self.errors.clone()),
            Box::new(self.bytes_in.clone()),
            Box::new(self.bytes_out.clone()),
        ]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn variant_names_are_the_wire_names() {
        assert_eq!(
            variant_name(&world::objects::Refusal::NoFreeChair { within_m: 2.0 }),
            "no_free_chair"
        );
        assert_eq!(variant_name(&net::ErrorCode::RateLimited), "rate_limited");
    }
}
