//! One mixer tick of the host (`audio::hub::Hub::tick`) against N
//! participants (10, 50, 100, 200), all listening and eight talking, and
//! beside it, in the same run, the bare codec calls that tick must make:
//! eight mono decodes and one stereo encode per listener (issue 5). The
//! goal: a tick within 1.3 × its codec floor.
//!
//! `cargo bench -p audio --bench mixer`: criterion's figures for each part,
//! then a summary table measured in one interleaved run (a tick on one
//! thread, a tick on two, the codec floor, in turn, so that a busy machine
//! slows all three alike): the medians, the ratio of each tick to its
//! floor, and whether the tick fits a 20 ms frame; then the cost of one
//! stereo mix encode at each encoder complexity. `cargo bench -p audio
//! --bench mixer -- summary` prints only the summary (criterion's filter
//! matches none of its own benchmarks).
//!
//! Then the case the load runs (issue 8): 200 members walking (every
//! voice's delays glide), 8 talking, the mixes at the encoder complexity
//! the governor holds a busy host at (0), on the 10 m disc (everyone hears
//! all eight) and at the load's density (a listener hears a few, some
//! none). `cargo bench -p audio --bench mixer -- walking` prints only
//! that; `LIVINGSPACE_BENCH_ROUNDS` sets its rounds (few, under callgrind).
//!
//! Then acoustic places: the same tick (100 members on the disc, 8
//! talking, one thread) with a booth, a leaking booth, a table, a stage and
//! a quiet corner over the disc, against the tick without them, in turn in
//! one run, and the mixes alone likewise. `cargo bench -p audio --bench
//! mixer -- places` prints only that.

mod common;
use common::{Placed, state_of};

use std::hint::black_box;

use audio::codec::{Channels, Decoder, Encoder, EncoderConfig, FrameMs};
use audio::hub::head_and_mouth;
use audio::hub::{Hub, TickStats};
use audio::jitter::JitterConfig;
use audio::mixer::{Listener, ListenerMix, MixConfig, Mixer, Talker};
use criterion::{BenchmarkId, Criterion, criterion_group};
use glam::Vec3;
use world::AvatarState;

const TALKERS: u64 = 8;

/// Per talker, per frame: an Opus packet.
type Packets = Vec<Vec<Vec<u8>>>;
/// Per listener, per frame: a stereo mix.
type Mixes = Vec<Vec<Vec<f32>>>;
/// A talker: id, mouth, one decoded frame.
type TalkerFrame = (u64, Vec3, Vec<f32>);
const FRAMES: usize = 50;
/// Frames of real mixes captured per listener for the floor.
const MIX_FRAMES: usize = 10;

fn tone(hz: f32, f: usize) -> Vec<f32> {
    (f * 960..(f + 1) * 960)
        .map(|i| 0.3 * (std::f32::consts::TAU * hz * i as f32 / 48_000.0).sin())
        .collect()
}

/// Each talker's packets, one second's worth, looped.
fn talker_packets() -> Vec<Vec<Vec<u8>>> {
    (0..TALKERS)
        .map(|t| {
            let mut enc = Encoder::new(EncoderConfig::voice_up()).unwrap();
            (0..FRAMES)
                .map(|f| enc.encode(&tone(200.0 + 45.0 * t as f32, f)).unwrap())
                .collect()
        })
        .collect()
}

/// N members on a 10 m disc (all within earshot), the first eight talking,
/// with their jitter buffers primed.
fn hub(n: u64, threads: usize, packets: &[Vec<Vec<u8>>]) -> (Placed, u64) {
    let mut hub = Placed::new(Hub::new(MixConfig::default(), JitterConfig::default()));
    hub.set_threads(threads);
    for id in 1..=n {
        hub.join(id);
        hub.pose(id, state_of(id, n), 0);
    }
    let mut t = 0;
    for _ in 0..4 {
        push_all(&mut hub, packets, t);
        hub.tick(t * 20_000, |_, f| {
            black_box(f);
        });
        t += 1;
    }
    (hub, t)
}

