//! The Audio actor: the host's mixer on a 20 ms clock (../shared/DESIGN.md,
//! "Processes"). Sessions hand it their members' voice frames; every tick
//! it runs [`audio::hub::Hub`] (jitter buffers, decodes, one spatial mix and
//! encode per listener who hears anyone), each member placed where its
//! avatar's drone stands at the tick's time, read from the host's pose
//! source ([`crate::host::poses`], the one the pose frames are drawn from;
//! the mixer keeps no drone of its own), and puts each
//! mix, as a voice frame, straight into its listener's connection queue
//! (`outgoing::Conn`, which the socket's writer drains). Once a minute it logs
//! the tick time (median, p99), the server-added latency and how many it
//! served.
//!
//! The host runs it on an arbiter (thread) of its own, so that a tick's
//! few milliseconds of mixing never hold up the sessions, and the
//! sessions' work never delays a tick. A tick runs as soon as every
//! talker's frame for it is in, within `audio::clock::EARLY_US` of its
//! due time, and at the latest when it is due: the frame boundary of the
//! wall clock (a timer per tick, not a polling interval).
//!
//! Server-added latency, per decoded packet: from its arrival (stamped by
//! the session that read it off the socket) to its mixes leaving, in
//! three parts: the wait for its tick (the other talkers' frames of that
//! tick, or its due time; plus the jitter buffer's depth beyond one
//! frame), the tick's lag behind its due time (timer and scheduling), and
//! the tick's own work (decode, mix, encode).
//!
//! In a cluster (docs/cluster.md, "Voice"), each frame a member of this
//! host sends is also put on the bus, once; the other hosts' frames come
//! off it as [`RemoteVoice`], for talkers the Zone names ([`RemoteTalker`]),
//! placed by their avatars here like this host's own members: they are
//! heard like them, and never mixed for.

use std::collections::BTreeMap;
use std::sync::Arc;
use std::time::{Duration, Instant};

use actix::prelude::*;
use audio::clock::{FRAME_US, MixerClock, until_frame};
use audio::hub::Hub;
use audio::jitter::JitterConfig;
use audio::mixer::MixConfig;
use audio::spatial::DistanceModel;
use net::VoiceFrame;
use tokio::sync::mpsc;
use world::AvatarId;

use crate::cluster::bus::{BusEvent, RemoteVoice};
use crate::conn::outgoing::Conn;
use crate::host::poses::Poses;

/// The zone's voice settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VoiceConfig {
    pub distance: DistanceModel,
    /// Most speakers mixed per listener.
    pub max_speakers: usize,
    /// Threads the per-listener mixes and encodes run on.
    pub threads: usize,
}

impl Default for VoiceConfig {
    fn default() -> Self {
        Self {
            distance: DistanceModel::default(),
            max_speakers: 8,
            threads: std::thread::available_parallelism().map_or(1, usize::from),
        }
    }
}

/// A member joined (or resumed): it listens through `out`, its
/// connection `conn`. The mixer puts each of its mixes straight into the
/// connection's queue, as the zone does its states (`outgoing::Conn`): a
/// frame used to go to the listener's session actor first, a message
/// across threads and a copy of the frame per listener per tick (9,000 a
/// second at 181 listeners), on the session threads that also relay
/// every avatar state.
#[derive(Message)]
#[rtype(result = "()")]
pub struct Listen {
    pub id: AvatarId,
    pub out: Conn,
    pub conn: u64,
}

/// A member's connection `conn` ended. A member that has already resumed
/// on another connection (which listens now) is not forgotten.
#[derive(Message, Debug)]
#[rtype(result = "()")]
pub struct Forget {
    pub id: AvatarId,
    pub conn: u64,
}

/// Who a moderator muted, all of them: heard by nobody from the next tick
/// on (the zone's meeting says so, `host::meeting`).
#[derive(Message, Debug)]
#[rtype(result = "()")]
pub struct Muted(pub Vec<AvatarId>);

