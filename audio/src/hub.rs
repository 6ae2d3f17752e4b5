//! The host's voice, as plain code: what the Audio actor (actors/src/host/
//! mixer.rs) runs every 20 ms. Each member may talk (a jitter buffer and a
//! decoder for its stream) and listens (an encoder for its mix, created the
//! first time it hears someone). A tick pops and decodes every talker's
//! frame, places everyone by their latest avatar state extrapolated to the
//! tick's time, mixes per listener and encodes; a listener who hears nobody
//! is skipped, costing no encode and getting no bytes.
//!
//! A member of another host of a cluster joins as a talker only
//! ([`Hub::join_talker`]): placed and heard like anyone, never mixed for
//! (its own host mixes for it).
//!
//! Poses: the hub keeps none of its own. Each tick asks where every member
//! stands at the tick's time (root and heading), of the pose source it is
//! given: on a host, the drones its avatars publish (one per member, the
//! same the pose frames are drawn from); outside one (benches, tests),
//! [`Drones`]. The head sits at eye height above the root, the mouth a
//! little below and ahead of it.

use std::collections::BTreeMap;
use std::sync::{Mutex, PoisonError};
use std::time::Instant;

use glam::Vec3;
use world::AvatarState;
use world::reckon::{Drone, Model};

use crate::codec::{Channels, CodecError, Decoder, Encoder, EncoderConfig, FrameMs};
use crate::jitter::{JitterBuffer, JitterConfig, Playout, Seq};
use crate::mixer::{Id, Listener, ListenerMix, MixConfig, Mixer, Talker};
use crate::spatial::HeadPose;

/// Eye height above the avatar's root, metres.
pub const EYE_HEIGHT: f32 = 1.6;
/// The mouth relative to the eyes, in the avatar's frame (down, ahead).
pub const MOUTH_BELOW_EYES: f32 = 0.1;
pub const MOUTH_AHEAD: f32 = 0.08;
/// Mix metadata goes out with every this many frames.
pub const METADATA_EVERY: u64 = 10;
/// Listeners a mixer thread takes at a time: few enough that the threads
/// share a tick's work evenly, enough that each chunk's mixes run
/// together before its encodes (see `mix_part`).
const CHUNK: usize = 8;

/// The head and mouth of an avatar whose root stands at `root` facing
/// `heading` (yaw about +Y, 0 faces +Z).
#[must_use]
pub fn head_and_mouth(root: Vec3, heading: f32) -> (HeadPose, Vec3) {
    let orientation = world::yaw_quat(heading);
    let eyes = root + Vec3::Y * EYE_HEIGHT;
    let mouth = eyes - Vec3::Y * MOUTH_BELOW_EYES + orientation * (Vec3::Z * MOUTH_AHEAD);
    (
        HeadPose {
            pos_world: eyes,
            orientation,
        },
        mouth,
    )
}

/// Members' drones of one's own (the same predictor and glide as a host's
/// drones), for a hub outside a host: fed states, placing members at a
/// tick's time ([`Hub::tick`]).
#[derive(Debug, Default)]
pub struct Drones(BTreeMap<Id, Drone>);

impl Drones {
    /// A member's latest avatar state, received at `now_us`.
    pub fn pose(&mut self, id: Id, state: AvatarState, now_us: u64) {
        self.0
            .entry(id)
            .or_insert_with(|| Drone::new(Model::Ours))
            .receive(state, now_us as f64 * 1e-6);
    }

    /// Where member `id` stands at `now_us` (root and heading), for
    /// [`Hub::tick`].
    #[must_use]
    pub fn place(&self, id: Id, now_us: u64) -> Option<(Vec3, f32)> {
        self.0.get(&id)?.pose(now_us as f64 * 1e-6)
    }
}