/// The talkers' decoded first frame and mouths, and every listener.
fn mixer_setup(n: u64, packets: &[Vec<Vec<u8>>]) -> (Vec<TalkerFrame>, Vec<Listener>) {
    let talkers = (1..=TALKERS)
        .map(|id| {
            let mut d = Decoder::new(Channels::Mono, FrameMs::Twenty).unwrap();
            let mut pcm = vec![0.0; 960];
            for p in &packets[id as usize - 1][..5] {
                d.decode(p, &mut pcm).unwrap();
            }
            (id, head_and_mouth(state_of(id, n).pos_world, 0.0).1, pcm)
        })
        .collect();
    let listeners = (1..=n)
        .map(|id| Listener {
            id,
            head: head_and_mouth(state_of(id, n).pos_world, 0.0).0,
        })
        .collect();
    (talkers, listeners)
}

/// Each listener's real mixes for `MIX_FRAMES` frames, and the packets the
/// talkers' decoders take meanwhile.
fn real_mixes(n: u64, packets: &[Vec<Vec<u8>>]) -> (Mixes, Packets) {
    let (talk, listeners) = mixer_setup(n, packets);
    let mut decoders: Vec<Decoder> = (0..TALKERS)
        .map(|_| Decoder::new(Channels::Mono, FrameMs::Twenty).unwrap())
        .collect();
    let mut mixer = Mixer::new(MixConfig::default());
    let mut states: Vec<ListenerMix> = listeners
        .iter()
        .map(|_| ListenerMix::new(&MixConfig::default()))
        .collect();
    let mut mixes = vec![Vec::new(); n as usize];
    let mut pcm = vec![vec![0.0f32; 960]; TALKERS as usize];
    for f in 0..MIX_FRAMES {
        for ((d, p), out) in decoders.iter_mut().zip(packets).zip(&mut pcm) {
            d.decode(&p[f], out).unwrap();
        }
        let talkers: Vec<Talker<'_>> = talk
            .iter()
            .zip(&pcm)
            .map(|((id, mouth, _), p)| Talker {
                id: *id,
                mouth_world: *mouth,
                pcm: p,
            })
            .collect();
        mixer.begin(&talkers);
        for ((l, st), m) in listeners.iter().zip(&mut states).zip(&mut mixes) {
            let mut out = vec![0.0; 1920];
            mixer
                .mix_with(st, l, &mut out)
                .expect("everyone hears someone");
            m.push(out);
        }
    }
    let used = packets.iter().map(|p| p[..MIX_FRAMES].to_vec()).collect();
    (mixes, used)
}

/// One tick of frame `t` (then the next), checking it decoded every
/// talker and encoded for every listener.
fn tick_once(hub: &mut Placed, packets: &[Vec<Vec<u8>>], t: &mut u64, n: u64) {
    push_all(hub, packets, *t);
    let s = hub.tick(*t * 20_000, |_, f| {
        black_box(f);
    });
    *t += 1;
    assert_eq!(s.decodes as u64, TALKERS);
    assert_eq!(s.encodes as u64, n);
}

fn push_all(hub: &mut Placed, packets: &[Vec<Vec<u8>>], t: u64) {
    for (i, p) in packets.iter().enumerate() {
        let pkt = p[t as usize % FRAMES].clone();
        hub.push(i as u64 + 1, t as u16, t * 20_000, t * 20_000, pkt)
            .unwrap();
    }
}

fn bench(c: &mut Criterion) {
    let packets = talker_packets();
    let mut g = c.benchmark_group("mixer");
    g.sample_size(20);
    for n in [10u64, 50, 100, 200] {
        let threads: &[usize] = if n >= 100 { &[1, 2] } else { &[1] };
        for &th in threads {
            let (mut hub, mut t) = hub(n, th, &packets);
            g.bench_with_input(BenchmarkId::new(format!("tick_{th}thr"), n), &n, |b, _| {
                b.iter(|| tick_once(&mut hub, &packets, &mut t, n))
            });
        }
        // The floor: the same 8 decodes and the N stereo encodes of the
        // very mixes the tick makes (captured beforehand), on one thread.
        let mut floor = Floor::new(n, &packets, EncoderConfig::mix_down());
        g.bench_with_input(BenchmarkId::new("codec_floor", n), &n, |b, _| {
            b.iter(|| floor.decode_and_encode())
        });
        // The panner and mixer alone (no codec), for the split.
        let (mixer_talk, listeners) = mixer_setup(n, &packets);
        let mut states: Vec<ListenerMix> = listeners
            .iter()
            .map(|_| ListenerMix::new(&MixConfig::default()))
            .collect();
        let mut buf = vec![0.0f32; 1920];
        let mut mixer = Mixer::new(MixConfig::default());
        g.bench_with_input(BenchmarkId::new("mix_only", n), &n, |b, _| {
            b.iter(|| {
                let talkers: Vec<Talker<'_>> = mixer_talk
                    .iter()
                    .map(|(id, mouth, pcm)| Talker {
                        id: *id,
                        mouth_world: *mouth,
                        pcm,
                    })
                    .collect();
                mixer.begin(&talkers);
                for (l, st) in listeners.iter().zip(&mut states) {
                    black_box(mixer.mix_with(st, l, &mut buf));
                }
            })
        });
    }
    g.finish();
}