/// A listener's own gains for some speakers (0 ignores one), replacing
/// those before; kept across the listener's reconnects until the zone
/// sends it an empty list.
#[derive(Message, Debug)]
#[rtype(result = "()")]
pub struct Gains {
    pub listener: AvatarId,
    pub gains: Vec<(AvatarId, f32)>,
}

/// A voice frame a member sent, and when its session read it.
#[derive(Message, Debug)]
#[rtype(result = "()")]
pub struct VoiceIn {
    pub id: AvatarId,
    pub frame: VoiceFrame,
    pub arrived: Instant,
}

/// A member of another host of the cluster: heard where its states place
/// it, never mixed for (its own host does that). Gone with [`Forget`].
#[derive(Message, Debug)]
#[rtype(result = "()")]
pub struct RemoteTalker {
    pub id: AvatarId,
    /// Its host: only that host's frames of it are taken.
    pub host: String,
}

/// Who talked in the last [`LEVELS_EVERY_TICKS`] ticks and how loud (the
/// loudest frame of each), for the zone's speaking indicators; an empty
/// list once everyone has fallen silent.
#[derive(Message, Debug, Clone)]
#[rtype(result = "()")]
pub struct SpeakerLevels(pub Vec<net::Speaking>);

/// Ticks (of 20 ms) between speaker levels: ten a second.
pub const LEVELS_EVERY_TICKS: u64 = 5;

/// Mixer ticks that missed their frame, by kind: ticks that began more
/// than a frame late (the thread got no core, or the ticks before it ran
/// long), ticks whose own work took more than a frame, and ticks skipped
/// to catch up. A tick both late and long counts in both. Kept by the
/// mixer ([`AudioStats`]), reported by `/stats`, and differenced over a
/// window by `livingspace load`; flattened into each, so the fields keep
/// their names in JSON.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(default)]
pub struct OverrunKinds {
    pub overruns_late: u64,
    pub overruns_long: u64,
    pub ticks_skipped: u64,
}

impl OverrunKinds {
    /// What was counted between `before` and `self`.
    #[must_use]
    pub fn since(self, before: Self) -> Self {
        Self {
            overruns_late: self.overruns_late.saturating_sub(before.overruns_late),
            overruns_long: self.overruns_long.saturating_sub(before.overruns_long),
            ticks_skipped: self.ticks_skipped.saturating_sub(before.ticks_skipped),
        }
    }
}

impl std::ops::AddAssign for OverrunKinds {
    fn add_assign(&mut self, o: Self) {
        self.overruns_late += o.overruns_late;
        self.overruns_long += o.overruns_long;
        self.ticks_skipped += o.ticks_skipped;
    }
}

/// Counters for tests and status lines.
#[derive(Message, Debug)]
#[rtype(result = "AudioStats")]
pub struct GetAudioStats;

#[derive(Debug, Clone, Default, PartialEq, Eq, serde::Serialize)]
pub struct AudioStats {
    pub ticks: u64,
    pub frames_in: u64,
    pub frames_out: u64,
    /// This host's talkers' frames put on the cluster's bus, and other
    /// hosts' frames taken off it.
    pub bus_frames_out: u64,
    pub bus_frames_in: u64,
    /// Voice bytes sent, per listener.
    pub bytes_to: BTreeMap<AvatarId, u64>,
    /// Each talker's incoming stream, as its jitter buffer saw it.
    pub streams: BTreeMap<AvatarId, StreamStats>,
    /// Server-added latency, a voice packet's arrival to its mixes leaving
    /// (median and 99th percentile, microseconds, over the last 3000).
    pub latency_p50_us: u64,
    pub latency_p99_us: u64,
    /// Ticks that missed their frame: began more than a frame after it was
    /// due, took longer than a frame, or were skipped to catch up.
    pub overruns: u64,
    /// The overruns by kind.
    #[serde(flatten)]
    pub overrun_kinds: OverrunKinds,
    /// Its parts over the same packets (99th percentiles, microseconds):
    /// arrival to its tick's due time (jitter buffer and phase), the
    /// tick's start behind its due time, and the tick's work.
    pub latency_wait_p99_us: u64,
    pub tick_lag_p99_us: u64,
    pub tick_work_p99_us: u64,
    /// The mixes' encoder complexity now, and how many times the mixer
    /// has stepped it (`audio::governor`: down while its ticks take most
    /// of a frame, up once they have room).
    pub encoder_complexity: u8,
    pub complexity_steps: u64,
}

