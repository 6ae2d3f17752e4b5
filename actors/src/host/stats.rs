//! What `GET /stats` and `GET /metrics` read: the zone's and the mixer's
//! counters and the host process's own CPU time and memory, gathered from
//! the two actors in one go. Plain data; it asks the actors and writes
//! nothing.

use actix::{Addr, MailboxError};

use prometheus::{Counter, IntCounter, IntGauge, Registry, TextEncoder};

use crate::host::metrics::Metrics;
use crate::host::mixer::{Audio, GetAudioStats};
use crate::host::zone::{GetStats, Zone};

/// What `GET /stats` answers (JSON): counters and the host process's own
/// CPU time and memory, for `livingspace load` and status checks.
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct HostStats {
    pub pid: u32,
    /// `None` where `/proc` cannot be read (not Linux).
    pub usage: Option<crate::host::procstat::Usage>,
    pub members: usize,
    pub joins: u64,
    /// Avatar states sent to members (after interest management).
    pub states_relayed: u64,
    pub voice: VoiceCounters,
    /// The meeting's latest moderation acts: who did what to whom, when.
    #[serde(default)]
    pub moderation: Vec<crate::host::meeting::ModerationAct>,
}

/// The mixer's counters, as `/stats` reports them.
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct VoiceCounters {
    pub ticks: u64,
    pub overruns: u64,
    /// The overruns by kind.
    #[serde(flatten)]
    pub overrun_kinds: crate::host::mixer::OverrunKinds,
    pub frames_in: u64,
    pub frames_out: u64,
    /// In a cluster: this host's talkers' frames put on the bus (once each,
    /// whatever the number of hosts and listeners), and other hosts'
    /// frames taken off it.
    #[serde(default)]
    pub bus_frames_out: u64,
    #[serde(default)]
    pub bus_frames_in: u64,
    /// Server-added latency over the latest 3000 packets, microseconds.
    pub latency_p50_us: u64,
    pub latency_p99_us: u64,
    /// The mixes' encoder complexity now (`audio::governor`: 5, stepped
    /// down to 1 and 0 while the ticks take most of a frame), and how many
    /// times it has stepped.
    #[serde(default)]
    pub encoder_complexity: u8,
    #[serde(default)]
    pub complexity_steps: u64,
    /// Each talker's stream as the mixer's jitter buffer saw it, by
    /// avatar id: counters, and when its packets land before the tick.
    #[serde(default)]
    pub streams: std::collections::BTreeMap<world::AvatarId, crate::host::mixer::StreamStats>,
}

