//! The per-listener mixer: for every listener, the audible speakers (never
//! the listener itself, never one beyond the zone's maximum distance),
//! ranked by loudness over distance, the loudest K placed by the panner and
//! summed, then a limiter so the sum never clips (let alone wraps).
//!
//! One [`Mixer`] serves a whole zone. Each tick it takes every talker's
//! decoded frame and mouth position and every listener's head pose, and
//! hands back, per listener that hears anyone, one stereo frame and what
//! went into it. A listener who hears nobody costs a distance check per
//! talker and gets no frame (the host then encodes and sends nothing).
//!
//! A zone with acoustic places ([`Mixer::set_places`]) hears by their rules
//! instead of the distance model alone (`crate::places`): a talker's place
//! is where its mouth stands, a listener's where its head does, and a
//! pair whose places change glides to its new gain over 200 ms.

use std::collections::HashMap;

use glam::Vec3;

use crate::places::{Glide, Pitch, PlaceIx, Places};
use crate::spatial::{
    DistanceModel, EarFilters, EarSums, Geometry, HeadModel, HeadPose, SpeakerSignal, Voice,
    geometry,
};

/// Who is who: avatar ids.
pub type Id = u64;

/// Below this RMS a talker counts as silent (about −80 dBFS).
pub const SILENCE_RMS: f32 = 1e-4;

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MixConfig {
    /// Most speakers mixed per listener.
    pub max_speakers: usize,
    pub distance: DistanceModel,
    pub head: HeadModel,
    /// Peak the limiter holds the mix under.
    pub ceiling: f32,
    /// Samples per channel per frame.
    pub frame: usize,
}

impl Default for MixConfig {
    fn default() -> Self {
        Self {
            max_speakers: 8,
            distance: DistanceModel::default(),
            head: HeadModel::default(),
            ceiling: 0.95,
            frame: 960,
        }
    }
}

/// One talker's input this tick.
#[derive(Debug, Clone, Copy)]
pub struct Talker<'a> {
    pub id: Id,
    pub mouth_world: Vec3,
    /// One mono frame.
    pub pcm: &'a [f32],
}

/// One listener this tick.
#[derive(Debug, Clone, Copy)]
pub struct Listener {
    pub id: Id,
    pub head: HeadPose,
}

/// What one listener's mix held.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct MixInfo {
    /// (speaker, share of the mix's energy in [0, 1]: each voice's energy at
    /// the ears before the head's shadow, `spatial::Voice::accumulate`),
    /// loudest first.
    pub speakers: Vec<(Id, f32)>,
    /// Gain the limiter applied at the frame's end (1 = none).
    pub limiter_gain: f32,
}

/// A brick-wall limiter with a short look-ahead inside the frame: the gain
/// drops smoothly ahead of a peak and recovers slowly, so the output never
/// exceeds the ceiling and never wraps.
#[derive(Debug, Clone)]
pub struct Limiter {
    gain: f32,
    ceiling: f32,
    /// Each block's gain, reused from frame to frame.
    need: Vec<f32>,
}

/// Samples per limiter block (1 ms).
const BLOCK: usize = 48;

impl Limiter {
    #[must_use]
    pub fn new(ceiling: f32) -> Self {
        Self {
            gain: 1.0,
            ceiling,
            need: Vec::new(),
        }
    }

    #[must_use]
    pub fn gain(&self) -> f32 {
        self.gain
    }