#[derive(Debug, Clone, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct StreamStats {
    pub received: u64,
    pub played: u64,
    pub fec: u64,
    pub concealed: u64,
    pub late: u64,
    pub longest_conceal_run: u32,
    /// Frames its jitter buffer held when it last played one.
    pub depth: u32,
    /// Its interarrival jitter, microseconds.
    pub jitter_us: u64,
    /// How long before the mixer's next tick was due its latest packets
    /// (up to [`LEADS_KEPT`]) arrived, microseconds, at the 10th, 50th and
    /// 90th percentiles: a talker timed to the mixer lands
    /// `audio::clock::MARGIN_US` before (`join` and the browser page do);
    /// one at a free phase anywhere in 0–20 ms.
    #[serde(default)]
    pub lead_p10_us: u64,
    #[serde(default)]
    pub lead_p50_us: u64,
    #[serde(default)]
    pub lead_p90_us: u64,
    /// The longest wait between two of its packets' arrivals, microseconds:
    /// a frame's 20 ms, the link's jitter, and any stall before the mixer
    /// (the sender's, the network's, or this host's sessions').
    #[serde(default)]
    pub longest_gap_us: u64,
}

/// When a talker's packets arrived, for [`StreamStats`].
#[derive(Debug, Default)]
struct Arrivals {
    leads: std::collections::VecDeque<u64>,
    last_us: Option<u64>,
    longest_gap_us: u64,
}

/// Packets per talker whose lead before the tick [`StreamStats`] reports
/// (five seconds of frames).
pub const LEADS_KEPT: usize = 250;

/// Stop the clock (the host is shutting down).
#[derive(Message, Debug)]
#[rtype(result = "()")]
pub struct Stop;

/// One decoded packet's server-added latency and its parts, microseconds.
#[derive(Debug, Clone, Copy, Default)]
struct Latency {
    total: u64,
    wait: u64,
    lag: u64,
    work: u64,
}

pub struct Audio {
    hub: Hub,
    /// Where server-added latency is counted for `/metrics`.
    metrics: Option<crate::host::metrics::Metrics>,
    governor: audio::governor::Governor,
    t0: Instant,
    /// Each listener's connection (its id, and its queue).
    outs: BTreeMap<AvatarId, (u64, Conn)>,
    stats: AudioStats,
    /// Tick durations, microseconds, since the last log line.
    tick_us: Vec<u64>,
    /// Latest packets' latencies, microseconds (a ring).
    latency_us: std::collections::VecDeque<Latency>,
    served: (usize, usize),
    /// Where speaker levels go, and the loudest frame of each talker since
    /// they last went.
    levels_to: Option<Recipient<SpeakerLevels>>,
    loudest: BTreeMap<AvatarId, f32>,
    /// The last levels sent named somebody.
    levels_sent: bool,
    /// In a cluster: where this host's talkers' frames go, and the other
    /// hosts' talkers (by their host).
    bus: Option<mpsc::UnboundedSender<BusEvent>>,
    remote: BTreeMap<AvatarId, String>,
    /// Each talker's latest packets' leads before the tick (a ring), its
    /// latest arrival and its longest gap between arrivals.
    leads: BTreeMap<AvatarId, Arrivals>,
    /// Where everyone stands: the host's pose source.
    poses: Option<Arc<Poses>>,
    /// Muted by a moderator, and each listener's own gains (the meeting's,
    /// applied to whoever joins the hub).
    muted: std::collections::BTreeSet<AvatarId>,
    gains: BTreeMap<AvatarId, Vec<(AvatarId, f32)>>,
}