/// Median of `v`, microseconds.
fn median_us(v: &mut [f64]) -> f64 {
    v.sort_unstable_by(f64::total_cmp);
    v[v.len() / 2] * 1e6
}

/// The codec floor of one tick: the talkers' decodes and one stereo encode
/// of every listener's real mix.
struct Floor {
    mixes: Mixes,
    packets: Packets,
    decoders: Vec<Decoder>,
    encoders: Vec<Encoder>,
    mono: Vec<f32>,
    out: Vec<u8>,
    f: usize,
}

impl Floor {
    fn new(n: u64, packets: &[Vec<Vec<u8>>], cfg: EncoderConfig) -> Self {
        let (mixes, packets) = real_mixes(n, packets);
        Self {
            mixes,
            packets,
            decoders: (0..TALKERS)
                .map(|_| Decoder::new(Channels::Mono, FrameMs::Twenty).unwrap())
                .collect(),
            encoders: (0..n).map(|_| Encoder::new(cfg).unwrap()).collect(),
            mono: vec![0.0; 960],
            out: Vec::with_capacity(1275),
            f: 0,
        }
    }

    fn decode_and_encode(&mut self) {
        let f = self.f % MIX_FRAMES;
        for (d, p) in self.decoders.iter_mut().zip(&self.packets) {
            d.decode(&p[f], &mut self.mono).unwrap();
        }
        for (e, m) in self.encoders.iter_mut().zip(&self.mixes) {
            e.encode_into(&m[f], &mut self.out).unwrap();
            black_box(&self.out);
        }
        self.f += 1;
    }

    /// Seconds per stereo encode, over every listener's mixes.
    fn encode_only(&mut self) -> f64 {
        let f = self.f % MIX_FRAMES;
        let t = std::time::Instant::now();
        for (e, m) in self.encoders.iter_mut().zip(&self.mixes) {
            e.encode_into(&m[f], &mut self.out).unwrap();
            black_box(&self.out);
        }
        self.f += 1;
        t.elapsed().as_secs_f64() / self.encoders.len() as f64
    }
}

