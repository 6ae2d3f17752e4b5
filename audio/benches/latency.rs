//! Server-added latency of the host's mixer in real time (issue 5: under
//! 25 ms at p99 with 100 participants): a voice packet's arrival to its
//! mixes leaving, and where that time goes.
//!
//! `cargo bench -p audio --bench latency` (add `-- 200` for another member
//! count). N members on a 10 m disc, all listening, eight talking, the
//! mixer (`audio::hub::Hub`, the machine's cores) ticking as the Audio
//! actor does: as soon as every talker's frame is in, within
//! `audio::clock::EARLY_US` of the tick's due time, else when it is due
//! (every 20 ms of the wall clock). A sender thread plays the eight
//! talkers, each sending a frame every 20 ms of its own clock, and stamps
//! each packet as it hands it over; the mixer takes each packet as it
//! comes. Two runs of 10 s each:
//!
//! - aligned: each talker times its frames to land `audio::clock::MARGIN_US`
//!   before the mixer's tick, as clients do from the host's pongs;
//! - free: talkers' clocks stand anywhere against the mixer's (each at its
//!   own phase), as before that.
//!
//! Printed per run: the median and p99 of the total, and the p99 of its
//! parts: the wait for the tick (the other talkers' frames, or the due
//! time; and jitter-buffer depth), the tick's lag behind its due time, and
//! the tick's work; then the tick's work by part, median and p99 over the
//! ticks: the decodes, the poses and the talkers' signals, the listeners'
//! mixes and encodes on the mixer's threads, and the rest (handing the
//! frames out).

mod common;
use common::{Placed, state_of};

use std::sync::mpsc;
use std::thread;
use std::time::{Duration, Instant};

use audio::clock::{MARGIN_US, may_tick_early};
use audio::codec::{Encoder, EncoderConfig};
use audio::hub::Hub;
use audio::jitter::JitterConfig;
use audio::mixer::MixConfig;

const TALKERS: u64 = 8;
const FRAME_US: u64 = 20_000;
const SECONDS: u64 = 10;

/// One talker's packets, a second's worth, looped.
fn packets(t: u64) -> Vec<Vec<u8>> {
    let mut enc = Encoder::new(EncoderConfig::voice_up()).unwrap();
    (0..50)
        .map(|f| {
            let hz = 200.0 + 45.0 * t as f32;
            let pcm: Vec<f32> = (f * 960..(f + 1) * 960)
                .map(|i| 0.3 * (std::f32::consts::TAU * hz * i as f32 / 48_000.0).sin())
                .collect();
            enc.encode(&pcm).unwrap()
        })
        .collect()
}

fn sleep_until(t: Instant) {
    let now = Instant::now();
    if t > now {
        thread::sleep(t - now);
    }
}

fn quantile(v: &mut [u64], q: f64) -> u64 {
    v.sort_unstable();
    v.get(((v.len().max(1) - 1) as f64 * q).round() as usize)
        .copied()
        .unwrap_or(0)
}

/// (seq, sent, packet) from talker `id`, stamped on arrival.
type Arrival = (u64, u16, Vec<u8>, Instant);