impl Audio {
    #[must_use]
    pub fn new(cfg: VoiceConfig, clock: MixerClock) -> Self {
        let mix = MixConfig {
            max_speakers: cfg.max_speakers.max(1),
            distance: cfg.distance,
            ..MixConfig::default()
        };
        let mut hub = Hub::new(mix, JitterConfig::default());
        hub.set_threads(cfg.threads);
        Self {
            hub,
            governor: audio::governor::Governor::new(FRAME_US),
            t0: clock.frame_zero(),
            outs: BTreeMap::new(),
            stats: AudioStats::default(),
            tick_us: Vec::new(),
            latency_us: std::collections::VecDeque::new(),
            metrics: None,
            served: (0, 0),
            levels_to: None,
            loudest: BTreeMap::new(),
            levels_sent: false,
            bus: None,
            remote: BTreeMap::new(),
            leads: BTreeMap::new(),
            poses: None,
            muted: std::collections::BTreeSet::new(),
            gains: BTreeMap::new(),
        }
    }

    /// Gives a member the hub has just taken in its mute and gains.
    fn apply_meeting(&mut self, id: AvatarId) {
        self.hub.set_muted(id, self.muted.contains(&id));
        if let Some(g) = self.gains.get(&id) {
            self.hub.set_gains(id, g);
        }
    }

    /// Counts each packet's server-added latency into `metrics` too.
    #[must_use]
    pub fn with_metrics(mut self, metrics: crate::host::metrics::Metrics) -> Self {
        self.metrics = Some(metrics);
        self
    }

    /// Places everyone where their avatars publish they stand in `poses`
    /// (on the mixer's clock: the source's starts at its frame zero).
    #[must_use]
    pub fn with_poses(mut self, poses: Arc<Poses>) -> Self {
        self.poses = Some(poses);
        self
    }

    /// Mixes by the zone's acoustic places (`audio::places`).
    #[must_use]
    pub fn with_places(mut self, places: &[world::places::Place]) -> Self {
        self.hub.set_places(places);
        self
    }

    /// Puts every frame of this host's talkers on a cluster's bus.
    #[must_use]
    pub fn with_bus(mut self, bus: mpsc::UnboundedSender<BusEvent>) -> Self {
        self.bus = Some(bus);
        self
    }

    /// Queues a packet in its talker's jitter buffer, as arrived at
    /// `arrived`. The sender's media time is its timestamp (48 kHz ticks)
    /// in microseconds.
    fn take(&mut self, id: AvatarId, seq: u16, timestamp: u32, packet: Vec<u8>, arrived: Instant) {
        let now = u64::try_from(arrived.saturating_duration_since(self.t0).as_micros())
            .unwrap_or(u64::MAX);
        let media_us = u64::from(timestamp) * 1_000 / 48;
        let a = self.leads.entry(id).or_default();
        if a.leads.len() >= LEADS_KEPT {
            a.leads.pop_front();
        }
        a.leads.push_back(FRAME_US - now % FRAME_US);
        if let Some(last) = a.last_us {
            a.longest_gap_us = a.longest_gap_us.max(now.saturating_sub(last));
        }
        a.last_us = Some(a.last_us.map_or(now, |l| l.max(now)));
        if let Err(e) = self.hub.push(id, seq, media_us, now, packet) {
            tracing::warn!(id, error = %e, "cannot take a voice stream");
        }
    }

    /// Sends who is talking (and how loud) to `to` ten times a second.
    #[must_use]
    pub fn with_levels(mut self, to: Recipient<SpeakerLevels>) -> Self {
        self.levels_to = Some(to);
        self
    }

    /// Keeps each talker's loudest frame, and every few ticks hands them
    /// on (an empty list only once, when the last talker stops).
    fn levels(&mut self, levels: &[(AvatarId, f32)]) {
        let Some(to) = &self.levels_to else { return };
        for &(id, rms) in levels {
            let l = self.loudest.entry(id).or_insert(0.0);
            *l = l.max(rms);
        }
        if !self.stats.ticks.is_multiple_of(LEVELS_EVERY_TICKS) {
            return;
        }
        if self.loudest.is_empty() && !self.levels_sent {
            return;
        }
        let list: Vec<net::Speaking> = std::mem::take(&mut self.loudest)
            .into_iter()
            .map(|(id, rms)| net::Speaking::from_rms(id, rms))
            .collect();
        self.levels_sent = !list.is_empty();
        to.do_send(SpeakerLevels(list));
    }