/// The summary: medians from one interleaved run.
fn summary() {
    const ROUNDS: usize = 40;
    let packets = talker_packets();
    let cores = std::thread::available_parallelism().map_or(1, usize::from);
    println!(
        "\nmixer summary: one tick (8 of N talking, all listening; encoder complexity {}) against its codec floor (8 mono decodes + N stereo encodes), medians of {ROUNDS} interleaved rounds, {cores} cores",
        EncoderConfig::mix_down().complexity
    );
    println!(
        "{:>5} {:>12} {:>12} {:>12} {:>8} {:>8} {:>14}",
        "N", "tick 1 thr", "tick 2 thr", "codec floor", "1 thr ×", "2 thr ×", "fits 20 ms"
    );
    for n in [10u64, 50, 100, 200] {
        let (mut one, mut t1) = hub(n, 1, &packets);
        let (mut two, mut t2) = hub(n, 2, &packets);
        let mut floor = Floor::new(n, &packets, EncoderConfig::mix_down());
        let (mut a, mut b, mut c) = (vec![], vec![], vec![]);
        for _ in 0..ROUNDS {
            let time = |f: &mut dyn FnMut()| {
                let t = std::time::Instant::now();
                f();
                t.elapsed().as_secs_f64()
            };
            a.push(time(&mut || tick_once(&mut one, &packets, &mut t1, n)));
            b.push(time(&mut || tick_once(&mut two, &packets, &mut t2, n)));
            c.push(time(&mut || floor.decode_and_encode()));
        }
        let (a, b, c) = (median_us(&mut a), median_us(&mut b), median_us(&mut c));
        let fits = match (a <= 20_000.0, b <= 20_000.0) {
            (true, _) => "on 1 thread",
            (false, true) => "on 2 threads",
            (false, false) => "no",
        };
        println!(
            "{n:>5} {:>9.2} ms {:>9.2} ms {:>9.2} ms {:>8.2} {:>8.2} {fits:>14}",
            a / 1e3,
            b / 1e3,
            c / 1e3,
            a / c,
            b / c,
        );
    }
    println!(
        "\none stereo mix encode (64 kb/s, 100 listeners' real mixes), median of {ROUNDS} rounds, by complexity:"
    );
    for complexity in [0u8, 1, 2, 3, 4, 5, 6, 8, 10] {
        let cfg = EncoderConfig {
            complexity,
            ..EncoderConfig::mix_down()
        };
        let mut floor = Floor::new(100, &packets, cfg);
        let mut v: Vec<f64> = (0..ROUNDS).map(|_| floor.encode_only()).collect();
        println!(
            "  complexity {complexity:>2}: {:>6.1} µs",
            median_us(&mut v)
        );
    }
}

/// Member `id` walking: round a circle of `radius_m` about its own
/// spot (`spot`), at 1.2 m/s, so that its drone (which predicts along the
/// curve) moves it every tick, as the load's walkers move.
fn walking_state(spot: Vec3, id: u64) -> AvatarState {
    const SPEED: f32 = 1.2;
    let radius_m = 1.0 + (id % 3) as f32 * 0.5;
    // Each starts at its own point of its circle, heading along it.
    let a = id as f32 * 0.7;
    let (s, c) = a.sin_cos();
    AvatarState {
        pos_world: spot + Vec3::new(radius_m * c, 0.0, radius_m * s),
        velocity_world: Vec3::new(-s, 0.0, c) * SPEED,
        angular_velocity_world: Vec3::Y * (SPEED / radius_m),
        curvature: 1.0 / radius_m,
        motion: world::MotionState::Walking,
        ..AvatarState::default()
    }
}

/// Member `id` of `n` in the load's hall (docs/load.md): on a sunflower
/// spiral at the load's density (one per 16 m², a disc of 32 m radius at
/// 200), so that, with the talkers spread through it, a listener hears
/// a few talkers and some hear none, as in `livingspace load`.
fn hall_spot(id: u64, n: u64) -> Vec3 {
    let a = id as f32 * 2.399;
    let radius_m = (16.0 * n as f32 / std::f32::consts::PI).sqrt();
    let r = radius_m * (id as f32 / n as f32).sqrt();
    Vec3::new(r * a.cos(), 0.0, r * a.sin())
}

/// Where the walking case's members walk.
#[derive(Debug, Clone, Copy)]
enum Layout {
    /// The 10 m disc of the other rows: every listener hears all eight.
    Disc,
    /// The load's density, the talkers spread through the crowd.
    Hall,
}

/// The talkers' ids: the first eight on the disc; on the hall's spiral,
/// one in each eighth of it, from the middle out.
fn talker_ids(layout: Layout, n: u64) -> Vec<u64> {
    match layout {
        Layout::Disc => (1..=TALKERS).collect(),
        Layout::Hall => (0..TALKERS).map(|k| 1 + n / 16 + k * n / TALKERS).collect(),
    }
}

/// N members walking in `layout`, eight talking (primed), encoding at
/// `complexity` on `threads`.
fn walking_hub(
    n: u64,
    layout: Layout,
    complexity: u8,
    threads: usize,
    packets: &[Vec<Vec<u8>>],
) -> (Placed, u64) {
    let mut hub = Placed::new(Hub::new(MixConfig::default(), JitterConfig::default()));
    hub.set_threads(threads);
    hub.set_complexity(complexity);
    for id in 1..=n {
        let spot = match layout {
            Layout::Disc => state_of(id, n).pos_world,
            Layout::Hall => hall_spot(id, n),
        };
        hub.join(id);
        hub.pose(id, walking_state(spot, id), 0);
    }
    let ids = talker_ids(layout, n);
    let mut t = 0;
    for _ in 0..4 {
        walking_tick(&mut hub, packets, &ids, &mut t);
    }
    (hub, t)
}