impl HostStats {
    /// The Prometheus exposition (text format 0.0.4) of these counters,
    /// what `m` counted, and the `connections` open now.
    #[must_use]
    pub fn exposition(&self, m: &Metrics, connections: usize) -> String {
        let r = Registry::new_custom(Some("livingspace".into()), None).expect("a valid prefix");
        let v = &self.voice;
        let mut all = m.collectors();
        let gauges: [(&str, &str, usize); 3] = [
            ("members", "Members in the zone", self.members),
            (
                "connections",
                "WebSocket connections open (members, watchers, those joining)",
                connections,
            ),
            (
                "encoder_complexity",
                "The mixes' Opus encoder complexity now",
                usize::from(v.encoder_complexity),
            ),
        ];
        for (name, help, value) in gauges {
            let g = IntGauge::new(name, help).expect("a valid gauge");
            g.set(i64::try_from(value).unwrap_or(i64::MAX));
            all.push(Box::new(g));
        }
        let counts: [(&str, &str, u64); 8] = [
            (
                "joins_total",
                "Members admitted since the host started",
                self.joins,
            ),
            (
                "states_relayed_total",
                "Avatar states sent to members, after interest management",
                self.states_relayed,
            ),
            (
                "mixer_ticks_total",
                "Mixer ticks (one per 20 ms frame)",
                v.ticks,
            ),
            (
                "mixer_overruns_total",
                "Mixer ticks whose work took longer than a frame",
                v.overruns,
            ),
            (
                "voice_frames_in_total",
                "Voice frames received from talkers",
                v.frames_in,
            ),
            (
                "voice_frames_out_total",
                "Mixed voice frames sent to listeners",
                v.frames_out,
            ),
            (
                "voice_bus_frames_out_total",
                "This host's talkers' frames put on the cluster bus",
                v.bus_frames_out,
            ),
            (
                "voice_bus_frames_in_total",
                "Other hosts' talkers' frames taken off the cluster bus",
                v.bus_frames_in,
            ),
        ];
        for (name, help, value) in counts {
            let c = IntCounter::new(name, help).expect("a valid counter");
            c.inc_by(value);
            all.push(Box::new(c));
        }
        if let Some(u) = &self.usage {
            let c = Counter::new(
                "process_cpu_seconds_total",
                "CPU time the host process has used",
            )
            .expect("a valid counter");
            c.inc_by(u.cpu_s.max(0.0));
            all.push(Box::new(c));
            let g = IntGauge::new(
                "process_resident_memory_bytes",
                "The host process's resident memory",
            )
            .expect("a valid gauge");
            g.set(i64::try_from(u.rss_bytes).unwrap_or(i64::MAX));
            all.push(Box::new(g));
        }
        for c in all {
            // Every name above is distinct, so none is refused.
            let _ = r.register(c);
        }
        TextEncoder::new()
            .encode_to_string(&r.gather())
            .unwrap_or_default()
    }

    /// Asks the zone and the mixer for their counters.
    pub async fn gather(zone: &Addr<Zone>, audio: &Addr<Audio>) -> Result<Self, MailboxError> {
        let z = zone.send(GetStats).await?;
        let a = audio.send(GetAudioStats).await?;
        let pid = std::process::id();
        Ok(HostStats {
            pid,
            usage: crate::host::procstat::usage(pid).ok(),
            members: z.members.len(),
            joins: z.joins,
            states_relayed: z.states_relayed,
            moderation: z.moderation,
            voice: VoiceCounters {
                ticks: a.ticks,
                overruns: a.overruns,
                overrun_kinds: a.overrun_kinds,
                frames_in: a.frames_in,
                frames_out: a.frames_out,
                bus_frames_out: a.bus_frames_out,
                bus_frames_in: a.bus_frames_in,
                latency_p50_us: a.latency_p50_us,
                latency_p99_us: a.latency_p99_us,
                encoder_complexity: a.encoder_complexity,
                complexity_steps: a.complexity_steps,
                streams: a.streams,
            },
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_exposition_carries_counts_stats_and_a_histogram() {
        let m = Metrics::default();
        m.applied();
        m.applied();
        m.refused(&world::objects::Refusal::NotSitting);
        m.limited("strokes");
        m.error(net::ErrorCode::BadValue);
        m.bytes_in.inc_by(100);
        m.voice_latency.observe(0.012);
        m.voice_latency.observe(0.3);
        let stats = HostStats {
            members: 3,
            joins: 7,
            ..HostStats::default()
        };
        let text = stats.exposition(&m, 4);
        for line in [
            "livingspace_members 3",
            "livingspace_connections 4",
            "livingspace_joins_total 7",
            "livingspace_bytes_in_total 100",
            "livingspace_intents_total{outcome=\"applied\",reason=\"\"} 2",
            "livingspace_intents_total{outcome=\"refused\",reason=\"not_sitting\"} 1",
            "livingspace_rate_limited_total{limit=\"strokes\"} 1",
            "livingspace_errors_total{code=\"bad_value\"} 1",
            "livingspace_voice_server_latency_seconds_count 2",
            "livingspace_voice_server_latency_seconds_bucket{le=\"0.015\"} 1",
            "livingspace_voice_server_latency_seconds_bucket{le=\"+Inf\"} 2",
        ] {
            assert!(text.lines().any(|l| l == line), "no `{line}` in\n{text}");
        }
    }
}