fn run(n: u64, aligned: bool) {
    let threads = thread::available_parallelism().map_or(1, usize::from);
    let mut hub = Placed::new(Hub::new(MixConfig::default(), JitterConfig::default()));
    hub.set_threads(threads);
    for id in 1..=n {
        hub.join(id);
        hub.pose(id, state_of(id, n), 0);
    }
    let t0 = Instant::now() + Duration::from_millis(50);
    let frames = SECONDS * 1_000_000 / FRAME_US;
    let (tx, rx) = mpsc::channel::<Arrival>();
    let sender = thread::spawn(move || {
        let all: Vec<Vec<Vec<u8>>> = (0..TALKERS).map(packets).collect();
        // Each talker's send phase against the mixer's tick, µs.
        let phase = |t: u64| {
            if aligned {
                FRAME_US - MARGIN_US
            } else {
                (t * 7_919 + 1_234) % FRAME_US
            }
        };
        let mut sends: Vec<(u64, u64, u64)> = (0..frames)
            .flat_map(|f| (0..TALKERS).map(move |t| (f * FRAME_US + phase(t), t, f)))
            .collect();
        sends.sort_unstable();
        for (at, t, f) in sends {
            sleep_until(t0 + Duration::from_micros(at));
            let pkt = all[t as usize][f as usize % 50].clone();
            if tx.send((t + 1, f as u16, pkt, Instant::now())).is_err() {
                return;
            }
        }
    });
    let micros =
        |i: Instant| u64::try_from(i.saturating_duration_since(t0).as_micros()).unwrap_or(0);
    let (mut total, mut wait, mut lag, mut work) = (vec![], vec![], vec![], vec![]);
    let (mut decode, mut place, mut mix, mut rest) = (vec![], vec![], vec![], vec![]);
    let push = |hub: &mut Placed, (id, seq, pkt, at): Arrival| {
        let media = u64::from(seq) * FRAME_US;
        hub.push(id, seq, media, micros(at), pkt).unwrap();
    };
    let mut early = 0;
    for tick in 1..=frames + 1 {
        let due = tick * FRAME_US;
        let deadline = t0 + Duration::from_micros(due);
        // Take the packets as they come, until every talker's is in
        // (near the due time) or the tick is due.
        loop {
            if may_tick_early(micros(Instant::now()), due, hub.ready()) {
                early += 1;
                break;
            }
            let left = deadline.saturating_duration_since(Instant::now());
            if left.is_zero() {
                break;
            }
            match rx.recv_timeout(left) {
                Ok(a) => push(&mut hub, a),
                Err(mpsc::RecvTimeoutError::Timeout) => break,
                Err(mpsc::RecvTimeoutError::Disconnected) => {
                    sleep_until(deadline);
                    break;
                }
            }
        }
        if !hub.ready() {
            // Due: what has come meanwhile goes in too.
            for a in rx.try_iter() {
                push(&mut hub, a);
            }
        }
        let started = Instant::now();
        let stats = hub.tick(due, |_, f| {
            std::hint::black_box(f);
        });
        let left = micros(Instant::now());
        let started = micros(started);
        // The first second settles the jitter buffers.
        if tick > 50 {
            for at in stats.arrivals_us {
                // An early tick is due when it starts.
                let due = due.min(started).max(at);
                total.push(left - at);
                wait.push(due - at);
                lag.push(started.saturating_sub(due));
                work.push(left - started.max(due));
            }
            decode.push(stats.decode_us);
            place.push(stats.place_us);
            mix.push(stats.mix_us);
            let parts = stats.decode_us + stats.place_us + stats.mix_us;
            rest.push((left - started).saturating_sub(parts));
        }
    }
    sender.join().unwrap();
    let streams = hub.streams();
    let held: Vec<usize> = streams.values().map(|s| s.depth).collect();
    let concealed: u64 = streams.values().map(|s| s.stats.concealed).sum();
    let skipped: u64 = streams.values().map(|s| s.stats.skipped).sum();
    let count = total.len();
    println!(
        "{n} members, {TALKERS} talking, {threads} threads, talkers {}: server-added latency median {:.1} ms, p99 {:.1} ms over {count} packets; p99 of its parts: wait for the tick {:.1} ms, tick lag {:.1} ms, tick work {:.1} ms",
        if aligned {
            "timed to the mixer"
        } else {
            "at free phases"
        },
        quantile(&mut total, 0.5) as f64 / 1e3,
        quantile(&mut total, 0.99) as f64 / 1e3,
        quantile(&mut wait, 0.99) as f64 / 1e3,
        quantile(&mut lag, 0.99) as f64 / 1e3,
        quantile(&mut work, 0.99) as f64 / 1e3,
    );
    let ms = |v: &mut Vec<u64>, q: f64| quantile(v, q) as f64 / 1e3;
    println!(
        "  the talkers' jitter buffers at the end: depths {held:?}, {concealed} frames concealed, {skipped} skipped to shrink\n  tick work by part, median / p99 over {} ticks ({early} of {} ran early, when every talker's frame was in): decodes {:.2} / {:.2} ms, poses and signals {:.2} / {:.2} ms, mixes and encodes {:.2} / {:.2} ms, the rest {:.2} / {:.2} ms",
        mix.len(),
        frames + 1,
        ms(&mut decode, 0.5),
        ms(&mut decode, 0.99),
        ms(&mut place, 0.5),
        ms(&mut place, 0.99),
        ms(&mut mix, 0.5),
        ms(&mut mix, 0.99),
        ms(&mut rest, 0.5),
        ms(&mut rest, 0.99),
    );
}

fn main() {
    // `cargo bench` passes `--bench`; a number picks the member count.
    let n = std::env::args()
        .skip(1)
        .find_map(|a| a.parse::<u64>().ok())
        .unwrap_or(100);
    run(n, true);
    run(n, false);
}