fn walking_tick(hub: &mut Placed, packets: &[Vec<Vec<u8>>], ids: &[u64], t: &mut u64) -> TickStats {
    for (id, p) in ids.iter().zip(packets) {
        let pkt = p[*t as usize % FRAMES].clone();
        hub.push(*id, *t as u16, *t * 20_000, *t * 20_000, pkt)
            .unwrap();
    }
    let s = hub.tick(*t * 20_000, |_, f| {
        black_box(f);
    });
    *t += 1;
    s
}

/// The walking case: medians of interleaved rounds, one thread and two.
fn walking() {
    let rounds: usize = std::env::var("LIVINGSPACE_BENCH_ROUNDS")
        .ok()
        .and_then(|r| r.parse().ok())
        .unwrap_or(40);
    let packets = talker_packets();
    println!(
        "\nmixer, walking: 200 members walking, 8 talking, medians of {rounds} interleaved rounds"
    );
    println!(
        "{:>6} {:>10} {:>10} {:>12} {:>12} {:>14} {:>12}",
        "layout",
        "complexity",
        "listeners",
        "tick 1 thr",
        "tick 2 thr",
        "mixes 1 thr",
        "fits 20 ms"
    );
    let n = 200;
    for (layout, complexity) in [(Layout::Disc, 0u8), (Layout::Hall, 0), (Layout::Hall, 5)] {
        let ids = talker_ids(layout, n);
        let (mut one, mut t1) = walking_hub(n, layout, complexity, 1, &packets);
        let (mut two, mut t2) = walking_hub(n, layout, complexity, 2, &packets);
        let (mut a, mut b, mut mix) = (vec![], vec![], vec![]);
        let mut served = 0;
        for _ in 0..rounds {
            let t = std::time::Instant::now();
            let s = walking_tick(&mut one, &packets, &ids, &mut t1);
            a.push(t.elapsed().as_secs_f64());
            assert_eq!(s.decodes as u64, TALKERS);
            mix.push(s.mix_us as f64 * 1e-6);
            served = served.max(s.listeners_served);
            let t = std::time::Instant::now();
            walking_tick(&mut two, &packets, &ids, &mut t2);
            b.push(t.elapsed().as_secs_f64());
        }
        let (a, b, mix) = (median_us(&mut a), median_us(&mut b), median_us(&mut mix));
        let fits = match (a <= 20_000.0, b <= 20_000.0) {
            (true, _) => "on 1 thread",
            (false, true) => "on 2 threads",
            (false, false) => "no",
        };
        println!(
            "{:>6} {complexity:>10} {served:>10} {:>9.2} ms {:>9.2} ms {:>11.2} ms {fits:>12}",
            format!("{layout:?}").to_lowercase(),
            a / 1e3,
            b / 1e3,
            mix / 1e3,
        );
    }
}

/// Places over the 10 m disc, each holding some members and talkers.
fn disc_places() -> Vec<world::places::Place> {
    use world::places::{Kind, Place, Shape};
    let boxed = |id: &str, min: [f32; 2], max: [f32; 2], kind: Kind| Place {
        id: id.into(),
        shape: Shape::Box { min, max },
        kind,
    };
    vec![
        boxed(
            "booth",
            [0.0, 0.0],
            [4.0, 4.0],
            Kind::Booth { leak_db: None },
        ),
        boxed(
            "damped",
            [-4.0, 0.0],
            [0.0, 4.0],
            Kind::Booth {
                leak_db: Some(-20.0),
            },
        ),
        boxed(
            "table",
            [-4.0, -4.0],
            [0.0, 0.0],
            Kind::Table { level_db: -3.0 },
        ),
        Place {
            id: "stage".into(),
            shape: Shape::Circle {
                center: [2.0, -2.0],
                radius: 1.5,
            },
            kind: Kind::Stage {
                level_db: -6.0,
                reach_m: None,
            },
        },
        boxed("quiet", [5.0, -9.0], [9.0, -5.0], Kind::Quiet),
    ]
}

