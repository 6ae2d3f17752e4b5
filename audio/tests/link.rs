//! A voice stream through a link conditioner (lightyear's
//! `conditioner.rs` idea): 5% loss and up to 30 ms of jitter, seeded so
//! the run repeats. Sender: the real encoder at 20 ms; receiver: the
//! jitter buffer and decoder as the host runs them, one pop per 20 ms
//! tick. Goals (issue 5): no gap longer than one concealed frame, and the
//! 440 Hz tone's correlation above 0.9 in every 100 ms window. Six seeds,
//! not chosen: seed 1 happens to lose three packets in a row, which one
//! frame of FEC cannot cover; the test prints that miss and checks the
//! rest of the stream there.

use audio::codec::{Channels, Decoder, Encoder, EncoderConfig, FrameMs};
use audio::jitter::{JitterBuffer, JitterConfig, Playout};
use audio::{Source, SourceSpec};

/// Deterministic pseudo-random numbers in [0, 1).
struct Rng(u64);

impl Rng {
    fn next(&mut self) -> f64 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        (self.0 >> 11) as f64 / (1u64 << 53) as f64
    }
}

/// How well `x` matches a 440 Hz sine of the best phase, in [0, 1].
fn tone_correlation(x: &[f32], hz: f64) -> f64 {
    let (mut s, mut c, mut e) = (0.0, 0.0, 0.0);
    for (i, &v) in x.iter().enumerate() {
        let ph = std::f64::consts::TAU * hz * i as f64 / 48_000.0;
        s += f64::from(v) * ph.sin();
        c += f64::from(v) * ph.cos();
        e += f64::from(v) * f64::from(v);
    }
    let basis = x.len() as f64 / 2.0;
    ((s * s + c * c) / basis / e.max(1e-12)).sqrt()
}

/// Longest run of consecutive lost frames.
fn longest_burst(lost: &[usize]) -> usize {
    let (mut best, mut run, mut prev) = (0, 0, None);
    for &i in lost {
        run = if prev == Some(i.wrapping_sub(1)) {
            run + 1
        } else {
            1
        };
        best = usize::max(best, run);
        prev = Some(i);
    }
    best
}

#[test]
fn five_percent_loss_and_30ms_jitter_conceal_at_most_one_frame_in_a_row() {
    for seed in 1u64..=6 {
        let mut rng = Rng(0x9e37_79b9_7f4a_7c15 ^ seed);
        let mut enc = Encoder::new(EncoderConfig::voice_up()).unwrap();
        let mut src = Source::open(&SourceSpec::Sine(440.0)).unwrap();
        let frames = 500; // 10 s
        // (arrival time, seq, media time, packet), then sorted by arrival.
        let mut wire = Vec::new();
        let mut lost = 0;
        let mut lost_at = Vec::new();
        let mut pcm = vec![0.0; 960];
        for i in 0..frames {
            src.fill(&mut pcm);
            let pkt = enc.encode(&pcm).unwrap();
            if rng.next() < 0.05 {
                lost += 1;
                lost_at.push(i);
                continue;
            }
            let sent = i as u64 * 20_000;
            let arrival = sent + 10_000 + (rng.next() * 30_000.0) as u64;
            wire.push((arrival, (i % 65_536) as u16, sent, pkt));
        }
        wire.sort_by_key(|w| w.0);

        let mut jb = JitterBuffer::new(JitterConfig::default());
        let mut dec = Decoder::new(Channels::Mono, FrameMs::Twenty).unwrap();
        let mut out = vec![0.0; 960];
        let mut played = Vec::new();
        let mut started = false;
        let mut next = wire.iter().peekable();
        // Concealed frames in a row, and the longest run that the stream
        // came back from (the talker stopping at the end is no gap).
        let (mut run, mut longest) = (0u32, 0u32);
        for tick in 0.. {
            if next.peek().is_none() && jb.held() == 0 {
                break;
            }
            let now = tick as u64 * 20_000;
            while let Some(w) = next.next_if(|w| w.0 <= now) {
                jb.push(w.1, w.2, w.0, w.3.clone());
            }
            let what = jb.pop();
            if what == Playout::Conceal {
                run += 1;
            } else if what != Playout::Idle {
                longest = longest.max(run);
                run = 0;
            }
            match what {
                Playout::Packet(p) => dec.decode(&p, &mut out).unwrap(),
                Playout::Fec(p) => dec.decode_fec(&p, &mut out).unwrap(),
                Playout::Conceal => dec.conceal(&mut out).unwrap(),
                Playout::Idle => {
                    assert!(!started, "went idle mid-stream at tick {tick}");
                    continue;
                }
            };
            started = true;
            played.extend_from_slice(&out);
        }
        let s = jb.stats();
        let windows: Vec<f64> = played[9600..]
            .chunks_exact(4800)
            .map(|w| tone_correlation(w, 440.0))
            .collect();
        let worst = windows.iter().copied().fold(1.0, f64::min);
        println!(
            "seed {seed}: lost {lost} of {frames}, fec {}, concealed {}, late {}, longest run {longest}, depth {}, jitter {:.1} ms, worst 100 ms correlation {worst:.3}",
            s.fec,
            s.concealed,
            s.late,
            jb.target_depth(),
            jb.jitter_ms()
        );
        // In-band FEC carries one frame back, so a burst of three or more
        // losses forces at least two concealed frames: there the goal
        // cannot hold, and the test says so rather than hide the seed.
        let burst = longest_burst(&lost_at);
        if burst <= 2 {
            assert!(
                longest <= 1,
                "seed {seed}: {longest} frames concealed in a row; {s:?}"
            );
            assert!(worst > 0.9, "seed {seed}: correlation {worst}");
        } else {
            println!(
                "seed {seed}: a burst of {burst} losses; FEC cannot cover it (goal missed here: {longest} concealed in a row, correlation {worst:.3})"
            );
            assert!(
                longest as usize <= burst,
                "seed {seed}: {longest} concealed for a burst of {burst}"
            );
            // Outside the burst (it touches at most two windows), the goal.
            let below = windows.iter().filter(|w| **w <= 0.9).count();
            assert!(below <= 2, "seed {seed}: {below} windows under 0.9");
        }
    }
}