/// One encoded mix for one listener.
#[derive(Debug, Clone, PartialEq)]
pub struct MixedFrame {
    pub seq: Seq,
    /// Media time of the first sample, 48 kHz ticks.
    pub timestamp: u32,
    pub packet: Vec<u8>,
    /// (speaker, share 0–255) every `METADATA_EVERY` frames.
    pub mix: Option<Vec<(Id, u8)>>,
}

/// What one tick did.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct TickStats {
    pub talkers: usize,
    pub listeners_served: usize,
    pub decodes: usize,
    pub encodes: usize,
    /// Arrival times (the `push` clock) of the packets this tick decoded,
    /// for the arrival-to-departure latency.
    pub arrivals_us: Vec<u64>,
    /// Each talker's loudness this tick: the RMS of its decoded frame
    /// (full scale 1.0), for speaking indicators.
    pub levels: Vec<(Id, f32)>,
    /// Where the tick's time went, microseconds: the talkers' jitter
    /// buffers and decodes; the members' poses and the talkers' signals
    /// (`Mixer::begin`); the listeners' mixes and encodes, on every
    /// thread, from the first chunk taken to the last one done.
    pub decode_us: u64,
    pub place_us: u64,
    pub mix_us: u64,
}

/// One talker's incoming stream, as its jitter buffer sees it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StreamInfo {
    pub stats: crate::jitter::JitterStats,
    /// Frames held when it last played one ([`JitterBuffer::depth`]).
    pub depth: usize,
    pub jitter_ms: f64,
}

#[derive(Debug)]
struct Member {
    talk: Option<(JitterBuffer, Decoder)>,
    pcm: Vec<f32>,
    talking: bool,
    /// Mixed for (a member of this host), or only heard (of another).
    listens: bool,
    /// Heard by nobody (a moderator muted it): decoded, never mixed.
    muted: bool,
    mix: ListenerMix,
    encoder: Option<Encoder>,
    seq: Seq,
    frames_out: u64,
    out: Vec<f32>,
}

#[derive(Debug)]
pub struct Hub {
    mixer: Mixer,
    jitter: JitterConfig,
    members: BTreeMap<Id, Member>,
    ticks: u64,
    /// Threads the per-listener mix and encode run on.
    threads: usize,
    /// The mixes' encoder complexity (`governor`).
    complexity: u8,
    /// Worker threads that panicked, and the first one's cause.
    worker_failures: u64,
    first_failure: Option<String>,
    /// Tests make the workers panic to see their share mixed anyway.
    #[cfg(test)]
    fail_workers: bool,
}

impl Hub {
    #[must_use]
    pub fn new(mix: MixConfig, jitter: JitterConfig) -> Self {
        Self {
            mixer: Mixer::new(mix),
            jitter,
            members: BTreeMap::new(),
            ticks: 0,
            threads: 1,
            complexity: EncoderConfig::mix_down().complexity,
            worker_failures: 0,
            first_failure: None,
            #[cfg(test)]
            fail_workers: false,
        }
    }

    /// How many times a worker thread panicked mixing its share of the
    /// listeners, and why the first one did (its share was then mixed on
    /// the ticking thread, see [`Hub::tick`]).
    #[must_use]
    pub fn worker_failures(&self) -> (u64, Option<&str>) {
        (self.worker_failures, self.first_failure.as_deref())
    }

    /// Runs the listeners' mixes and encodes on `n` threads (the host uses
    /// the machine's cores; 1 keeps everything on the caller's thread).
    pub fn set_threads(&mut self, n: usize) {
        self.threads = n.max(1);
    }

    /// Encodes the mixes at `complexity` from the next tick on (the Audio
    /// actor steps it with `audio::governor::Governor`).
    pub fn set_complexity(&mut self, complexity: u8) {
        self.complexity = complexity;
    }

    #[must_use]
    pub fn members(&self) -> usize {
        self.members.len()
    }