/// Both layouts: the five places, and those that silence nobody (the
/// damped booth, the table and the stage: every listener still hears all
/// eight, so the tick does the same mixing and encoding, and what it adds
/// is the places' own work).
fn places() {
    let all = disc_places();
    let loud: Vec<_> = all
        .iter()
        .filter(|p| ["damped", "table", "stage"].contains(&p.id.as_str()))
        .cloned()
        .collect();
    places_case("five places", &all);
    places_case("none silencing", &loud);
}

/// The tick and the mixes alone, with `layout` and without, interleaved.
fn places_case(what: &str, layout: &[world::places::Place]) {
    const ROUNDS: usize = 200;
    let n = 100;
    let packets = talker_packets();
    let (mut plain, mut tp) = hub(n, 1, &packets);
    let (mut placed, mut tq) = hub(n, 1, &packets);
    placed.set_places(layout);
    let (talk, listeners) = mixer_setup(n, &packets);
    let mut mixers = [
        Mixer::new(MixConfig::default()),
        Mixer::new(MixConfig::default()),
    ];
    mixers[1].set_places(audio::places::Places::new(layout));
    let mut states: [Vec<ListenerMix>; 2] = std::array::from_fn(|_| {
        listeners
            .iter()
            .map(|_| ListenerMix::new(&MixConfig::default()))
            .collect()
    });
    let mut buf = vec![0.0f32; 1920];
    let mut mixes = |k: usize| {
        let talkers: Vec<Talker<'_>> = talk
            .iter()
            .map(|(id, mouth, pcm)| Talker {
                id: *id,
                mouth_world: *mouth,
                pcm,
            })
            .collect();
        mixers[k].begin(&talkers);
        let mut heard = 0;
        for (l, st) in listeners.iter().zip(&mut states[k]) {
            heard += usize::from(black_box(mixers[k].mix_with(st, l, &mut buf)).is_some());
        }
        heard
    };
    let (mut a, mut b, mut c, mut d) = (vec![], vec![], vec![], vec![]);
    let mut heard = (0, 0);
    let mut encodes = 0;
    let time = |f: &mut dyn FnMut()| {
        let t = std::time::Instant::now();
        f();
        t.elapsed().as_secs_f64()
    };
    // Each round in turn, the one with places first every other round, so
    // that neither gains from going second (caches, the clock).
    for round in 0..ROUNDS {
        for first in [round % 2 == 0, round % 2 == 1] {
            if first {
                a.push(time(&mut || tick_once(&mut plain, &packets, &mut tp, n)));
                c.push(time(&mut || heard.0 = mixes(0)));
            } else {
                b.push(time(&mut || {
                    push_all(&mut placed, &packets, tq);
                    encodes = placed
                        .tick(tq * 20_000, |_, f| {
                            black_box(f);
                        })
                        .encodes;
                    tq += 1;
                }));
                d.push(time(&mut || heard.1 = mixes(1)));
            }
        }
    }
    let (a, b, c, d) = (
        median_us(&mut a),
        median_us(&mut b),
        median_us(&mut c),
        median_us(&mut d),
    );
    println!(
        "\nmixer, places ({what}): 100 members on the 10 m disc, 8 talking, one thread, medians of {ROUNDS} interleaved rounds"
    );
    println!(
        "  tick:   {:>8.3} ms without places, {:>8.3} ms with them ({:.3} ×); {encodes} of {n} listeners encoded for",
        a / 1e3,
        b / 1e3,
        b / a
    );
    println!(
        "  mixes:  {:>8.3} ms without places, {:>8.3} ms with them ({:.3} ×); listeners hearing anyone {} and {}",
        c / 1e3,
        d / 1e3,
        d / c,
        heard.0,
        heard.1
    );
}

criterion_group!(benches, bench);

fn main() {
    // `walking` alone skips criterion's setup too (callgrind runs it).
    if std::env::args().any(|a| a == "walking") {
        walking();
        return;
    }
    if std::env::args().any(|a| a == "places") {
        places();
        return;
    }
    benches();
    Criterion::default().configure_from_args().final_summary();
    summary();
    walking();
    places();
}