    fn now_us(&self) -> u64 {
        u64::try_from(self.t0.elapsed().as_micros()).unwrap_or(u64::MAX)
    }

    /// Runs every tick that is due: the clock is the wall clock, not the
    /// timer's count, so a late timer (a busy machine) catches up instead
    /// of letting the mix fall behind the talkers. More than five frames
    /// behind, it skips ahead rather than burst. Then sets the timer for
    /// the next tick's due time.
    fn catch_up(&mut self, ctx: &mut Context<Self>) {
        let due = self.now_us() / FRAME_US;
        if due > self.stats.ticks + 5 {
            self.stats.overruns += due - 1 - self.stats.ticks;
            self.stats.overrun_kinds.ticks_skipped += due - 1 - self.stats.ticks;
            self.stats.ticks = due - 1;
        }
        while self.stats.ticks < due {
            self.tick();
        }
        let wait = until_frame(self.t0, self.stats.ticks + 1);
        ctx.run_later(wait, |act, ctx| act.catch_up(ctx));
    }

    /// Runs the next tick now if every talker's frame for it is in and
    /// it is nearly due (`audio::clock::may_tick_early`); else its timer
    /// runs it when due.
    fn tick_if_ready(&mut self) {
        let due = (self.stats.ticks + 1) * FRAME_US;
        if audio::clock::may_tick_early(self.now_us(), due, self.hub.ready()) {
            self.tick();
        }
    }

    fn tick(&mut self) {
        let started = Instant::now();
        let started_us = self.now_us();
        // The frame's own time, for where everyone stands; the tick is due
        // then too.
        let now = (self.stats.ticks + 1) * FRAME_US;
        let outs = &self.outs;
        let stats = &mut self.stats;
        let poses = self.poses.as_deref();
        let place = |id, t_us: u64| poses?.get(id)?.place(t_us as f64 * 1e-6);
        let t = self.hub.tick(now, place, |id, mixed| {
            let Some((_, out)) = outs.get(&id) else {
                return;
            };
            let bytes = VoiceFrame {
                stream: 0,
                seq: mixed.seq,
                timestamp: mixed.timestamp,
                mix: mixed.mix,
                packet: mixed.packet,
            }
            .encode();
            stats.frames_out += 1;
            *stats.bytes_to.entry(id).or_default() += bytes.len() as u64;
            out.send_voice(bytes);
        });
        self.stats.ticks += 1;
        self.levels(&t.levels);
        // A tick is due once the wall clock reaches its frame's time.
        let late_us = started_us.saturating_sub(now);
        let (late, long) = (
            late_us > FRAME_US,
            started.elapsed() > Duration::from_micros(FRAME_US),
        );
        self.stats.overruns += u64::from(late || long);
        self.stats.overrun_kinds.overruns_late += u64::from(late);
        self.stats.overrun_kinds.overruns_long += u64::from(long);
        if late || long {
            // `RUST_LOG=actors::audio=debug` traces each one, to tell a
            // thread kept from its core from a tick with too much to do.
            tracing::debug!(
                tick = now / FRAME_US,
                late_us,
                work_us = started.elapsed().as_micros() as u64,
                decode_us = t.decode_us,
                place_us = t.place_us,
                mix_us = t.mix_us,
                listeners = t.listeners_served,
                talkers = t.talkers,
                "a mixer tick overran"
            );
        }
        self.served.0 = self.served.0.max(t.listeners_served);
        self.served.1 = self.served.1.max(t.talkers);
        let work_us = u64::try_from(started.elapsed().as_micros()).unwrap_or(u64::MAX);
        self.tick_us.push(work_us);
        if let Some(c) = self.governor.observe(work_us) {
            self.hub.set_complexity(c);
            tracing::info!(
                complexity = c,
                "the mixes' encoder complexity stepped (ticks took {} µs, of a {FRAME_US} µs frame)",
                work_us
            );
        }
        // The mixes have left (handed to the sessions' writers) now.
        let left = self.now_us();
        for at in t.arrivals_us {
            if self.latency_us.len() >= 3000 {
                self.latency_us.pop_front();
            }
            // An early tick is due when it starts.
            let due = now.min(started_us).max(at);
            if let Some(m) = &self.metrics {
                m.voice_latency
                    .observe(left.saturating_sub(at) as f64 / 1e6);
            }
            self.latency_us.push_back(Latency {
                total: left.saturating_sub(at),
                wait: due - at,
                lag: started_us.saturating_sub(due),
                work: left.saturating_sub(started_us.max(due)),
            });
        }
    }