    /// The jitter buffer of every member who has talked: its counters,
    /// depth and measured jitter.
    #[must_use]
    pub fn streams(&self) -> BTreeMap<Id, StreamInfo> {
        self.members
            .iter()
            .filter_map(|(id, m)| {
                m.talk.as_ref().map(|(jb, _)| {
                    let info = StreamInfo {
                        stats: jb.stats(),
                        depth: jb.depth(),
                        jitter_ms: jb.jitter_ms(),
                    };
                    (*id, info)
                })
            })
            .collect()
    }

    /// A member joined: it listens from now on.
    pub fn join(&mut self, id: Id) {
        self.add(id, true);
    }

    /// A member whose listening is done elsewhere (a member of another
    /// host): it is heard where its pose places it, and never mixed for.
    pub fn join_talker(&mut self, id: Id) {
        self.add(id, false);
    }

    fn add(&mut self, id: Id, listens: bool) {
        let frame = self.mixer.config().frame;
        let mix = ListenerMix::new(self.mixer.config());
        self.members.entry(id).or_insert(Member {
            talk: None,
            pcm: vec![0.0; frame],
            talking: false,
            listens,
            muted: false,
            mix,
            encoder: None,
            seq: 0,
            frames_out: 0,
            out: vec![0.0; 2 * frame],
        });
    }

    /// The zone's acoustic places (`world::places`, applied by
    /// `crate::places`), from the next tick on.
    pub fn set_places(&mut self, places: &[world::places::Place]) {
        self.mixer.set_places(crate::places::Places::new(places));
    }

    /// Member `id` is heard by nobody (`muted`), or by everyone again,
    /// from the next tick on.
    pub fn set_muted(&mut self, id: Id, muted: bool) {
        if let Some(m) = self.members.get_mut(&id) {
            m.muted = muted;
        }
    }

    /// Listener `id`'s own gains for some speakers (see
    /// [`ListenerMix::set_gains`]), from the next tick on.
    pub fn set_gains(&mut self, id: Id, gains: &[(Id, f32)]) {
        if let Some(m) = self.members.get_mut(&id) {
            m.mix.set_gains(gains);
        }
    }

    pub fn leave(&mut self, id: Id) {
        self.members.remove(&id);
        self.mixer.remove(id);
    }

    /// A voice packet from member `id`. False when dropped (not a member,
    /// late, duplicate, or a bad decoder).
    pub fn push(
        &mut self,
        id: Id,
        seq: Seq,
        media_us: u64,
        arrival_us: u64,
        packet: Vec<u8>,
    ) -> Result<bool, CodecError> {
        let Some(m) = self.members.get_mut(&id) else {
            return Ok(false);
        };
        if m.talk.is_none() {
            m.talk = Some((
                JitterBuffer::new(self.jitter),
                Decoder::new(Channels::Mono, FrameMs::Twenty)?,
            ));
        }
        let (jb, _) = m.talk.as_mut().expect("just set");
        Ok(jb.push(seq, media_us, arrival_us, packet))
    }

    /// Whether every talker's next frame is in: each stream that is
    /// playing holds the frame the next tick plays, and one at least is
    /// playing. The host's mixer then runs that tick at once instead of
    /// waiting for its due time (`clock::may_tick_early`).
    ///
    /// Only while every playing stream is steady (its jitter, measured over
    /// sixteen packets at least, calls for one frame,
    /// `JitterBuffer::steady`): a stream under jitter holds
    /// frames to give late packets time to come, measured against ticks
    /// at their due times, and ticks run early would take that time away
    /// (under 30 ms of jitter, a tick 15 ms early concealed three frames
    /// in a row of a stream that lost one: tests/voice.rs).
    #[must_use]
    pub fn ready(&self) -> bool {
        let mut any = false;
        for (jb, _) in self.members.values().filter_map(|m| m.talk.as_ref()) {
            if jb.playing() {
                if !jb.next_ready() || !jb.steady() {
                    return false;
                }
                any = true;
            }
        }
        any
    }