    /// Limits interleaved stereo in place.
    pub fn process(&mut self, stereo: &mut [f32]) {
        let frames = stereo.len() / 2;
        let blocks = frames.div_ceil(BLOCK);
        let mut need = std::mem::take(&mut self.need);
        need.clear();
        need.extend((0..blocks).map(|b| {
            let s = &stereo[2 * b * BLOCK..(2 * ((b + 1) * BLOCK).min(frames))];
            let peak = s.iter().fold(0.0f32, |m, x| m.max(x.abs()));
            if peak > self.ceiling {
                self.ceiling / peak
            } else {
                1.0
            }
        }));
        // Attack: reach a block's gain by its start (the previous block
        // ramps down); release: about 50 ms.
        let release = 1.0 - (-1.0 / (0.05 * 48_000.0f32)).exp();
        for b in 0..blocks {
            let target = need[b].min(need.get(b + 1).copied().unwrap_or(1.0));
            let (start, end) = (b * BLOCK, ((b + 1) * BLOCK).min(frames));
            if target == 1.0 && self.gain == 1.0 {
                // Nothing to limit and no gain to recover: the samples
                // pass as they are (none is above the ceiling).
                continue;
            }
            let ramp_from = self.gain;
            for i in start..end {
                if target < ramp_from {
                    let t = (i - start + 1) as f32 / (end - start) as f32;
                    self.gain = ramp_from + (target - ramp_from) * t;
                } else {
                    self.gain += (target - self.gain) * release;
                    if (target - self.gain).abs() < 1e-6 {
                        // Within 10⁻⁵ dB: land on it (f32 would creep
                        // towards it forever).
                        self.gain = target;
                    }
                }
                let g = self.gain.min(need[b]);
                for c in 0..2 {
                    let x = &mut stereo[2 * i + c];
                    // The clamp only guards against rounding: the gain
                    // already holds the peak under the ceiling.
                    *x = (*x * g).clamp(-self.ceiling, self.ceiling);
                }
            }
        }
        self.need = need;
    }
}

/// What one listener's mix keeps from tick to tick: each voice's panner
/// state, the ear filters all its voices share, and the limiter. Separate
/// from the [`Mixer`] so that listeners can be mixed on several threads at
/// once.
#[derive(Debug)]
pub struct ListenerMix {
    voices: HashMap<Id, Voice>,
    ears: EarFilters,
    sums: EarSums,
    limiter: Limiter,
    /// (loudness, speaker, gain, where it is), reused from tick to tick.
    ranked: Vec<(f32, Id, f32, Geometry)>,
    /// The listener's own gain for some speakers (1 for the others; 0
    /// hears nothing of them).
    gains: HashMap<Id, f32>,
    /// Each talker's glide between places (a zone with places only).
    glides: HashMap<Id, Glide>,
}

impl ListenerMix {
    #[must_use]
    pub fn new(cfg: &MixConfig) -> Self {
        Self {
            voices: HashMap::new(),
            ears: EarFilters::default(),
            sums: EarSums::default(),
            limiter: Limiter::new(cfg.ceiling),
            ranked: Vec::new(),
            gains: HashMap::new(),
            glides: HashMap::new(),
        }
    }

    /// The listener's own gains for these speakers (linear, 0–2; the
    /// others at 1), replacing any before.
    pub fn set_gains(&mut self, gains: &[(Id, f32)]) {
        self.gains = gains
            .iter()
            .filter(|(_, g)| g.is_finite())
            .map(|&(id, g)| (id, g.clamp(0.0, 2.0)))
            .collect();
    }
}

/// The talkers of one tick, shared by every listener's mix.
#[derive(Debug)]
pub struct Mixer {
    cfg: MixConfig,
    /// Each talker's signal, mouth, loudness, place and pitch (a zone
    /// with places only: `places::Pitch`).
    signals: HashMap<Id, (SpeakerSignal, Vec3, f32, Option<PlaceIx>, Pitch)>,
    places: Places,
    /// Listener states for the simple one-thread [`Mixer::mix`].
    listeners: HashMap<Id, ListenerMix>,
}

impl Mixer {
    #[must_use]
    pub fn new(cfg: MixConfig) -> Self {
        Self {
            cfg,
            signals: HashMap::new(),
            places: Places::default(),
            listeners: HashMap::new(),
        }
    }

    /// The zone's acoustic places, from the next tick on.
    pub fn set_places(&mut self, places: Places) {
        self.places = places;
    }

    /// The zone's acoustic places.
    #[must_use]
    pub fn places(&self) -> &Places {
        &self.places
    }

    #[must_use]
    pub fn config(&self) -> &MixConfig {
        &self.cfg
    }