    /// Median and 99th percentile of the total, and the 99th percentiles
    /// of its parts.
    fn latency_quantiles(&self) -> (u64, u64, [u64; 3]) {
        if self.latency_us.is_empty() {
            return (0, 0, [0; 3]);
        }
        let q = |part: fn(&Latency) -> u64, q: f64| {
            let mut v: Vec<u64> = self.latency_us.iter().map(part).collect();
            v.sort_unstable();
            v[((v.len() - 1) as f64 * q).round() as usize]
        };
        (
            q(|l| l.total, 0.5),
            q(|l| l.total, 0.99),
            [q(|l| l.wait, 0.99), q(|l| l.lag, 0.99), q(|l| l.work, 0.99)],
        )
    }

    fn log_minute(&mut self) {
        if self.tick_us.is_empty() {
            return;
        }
        self.tick_us.sort_unstable();
        let at = |q: f64| self.tick_us[((self.tick_us.len() - 1) as f64 * q).round() as usize];
        let (lat50, lat99, [wait99, lag99, work99]) = self.latency_quantiles();
        tracing::info!(
            latency_median_us = lat50,
            latency_p99_us = lat99,
            latency_wait_p99_us = wait99,
            tick_lag_p99_us = lag99,
            tick_work_p99_us = work99,
            ticks = self.tick_us.len(),
            median_us = at(0.5),
            p99_us = at(0.99),
            listeners = self.served.0,
            speakers = self.served.1,
            members = self.hub.members(),
            "voice mixer, last minute"
        );
        self.tick_us.clear();
        self.served = (0, 0);
    }
}

impl Actor for Audio {
    type Context = Context<Self>;

    /// Starts the 20 ms mixer clock and the per-minute log.
    fn started(&mut self, ctx: &mut Self::Context) {
        self.stats.ticks = self.now_us() / FRAME_US;
        ctx.run_later(until_frame(self.t0, self.stats.ticks + 1), |act, ctx| {
            act.catch_up(ctx);
        });
        ctx.run_interval(Duration::from_secs(60), |act, _| act.log_minute());
    }
}

impl Handler<Listen> for Audio {
    type Result = ();

    fn handle(&mut self, msg: Listen, _ctx: &mut Self::Context) {
        self.hub.join(msg.id);
        self.apply_meeting(msg.id);
        self.outs.insert(msg.id, (msg.conn, msg.out));
    }
}

impl Handler<Muted> for Audio {
    type Result = ();

    fn handle(&mut self, msg: Muted, _ctx: &mut Self::Context) {
        let now: std::collections::BTreeSet<AvatarId> = msg.0.into_iter().collect();
        for id in self.muted.symmetric_difference(&now) {
            self.hub.set_muted(*id, now.contains(id));
        }
        self.muted = now;
    }
}

impl Handler<Gains> for Audio {
    type Result = ();

    fn handle(&mut self, msg: Gains, _ctx: &mut Self::Context) {
        self.hub.set_gains(msg.listener, &msg.gains);
        if msg.gains.is_empty() {
            self.gains.remove(&msg.listener);
        } else {
            self.gains.insert(msg.listener, msg.gains);
        }
    }
}

impl Handler<Forget> for Audio {
    type Result = ();

    fn handle(&mut self, msg: Forget, _ctx: &mut Self::Context) {
        if self
            .outs
            .get(&msg.id)
            .is_some_and(|(conn, _)| *conn != msg.conn)
        {
            return;
        }
        // The end of a session here does not forget a talker of another
        // host: it resumed there, and its session here closes after.
        if msg.conn != 0 && !self.outs.contains_key(&msg.id) && self.remote.contains_key(&msg.id) {
            return;
        }
        self.hub.leave(msg.id);
        self.outs.remove(&msg.id);
        self.remote.remove(&msg.id);
        self.leads.remove(&msg.id);
    }
}