    /// One 20 ms tick at host time `now_us`: decode, mix, encode, each
    /// member placed where `place(id, now_us)` says it stands then (root
    /// and heading; one it does not place is neither heard nor mixed for);
    /// `send` gets every listener's frame (listeners who hear nobody get
    /// none).
    pub fn tick(
        &mut self,
        now_us: u64,
        place: impl Fn(Id, u64) -> Option<(Vec3, f32)>,
        mut send: impl FnMut(Id, MixedFrame),
    ) -> TickStats {
        let mut stats = TickStats::default();
        let began = Instant::now();
        for (id, m) in &mut self.members {
            m.talking = false;
            let Some((jb, dec)) = m.talk.as_mut() else {
                continue;
            };
            let r = match jb.pop() {
                Playout::Packet(p) => dec.decode(&p, &mut m.pcm),
                Playout::Fec(p) => dec.decode_fec(&p, &mut m.pcm),
                Playout::Conceal => dec.conceal(&mut m.pcm),
                Playout::Idle => continue,
            };
            stats.decodes += 1;
            stats.arrivals_us.extend(jb.take_last_arrival());
            // A packet libopus cannot decode (a hostile or broken sender)
            // is concealed; the stream goes on.
            if r.is_err() {
                let _ = dec.conceal(&mut m.pcm);
            }
            if m.muted {
                // Its stream goes on (the jitter buffer stays in step), but
                // nobody hears it or sees it talk.
                continue;
            }
            m.talking = true;
            let energy: f32 = m.pcm.iter().map(|x| x * x).sum();
            stats
                .levels
                .push((*id, (energy / m.pcm.len().max(1) as f32).sqrt()));
        }
        let decoded = Instant::now();
        let poses: BTreeMap<Id, (HeadPose, Vec3)> = self
            .members
            .keys()
            .filter_map(|id| {
                let (root, heading) = place(*id, now_us)?;
                Some((*id, head_and_mouth(root, heading)))
            })
            .collect();
        let talkers: Vec<Talker<'_>> = self
            .members
            .iter()
            .filter(|(_, m)| m.talking)
            .filter_map(|(id, m)| {
                poses.get(id).map(|(_, mouth)| Talker {
                    id: *id,
                    mouth_world: *mouth,
                    pcm: &m.pcm,
                })
            })
            .collect();
        stats.talkers = talkers.len();
        self.mixer.begin(&talkers);
        drop(talkers);
        self.ticks += 1;
        let timestamp = (self.ticks * self.mixer.config().frame as u64) as u32;
        let mixer = &self.mixer;
        let complexity = self.complexity;
        let placed = Instant::now();
        let mut work: Vec<(Id, HeadPose, &mut Member)> = self
            .members
            .iter_mut()
            .filter(|(_, m)| m.listens)
            .filter_map(|(id, m)| poses.get(id).map(|(head, _)| (*id, *head, m)))
            .collect();
        #[cfg(test)]
        let fail = self.fail_workers;
        #[cfg(not(test))]
        let fail = false;
        let mut results: Vec<Option<Vec<(Id, MixedFrame)>>> =
            if self.threads > 1 && work.len() > CHUNK {
                // The listeners in small chunks, handed out one at a time to
                // whichever thread is free: this one and the others started
                // for this tick. A thread that gets no core for a while (the
                // machine is busy, or the scheduler put it behind this one)
                // then takes fewer chunks instead of holding up the tick with
                // a fixed share (a fixed half each made the tick's p99 twice
                // its median).
                let chunks = work.len().div_ceil(CHUNK);
                let queue = Mutex::new(work.chunks_mut(CHUNK).enumerate());
                let done = Mutex::new(vec![None; chunks]);
                let run = || {
                    loop {
                        // The guard goes at the end of this statement: a
                        // panicking mix never holds the lock.
                        let next = queue.lock().unwrap_or_else(PoisonError::into_inner).next();
                        let Some((i, part)) = next else { break };
                        let frames = mix_part(mixer, part, timestamp, complexity);
                        done.lock().unwrap_or_else(PoisonError::into_inner)[i] = Some(frames);
                    }
                };
                let failures = std::thread::scope(|s| {
                    let handles: Vec<_> = (1..self.threads)
                        .map(|_| {
                            s.spawn(|| {
                                assert!(!fail, "a worker made to fail (test)");
                                run();
                            })
                        })
                        .collect();
                    run();
                    handles
                        .into_iter()
                        .filter_map(|h| h.join().err().map(|e| panic_message(e.as_ref())))
                        .collect::<Vec<_>>()
                });
                // A worker that panicked (a bug) must not silently drop its
                // listeners' frames: say so (the first time, with its cause;
                // the count goes on in `worker_failures`). The chunk it held
                // is mixed again below, on this thread.
                for cause in failures {
                    self.worker_failures += 1;
                    if self.first_failure.is_none() {
                        tracing::error!(
                            "a mixer worker panicked ({cause}); the other threads mix its listeners"
                        );
                        self.first_failure = Some(cause);
                    }
                }
                done.into_inner().unwrap_or_else(PoisonError::into_inner)
            } else {
                vec![Some(mix_part(mixer, &mut work, timestamp, complexity))]
            };
        // A chunk left unmixed by a panicking worker: mixed here. A bug
        // that strikes every time then panics here too, as it would on one
        // thread, instead of muting a part of the room.
        for (i, r) in results.iter_mut().enumerate() {
            if r.is_none() {
                let end = ((i + 1) * CHUNK).min(work.len());
                *r = Some(mix_part(
                    mixer,
                    &mut work[i * CHUNK..end],
                    timestamp,
                    complexity,
                ));
            }
        }
        let mixed = Instant::now();
        let micros = |a: Instant, b: Instant| {
            u64::try_from(b.saturating_duration_since(a).as_micros()).unwrap_or(u64::MAX)
        };
        stats.decode_us = micros(began, decoded);
        stats.place_us = micros(decoded, placed);
        stats.mix_us = micros(placed, mixed);
        let results = results.into_iter().flatten();
        for (id, frame) in results.into_iter().flatten() {
            stats.listeners_served += 1;
            stats.encodes += 1;
            send(id, frame);
        }
        stats
    }
}