    /// Forgets a member who left (as listener and as speaker).
    pub fn remove(&mut self, id: Id) {
        self.signals.remove(&id);
        self.listeners.remove(&id);
        for l in self.listeners.values_mut() {
            l.voices.remove(&id);
            l.glides.remove(&id);
        }
    }

    /// Starts a tick: takes every talker's frame. Talkers absent this tick
    /// are silent (their history keeps for the delay lines' tails).
    pub fn begin(&mut self, talkers: &[Talker<'_>]) {
        let frame = self.cfg.frame;
        self.signals
            .retain(|id, _| talkers.iter().any(|t| t.id == *id));
        for t in talkers {
            let e = self.signals.entry(t.id).or_insert_with(|| {
                (
                    SpeakerSignal::new(frame),
                    t.mouth_world,
                    0.0,
                    None,
                    Pitch::default(),
                )
            });
            e.0.push(t.pcm);
            e.1 = t.mouth_world;
            if !self.places.is_empty() {
                e.3 = self.places.at(t.mouth_world.x, t.mouth_world.z);
                e.4.hear(t.pcm);
            }
            let n = e.0.current().len().max(1) as f32;
            e.2 = (e.0.current().iter().map(|x| x * x).sum::<f32>() / n).sqrt();
        }
    }

    /// Mixes `listener`'s frame into `out` (interleaved stereo, one frame,
    /// overwritten). Returns `None`, leaving `out` untouched, when the
    /// listener hears nobody: no talker within earshot sent a frame. One
    /// whose talkers within earshot are all silent this frame gets the
    /// silence (and the ear filters' tails), naming no speaker.
    pub fn mix(&mut self, listener: &Listener, out: &mut [f32]) -> Option<MixInfo> {
        let mut state = self
            .listeners
            .remove(&listener.id)
            .unwrap_or_else(|| ListenerMix::new(&self.cfg));
        let info = self.mix_with(&mut state, listener, out);
        self.listeners.insert(listener.id, state);
        info
    }

    /// As [`Mixer::mix`], with the listener's state held by the caller
    /// (`&self`: listeners may be mixed in parallel).
    pub fn mix_with(
        &self,
        state: &mut ListenerMix,
        listener: &Listener,
        out: &mut [f32],
    ) -> Option<MixInfo> {
        let cfg = self.cfg;
        state.ranked.clear();
        // A talker within earshot whose frame is silent is not mixed, but
        // the listener's stream goes on (a silent frame): a talker's pause
        // is no gap in what the listener hears, which its jitter buffer
        // would conceal and then start afresh from.
        let mut pausing = false;
        let placed = !self.places.is_empty();
        let here = if placed {
            let at = listener.head.pos_world;
            state.glides.retain(|id, _| self.signals.contains_key(id));
            self.places.at(at.x, at.z)
        } else {
            None
        };
        for (&id, (_, mouth, rms, there, pitch)) in &self.signals {
            if id == listener.id {
                continue;
            }
            let own = state.gains.get(&id).copied().unwrap_or(1.0);
            if own <= 0.0 {
                continue;
            }
            let g = geometry(&listener.head, *mouth);
            let heard = if placed {
                let mut target = self
                    .places
                    .gain(&cfg.distance, *there, here, g.distance)
                    .unwrap_or(0.0);
                let pair = (*there, here);
                let glide = state.glides.entry(id).or_insert_with(|| Glide::new(pair));
                if target > 0.0 && self.places.evens(*there, here) {
                    target *= glide.evening(&cfg.head, &g, pitch.hz());
                }
                let gain = glide.step(pair, target);
                (gain > 0.0).then_some(gain)
            } else {
                cfg.distance.gain(g.distance)
            };
            if let Some(gain) = heard {
                let gain = gain * own;
                if *rms < SILENCE_RMS {
                    pausing = true;
                } else {
                    state.ranked.push((rms * gain, id, gain, g));
                }
            }
        }
        if state.ranked.is_empty() && !pausing {
            // Nothing is sent: the next mix starts afresh.
            state.voices.clear();
            state.ears = EarFilters::default();
            return None;
        }
        state
            .ranked
            .sort_unstable_by(|a, b| b.0.total_cmp(&a.0).then(a.1.cmp(&b.1)));
        state.ranked.truncate(cfg.max_speakers);
        let ranked = &state.ranked;
        state
            .voices
            .retain(|id, _| ranked.iter().any(|(_, r, _, _)| r == id));
        out.fill(0.0);
        state.sums.clear(cfg.frame);
        let mut speakers = Vec::with_capacity(ranked.len());
        let mut total = 0.0;
        for &(_, id, gain, g) in ranked {
            let (signal, ..) = &self.signals[&id];
            let voice = state.voices.entry(id).or_insert_with(|| {
                let mut v = Voice::default();
                if state.glides.get(&id).is_some_and(Glide::gliding) {
                    // Fading in from silence: from nothing, not a step
                    // to the glide's first gain.
                    v.start_silent(&cfg.head, &g);
                }
                v
            });
            let e = voice.accumulate_at(&cfg.head, signal, &g, gain, &mut state.sums);
            total += e;
            speakers.push((id, e));
        }
        state.ears.finish(&cfg.head, &mut state.sums, out);
        state.limiter.process(out);
        for s in &mut speakers {
            s.1 = if total > 0.0 { s.1 / total } else { 0.0 };
        }
        Some(MixInfo {
            speakers,
            limiter_gain: state.limiter.gain(),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::Quat;

    fn tone(hz: f32, f: usize, amp: f32) -> Vec<f32> {
        (f * 960..(f + 1) * 960)
            .map(|i| amp * (std::f32::consts::TAU * hz * i as f32 / 48_000.0).sin())
            .collect()
    }

    fn listener(id: Id, x: f32) -> Listener {
        Listener {
            id,
            head: HeadPose {
                pos_world: Vec3::new(x, 1.6, 0.0),
                orientation: Quat::IDENTITY,
            },
        }
    }

    fn energy(out: &[f32], ch: usize) -> f32 {
        out.iter().skip(ch).step_by(2).map(|x| x * x).sum()
    }

    #[test]
    fn left_speaker_is_louder_left_and_nobody_hears_themself() {
        let mut m = Mixer::new(MixConfig::default());
        let mut out = vec![0.0; 1920];
        let mut info = None;
        for f in 0..5 {
            let a = tone(440.0, f, 0.3);
            m.begin(&[Talker {
                id: 1,
                mouth_world: Vec3::new(2.0, 1.6, 0.0),
                pcm: &a,
            }]);
            info = m.mix(&listener(9, 0.0), &mut out);
            // The talker's own mix: nobody else is talking.
            assert!(m.mix(&listener(1, 2.0), &mut vec![0.0; 1920]).is_none());
        }
        let info = info.expect("hears the talker");
        assert_eq!(info.speakers.len(), 1);
        assert_eq!(info.speakers[0].0, 1);
        let db = 10.0 * (energy(&out, 0) / energy(&out, 1)).log10();
        eprintln!("440 Hz at 90° left: {db:.1} dB left over right");
        assert!(db > 6.0, "left over right {db} dB");
    }

    #[test]
    fn a_talkers_pause_is_silence_in_the_mix_not_a_gap() {
        let mut m = Mixer::new(MixConfig::default());
        let quiet = vec![0.0; 960];
        let mut tails = Vec::new();
        for f in 0..12 {
            let a = tone(440.0, f, 0.3);
            let pcm = if (4..8).contains(&f) { &quiet } else { &a };
            m.begin(&[Talker {
                id: 1,
                mouth_world: Vec3::new(2.0, 1.6, 0.0),
                pcm,
            }]);
            let mut out = vec![7.0; 1920];
            let info = m
                .mix(&listener(9, 0.0), &mut out)
                .unwrap_or_else(|| panic!("frame {f}: no frame while the talker sends"));
            let peak = out.iter().fold(0.0f32, |a, x| a.max(x.abs()));
            if (4..8).contains(&f) {
                assert!(info.speakers.is_empty(), "frame {f}: {:?}", info.speakers);
                tails.push(peak);
            } else {
                assert_eq!(info.speakers.len(), 1, "frame {f}");
                assert!(peak > 0.01, "frame {f}: {peak}");
            }
        }
        // The pause: the ears' tails die away to silence.
        assert!(tails[1] < 1e-3 && tails[3] < 1e-4, "{tails:?}");
        // A talker who sends nothing is no frame at all.
        m.begin(&[]);
        assert!(m.mix(&listener(9, 0.0), &mut vec![0.0; 1920]).is_none());
    }

    #[test]
    fn a_listeners_own_gain_scales_one_speaker_in_its_mix_alone() {
        let run = |gains: &[(Id, f32)]| {
            let mut m = Mixer::new(MixConfig::default());
            let mut state = ListenerMix::new(m.config());
            state.set_gains(gains);
            let mut out = vec![0.0; 1920];
            let mut info = None;
            for f in 0..5 {
                let a = tone(440.0, f, 0.1);
                m.begin(&[Talker {
                    id: 1,
                    mouth_world: Vec3::new(0.0, 1.6, 2.0),
                    pcm: &a,
                }]);
                info = m.mix_with(&mut state, &listener(9, 0.0), &mut out);
            }
            (energy(&out, 0) + energy(&out, 1), info)
        };
        let (full, _) = run(&[]);
        let (half, _) = run(&[(1, 0.5)]);
        let db = 10.0 * (half / full).log10();
        assert!((db + 6.02).abs() < 0.1, "50% is {db:.2} dB");
        // Ignored (0): not mixed at all, so no frame.
        let (_, info) = run(&[(1, 0.0)]);
        assert!(info.is_none());
        // Another speaker's gain changes nothing of this one.
        let (other, _) = run(&[(2, 0.0)]);
        assert!((other / full - 1.0).abs() < 1e-4);
    }

    #[test]
    fn beyond_max_distance_is_silent_and_costs_nothing() {
        let mut m = Mixer::new(MixConfig::default());
        let a = tone(440.0, 0, 0.3);
        m.begin(&[Talker {
            id: 1,
            mouth_world: Vec3::new(25.0, 1.6, 0.0),
            pcm: &a,
        }]);
        let mut out = vec![7.0; 1920];
        assert!(m.mix(&listener(2, 0.0), &mut out).is_none());
        assert!(out.iter().all(|&x| x == 7.0), "untouched");
    }

    #[test]
    fn only_the_loudest_k_are_mixed() {
        let cfg = MixConfig {
            max_speakers: 3,
            ..MixConfig::default()
        };
        let mut m = Mixer::new(cfg);
        let frames: Vec<Vec<f32>> = (0..6)
            .map(|i| tone(200.0 + 50.0 * i as f32, 0, 0.2))
            .collect();
        let talkers: Vec<Talker<'_>> = frames
            .iter()
            .enumerate()
            .map(|(i, pcm)| Talker {
                id: i as Id + 1,
                // Talker 1 nearest, 6 farthest.
                mouth_world: Vec3::new(0.0, 1.6, 1.0 + i as f32),
                pcm,
            })
            .collect();
        m.begin(&talkers);
        let info = m.mix(&listener(99, 0.0), &mut vec![0.0; 1920]).unwrap();
        let ids: Vec<Id> = info.speakers.iter().map(|s| s.0).collect();
        assert_eq!(ids, [1, 2, 3]);
        let share: f32 = info.speakers.iter().map(|s| s.1).sum();
        assert!((share - 1.0).abs() < 1e-4);
        assert!(info.speakers[0].1 > info.speakers[2].1);
    }

    #[test]
    fn the_limiter_holds_eight_loud_talkers_under_the_ceiling_without_wrapping() {
        let mut m = Mixer::new(MixConfig::default());
        let frames: Vec<Vec<f32>> = (0..8).map(|_| tone(300.0, 0, 0.9)).collect();
        let talkers: Vec<Talker<'_>> = frames
            .iter()
            .enumerate()
            .map(|(i, pcm)| Talker {
                id: i as Id + 1,
                mouth_world: Vec3::new(0.0, 1.6, 0.5),
                pcm,
            })
            .collect();
        let mut out = vec![0.0; 1920];
        m.begin(&talkers);
        m.mix(&listener(99, 0.0), &mut out).unwrap();
        let peak = out.iter().fold(0.0f32, |p, x| p.max(x.abs()));
        assert!(peak <= 0.95 + 1e-6, "peak {peak}");
        // No wrap-around: the output follows the input's sign.
        let src = &frames[0];
        let agree = out
            .iter()
            .step_by(2)
            .zip(src)
            .filter(|(o, s)| s.abs() > 0.3 && o.signum() == s.signum())
            .count();
        let loud = src.iter().filter(|s| s.abs() > 0.3).count();
        assert!(agree as f32 > 0.95 * loud as f32, "{agree}/{loud}");
        // And not squashed to nothing.
        assert!(peak > 0.5);
    }

    fn booth_zone() -> Places {
        Places::new(&[world::places::Place {
            id: "booth".into(),
            shape: world::places::Shape::Box {
                min: [1.0, -1.0],
                max: [4.0, 1.0],
            },
            kind: world::places::Kind::Booth { leak_db: None },
        }])
    }

    #[test]
    fn a_sealed_booths_voice_never_reaches_an_outside_mix() {
        let mut m = Mixer::new(MixConfig::default());
        m.set_places(booth_zone());
        for f in 0..20 {
            let a = tone(440.0, f, 0.3);
            m.begin(&[Talker {
                id: 1,
                mouth_world: Vec3::new(2.0, 1.6, 0.0),
                pcm: &a,
            }]);
            // Outside, 2 m off: nothing at all, not even a silent frame.
            let mut out = vec![7.0; 1920];
            assert!(m.mix(&listener(9, 0.0), &mut out).is_none(), "frame {f}");
            assert!(out.iter().all(|&x| x == 7.0));
            // Inside with it: heard.
            let inside = m.mix(&listener(8, 3.5), &mut vec![0.0; 1920]).unwrap();
            assert_eq!(inside.speakers.len(), 1, "frame {f}");
        }
    }

    #[test]
    fn walking_into_a_booth_fades_an_outside_voice_over_the_glide_without_a_step() {
        let mut m = Mixer::new(MixConfig::default());
        m.set_places(booth_zone());
        let mut heard = Vec::new();
        for f in 0..30 {
            let a = tone(440.0, f, 0.3);
            m.begin(&[Talker {
                id: 1,
                mouth_world: Vec3::new(-1.0, 1.6, 0.0),
                pcm: &a,
            }]);
            // The listener steps from 0.5 m (outside) to 1.5 m (inside) at frame 10.
            let x = if f < 10 { 0.5 } else { 1.5 };
            let mut out = vec![0.0; 1920];
            if m.mix(&listener(9, x), &mut out).is_some() {
                heard.extend_from_slice(&out);
            }
        }
        let frames = heard.len() / 1920;
        // Heard until the glide's end: ten frames in, then nothing at all.
        assert_eq!(
            frames,
            10 + crate::places::GLIDE_FRAMES as usize - 1,
            "{frames}"
        );
        let left: Vec<f32> = heard.iter().step_by(2).copied().collect();
        // The peak of a frame's last 2.5 ms (a period of the tone), where
        // the frame's glide has reached its gain.
        let peak = |f: usize| {
            left[(f + 1) * 960 - 120..(f + 1) * 960]
                .iter()
                .fold(0.0f32, |p, x| p.max(x.abs()))
        };
        let full = peak(8);
        // The fade: each frame ends a tenth of the full level lower.
        for f in 10..frames {
            let p = peak(f);
            let want = full * (1.0 - (f - 9) as f32 / 10.0);
            assert!(
                (p - want).abs() < 0.06 * full,
                "frame {f}: {p} of {full}, want {want}"
            );
        }
        // No sample step beyond the tone's own slope at full level.
        let slope = full * std::f32::consts::TAU * 440.0 / 48_000.0;
        let step = left
            .windows(2)
            .map(|w| (w[1] - w[0]).abs())
            .fold(0.0f32, f32::max);
        assert!(
            step <= 1.1 * slope,
            "a step of {step}, the tone's slope {slope}"
        );
    }
}