impl Handler<RemoteTalker> for Audio {
    type Result = ();

    fn handle(&mut self, msg: RemoteTalker, _ctx: &mut Self::Context) {
        self.hub.join_talker(msg.id);
        self.apply_meeting(msg.id);
        self.remote.insert(msg.id, msg.host);
    }
}

impl Handler<RemoteVoice> for Audio {
    type Result = ();

    /// Another host's talker's frame, taken as this host's own are (a
    /// frame from a host that does not own the talker is dropped).
    fn handle(&mut self, msg: RemoteVoice, _ctx: &mut Self::Context) {
        if self.remote.get(&msg.id) != Some(&msg.host) {
            tracing::debug!(id = msg.id, host = %msg.host, "voice frame of a member that host does not hold");
            return;
        }
        self.stats.bus_frames_in += 1;
        self.take(msg.id, msg.seq, msg.timestamp, msg.packet, msg.arrived);
        self.tick_if_ready();
    }
}

impl Handler<VoiceIn> for Audio {
    type Result = ();

    /// Queues the packet in the member's jitter buffer, as arrived when
    /// its session read it, and in a cluster puts it on the bus (once).
    fn handle(&mut self, msg: VoiceIn, _ctx: &mut Self::Context) {
        self.stats.frames_in += 1;
        let VoiceIn { id, frame, arrived } = msg;
        if let Some(bus) = &self.bus
            && !self.remote.contains_key(&id)
            && bus
                .send(BusEvent::Voice {
                    id,
                    seq: frame.seq,
                    timestamp: frame.timestamp,
                    packet: frame.packet.clone(),
                })
                .is_ok()
        {
            self.stats.bus_frames_out += 1;
        }
        self.take(id, frame.seq, frame.timestamp, frame.packet, arrived);
        self.tick_if_ready();
    }
}

impl Handler<GetAudioStats> for Audio {
    type Result = MessageResult<GetAudioStats>;

    fn handle(&mut self, _msg: GetAudioStats, _ctx: &mut Self::Context) -> Self::Result {
        let mut stats = self.stats.clone();
        stats.encoder_complexity = self.governor.complexity();
        stats.complexity_steps = self.governor.steps();
        let parts;
        (stats.latency_p50_us, stats.latency_p99_us, parts) = self.latency_quantiles();
        [
            stats.latency_wait_p99_us,
            stats.tick_lag_p99_us,
            stats.tick_work_p99_us,
        ] = parts;
        stats.streams = self
            .hub
            .streams()
            .into_iter()
            .map(|(id, info)| {
                let s = info.stats;
                let arrivals = self.leads.get(&id);
                let mut leads: Vec<u64> = arrivals
                    .map(|a| a.leads.iter().copied().collect())
                    .unwrap_or_default();
                leads.sort_unstable();
                let lead = |q: f64| {
                    leads
                        .get(((leads.len().max(1) - 1) as f64 * q).round() as usize)
                        .copied()
                        .unwrap_or(0)
                };
                (
                    id,
                    StreamStats {
                        received: s.received,
                        played: s.played,
                        fec: s.fec,
                        concealed: s.concealed,
                        late: s.late,
                        longest_conceal_run: s.longest_conceal_run,
                        depth: u32::try_from(info.depth).unwrap_or(u32::MAX),
                        jitter_us: (info.jitter_ms * 1e3).round() as u64,
                        lead_p10_us: lead(0.1),
                        lead_p50_us: lead(0.5),
                        lead_p90_us: lead(0.9),
                        longest_gap_us: arrivals.map_or(0, |a| a.longest_gap_us),
                    },
                )
            })
            .collect();
        MessageResult(stats)
    }
}

impl Handler<Stop> for Audio {
    type Result = ();

    fn handle(&mut self, _msg: Stop, ctx: &mut Self::Context) {
        self.log_minute();
        ctx.stop();
    }
}