/// What a panic said, for the log.
fn panic_message(payload: &(dyn std::any::Any + Send)) -> String {
    payload
        .downcast_ref::<&str>()
        .map(|s| (*s).to_string())
        .or_else(|| payload.downcast_ref::<String>().cloned())
        .unwrap_or_else(|| "a panic without a message".to_string())
}

fn mix_part(
    mixer: &Mixer,
    part: &mut [(Id, HeadPose, &mut Member)],
    timestamp: u32,
    complexity: u8,
) -> Vec<(Id, MixedFrame)> {
    // Mix everyone first, then encode: the talkers' signals stay in cache
    // through all the mixes instead of being evicted by each encoder's
    // state (interleaved, the mixes took 1.2× the encodes' time; apart, 0.33×:
    // `cargo bench -p audio --bench mixer`).
    let infos: Vec<Option<crate::mixer::MixInfo>> = part
        .iter_mut()
        .map(|(id, head, m)| {
            let listener = Listener {
                id: *id,
                head: *head,
            };
            mixer.mix_with(&mut m.mix, &listener, &mut m.out)
        })
        .collect();
    let mut out = Vec::new();
    for ((id, _, m), info) in part.iter_mut().zip(infos) {
        let Some(info) = info else { continue };
        if m.encoder.is_none() {
            let cfg = EncoderConfig {
                complexity,
                ..EncoderConfig::mix_down()
            };
            match Encoder::new(cfg) {
                Ok(e) => m.encoder = Some(e),
                Err(_) => continue,
            }
        }
        let Some(enc) = m.encoder.as_mut() else {
            continue;
        };
        if enc.config().complexity != complexity {
            // A setting libopus refuses leaves the encoder as it was.
            let _ = enc.set_complexity(complexity);
        }
        let Ok(packet) = enc.encode(&m.out) else {
            continue;
        };
        let mix = m.frames_out.is_multiple_of(METADATA_EVERY).then(|| {
            info.speakers
                .iter()
                .map(|(s, share)| (*s, (share * 255.0).round().clamp(0.0, 255.0) as u8))
                .collect()
        });
        out.push((
            *id,
            MixedFrame {
                seq: m.seq,
                timestamp,
                packet,
                mix,
            },
        ));
        m.seq = m.seq.wrapping_add(1);
        m.frames_out += 1;
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn at(x: f32) -> AvatarState {
        AvatarState {
            pos_world: Vec3::new(x, 0.0, 0.0),
            ..AvatarState::default()
        }
    }

    #[test]
    fn a_talker_only_member_is_heard_and_never_mixed_for() {
        let mut hub = Hub::new(MixConfig::default(), JitterConfig::default());
        let mut drones = Drones::default();
        hub.join(1);
        hub.join_talker(2);
        hub.join_talker(3);
        drones.pose(1, at(0.0), 0);
        drones.pose(2, at(2.0), 0);
        drones.pose(3, at(-2.0), 0);
        let mut enc = Encoder::new(EncoderConfig::voice_up()).unwrap();
        let mut src = crate::Source::open(&crate::SourceSpec::Sine(440.0)).unwrap();
        let mut pcm = vec![0.0; 960];
        let mut got: BTreeMap<Id, usize> = BTreeMap::new();
        let mut encodes = 0;
        for t in 0..20u64 {
            src.fill(&mut pcm);
            let p = enc.encode(&pcm).unwrap();
            assert!(
                hub.push(2, t as u16, t * 20_000, t * 20_000, p.clone())
                    .unwrap()
            );
            assert!(hub.push(3, t as u16, t * 20_000, t * 20_000, p).unwrap());
            encodes += hub
                .tick(
                    t * 20_000,
                    |id, t| drones.place(id, t),
                    |id, _| {
                        *got.entry(id).or_default() += 1;
                    },
                )
                .encodes;
        }
        // Only the listener of this hub gets mixes (the two talkers hear
        // each other on their own host), and only its mix is encoded.
        assert_eq!(got.keys().copied().collect::<Vec<_>>(), [1]);
        assert!(got[&1] >= 15, "{got:?}");
        assert_eq!(encodes, got[&1]);
    }

    #[test]
    fn a_muted_talker_is_heard_by_nobody_from_the_next_tick_and_again_once_lifted() {
        let mut hub = Hub::new(MixConfig::default(), JitterConfig::default());
        let mut drones = Drones::default();
        for id in 1..=2 {
            hub.join(id);
        }
        drones.pose(1, at(0.0), 0);
        drones.pose(2, at(2.0), 0);
        let mut enc = Encoder::new(EncoderConfig::voice_up()).unwrap();
        let mut src = crate::Source::open(&crate::SourceSpec::Sine(440.0)).unwrap();
        let mut pcm = vec![0.0; 960];
        let mut heard = Vec::new();
        for t in 0..30u64 {
            if t == 10 {
                hub.set_muted(2, true);
            }
            if t == 20 {
                hub.set_muted(2, false);
            }
            src.fill(&mut pcm);
            let p = enc.encode(&pcm).unwrap();
            assert!(hub.push(2, t as u16, t * 20_000, t * 20_000, p).unwrap());
            let mut got = false;
            let stats = hub.tick(
                t * 20_000,
                |id, t| drones.place(id, t),
                |id, _| {
                    got |= id == 1;
                },
            );
            heard.push((got, stats.levels.iter().any(|(id, _)| *id == 2)));
        }
        // Heard (and shown talking) before, from the first tick muted on
        // nothing, and back once lifted.
        assert!(heard[5..10].iter().all(|h| *h == (true, true)), "{heard:?}");
        assert!(
            heard[10..20].iter().all(|h| *h == (false, false)),
            "{heard:?}"
        );
        assert!(heard[22..].iter().all(|h| *h == (true, true)), "{heard:?}");
    }

    #[test]
    fn listeners_hear_others_never_themselves_and_silence_costs_nothing() {
        let mut hub = Hub::new(MixConfig::default(), JitterConfig::default());
        let mut drones = Drones::default();
        for id in 1..=3 {
            hub.join(id);
        }
        drones.pose(1, at(0.0), 0);
        drones.pose(2, at(2.0), 0);
        drones.pose(3, at(50.0), 0);
        let mut enc = Encoder::new(EncoderConfig::voice_up()).unwrap();
        let mut src = crate::Source::open(&crate::SourceSpec::Sine(440.0)).unwrap();
        let mut pcm = vec![0.0; 960];
        let mut got: BTreeMap<Id, usize> = BTreeMap::new();
        for t in 0..20u64 {
            src.fill(&mut pcm);
            let p = enc.encode(&pcm).unwrap();
            assert!(hub.push(2, t as u16, t * 20_000, t * 20_000, p).unwrap());
            hub.tick(
                t * 20_000,
                |id, t| drones.place(id, t),
                |id, f| {
                    assert!(
                        f.mix
                            .as_ref()
                            .is_none_or(|m| m.iter().all(|(s, _)| *s == 2))
                    );
                    *got.entry(id).or_default() += 1;
                },
            );
        }
        // Speaker 2's level is a sine's (RMS 0.5 of its peak); nobody else
        // talks.
        let levels = hub
            .tick(20 * 20_000, |id, t| drones.place(id, t), |_, _| {})
            .levels;
        assert_eq!(levels.len(), 1, "{levels:?}");
        let (who, rms) = levels[0];
        assert_eq!(who, 2);
        assert!(rms > 0.05 && rms < 1.0, "{rms}");
        // Listener 1 hears speaker 2; speaker 2 hears nobody; 3 is too far.
        assert!(got.get(&1).copied().unwrap_or(0) >= 15, "{got:?}");
        assert_eq!(got.get(&2), None);
        assert_eq!(got.get(&3), None);
    }

    #[test]
    fn a_tick_is_ready_once_every_playing_talker_has_its_next_frame() {
        let mut hub = Hub::new(MixConfig::default(), JitterConfig::default());
        let mut drones = Drones::default();
        for id in 1..=3 {
            hub.join(id);
            drones.pose(id, at(id as f32), 0);
        }
        let mut enc = Encoder::new(EncoderConfig::voice_up()).unwrap();
        let p = enc.encode(&[0.1; 960]).unwrap();
        // Nobody talks yet: nothing to wait for, the tick runs when due.
        assert!(!hub.ready());
        // Two talkers start (their jitter buffers take three packets to
        // begin playing, and sixteen to know their jitter).
        for t in 0..18u64 {
            for id in [1, 2] {
                hub.push(id, t as u16, t * 20_000, t * 20_000, p.clone())
                    .unwrap();
            }
            hub.tick(t * 20_000, |id, t| drones.place(id, t), |_, _| {});
            assert!(!hub.ready(), "tick {t}");
        }
        // Both played their newest frame; the next ones are missing.
        hub.push(1, 18, 360_000, 360_000, p.clone()).unwrap();
        assert!(!hub.ready(), "talker 2's frame is still to come");
        hub.push(2, 18, 360_000, 361_000, p.clone()).unwrap();
        assert!(hub.ready());
        hub.tick(360_000, |id, t| drones.place(id, t), |_, _| {});
        assert!(!hub.ready());
        // A jittery talker's ticks stay on the clock, its frames in or not.
        for t in 19..40u64 {
            let wobble = if t % 2 == 0 { 0 } else { 35_000 };
            hub.push(1, t as u16, t * 20_000, t * 20_000, p.clone())
                .unwrap();
            hub.push(2, t as u16, t * 20_000, t * 20_000 + wobble, p.clone())
                .unwrap();
        }
        assert!(!hub.ready(), "{:?}", hub.streams());
    }

    #[test]
    fn threads_give_the_same_frames() {
        let (one, _) = many_listening(1, false);
        // Everyone but the talker, from the third tick (the jitter buffer
        // waits for three packets to measure the jitter).
        assert_eq!(one.len(), 4 * 19);
        assert_eq!(one, many_listening(3, false).0);
    }

    /// A worker that panics is told of and its listeners are mixed anyway,
    /// the frames the same as on one thread.
    #[test]
    fn a_panicking_worker_loses_no_listener_frames() {
        let (frames, failures) = many_listening(3, true);
        assert_eq!(frames, many_listening(1, false).0);
        // Two workers each tick (the ticking thread mixes every chunk
        // then), six ticks.
        assert_eq!(failures.0, 12, "{failures:?}");
        assert!(
            failures
                .1
                .as_ref()
                .is_some_and(|c| c.contains("made to fail")),
            "{failures:?}"
        );
    }

    /// How many workers failed, and the first one's cause.
    type Failures = (u64, Option<String>);

    /// Twenty listeners (three chunks) on `threads`, member 1 talking for
    /// six ticks: the frames sent, and the workers' failures.
    fn many_listening(threads: usize, fail: bool) -> (Vec<(Id, MixedFrame)>, Failures) {
        let run = |threads| {
            let mut hub = Hub::new(MixConfig::default(), JitterConfig::default());
            let mut drones = Drones::default();
            hub.fail_workers = fail;
            hub.set_threads(threads);
            for id in 1..=20 {
                hub.join(id);
                drones.pose(id, at(id as f32 * 0.5), 0);
            }
            let mut enc = Encoder::new(EncoderConfig::voice_up()).unwrap();
            let mut frames = Vec::new();
            for t in 0..6u64 {
                let p = enc
                    .encode(&crate::codec::tests::sine(300.0, 960, t as usize * 960))
                    .unwrap();
                hub.push(1, t as u16, t * 20_000, t * 20_000, p).unwrap();
                hub.tick(
                    t * 20_000,
                    |id, t| drones.place(id, t),
                    |id, f| frames.push((id, f)),
                );
            }
            let (n, cause) = hub.worker_failures();
            (frames, (n, cause.map(str::to_string)))
        };
        run(threads)
    }

    #[test]
    fn the_mouth_is_ahead_of_the_eyes() {
        let (head, mouth) = head_and_mouth(Vec3::new(0.5, 0.0, 0.0), 0.0);
        assert!((head.pos_world - Vec3::new(0.5, EYE_HEIGHT, 0.0)).length() < 1e-6);
        assert!(mouth.z > 0.0 && mouth.y < head.pos_world.y);
        let (_, mouth) = head_and_mouth(Vec3::ZERO, std::f32::consts::FRAC_PI_2);
        assert!(
            mouth.x > 0.05,
            "facing +X, the mouth is ahead on +X: {mouth}"
        );
    }

    #[test]
    fn a_walker_is_placed_where_the_drone_predicts() {
        let mut drones = Drones::default();
        let s = AvatarState {
            time_us: 0,
            velocity_world: Vec3::new(1.0, 0.0, 0.0),
            motion: world::MotionState::Walking,
            ..AvatarState::default()
        };
        drones.pose(1, s, 0);
        let (root, _) = drones.place(1, 500_000).unwrap();
        assert!((root.x - 0.5).abs() < 0.05, "{root}");
    }
}
