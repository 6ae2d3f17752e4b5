//! Spatial voice through a real host: simulated microphones, the host's
//! per-listener mix, and what each listener decodes (issue 5, "Must show").
//!
//! Frames: the listener stands at the origin facing +Z, so +X is its LEFT
//! (the H-Anim convention, world/src/lib.rs) and −X its right.

mod common;

use std::time::Duration;

use actors::{Host, JoinOptions};
use common::spectral::*;
use common::*;
use world::{Driver, Viewpoint};

fn at(host: &Host, name: &str, x: f32, z: f32, heading: f32) -> JoinOptions {
    let mut o = opts(host, name);
    o.start = Viewpoint::new(glam::Vec3::new(x, 0.0, z), heading);
    o
}

#[actix_rt::test]
async fn voices_come_from_where_the_speakers_stand() {
    let host = host().await;
    let (lo, tap) = listening(at(&host, "listener", 0.0, 0.0, 0.0));
    let listener = actors::join(lo).await.unwrap();
    // A walks a circle of radius 2 round the listener, starting front-left
    // and passing its left, its back and then its right (heading π−0.6 on
    // a left-turning circle centred on the origin).
    let b = actors::join(talking(at(&host, "b660", -2.0, 0.0, 0.0), 660.0))
        .await
        .unwrap();
    // C stands beyond the maximum distance (20 m) of everyone.
    let c = actors::join(talking(at(&host, "c550", 30.0, 0.0, 0.0), 550.0))
        .await
        .unwrap();
    // D listens from far away: it must receive nothing at all.
    let (d_opts, d_tap) = listening(at(&host, "far", 100.0, 0.0, 100.0));
    let d = actors::join(d_opts).await.unwrap();
    until(&listener, "B's voice", |r| r.voice.stats.frames_played > 10).await;
    // A walks at 1 rad/s: on the left (heading π) 0.6 s after it starts,
    // on the right (heading 2π) 3.74 s after. The scripted walk is known
    // exactly, so the windows are timed from A's start (dead reckoning
    // sends a scripted walk only when it starts, so the others' last
    // known positions say little). What is heard at a moment was mixed
    // about 60 ms before (the listener's jitter buffer), so each 200 ms
    // window is centred 60 ms after the moment.
    let mut ao = talking(
        at(&host, "a440", 1.65, 1.13, std::f32::consts::PI - 0.6),
        440.0,
    );
    ao.driver = Driver::Circle {
        radius: 2.0,
        speed: 2.0,
    };
    let (ao, a_tap) = listening(ao);
    let a = actors::join(ao).await.unwrap();
    let t0 = tokio::time::Instant::now();
    let window = |t: f64| t0 + Duration::from_secs_f64(t + 0.06 - 0.1);

    // A on the left.
    tokio::time::sleep_until(window(0.6)).await;
    let left = record(&tap, Duration::from_millis(200)).await;
    assert!(
        left.len() >= 2 * 960 * 7,
        "{} samples in 200 ms",
        left.len()
    );
    let (a_left, b_left) = (balance_db(&left, 440.0), balance_db(&left, 660.0));
    println!(
        "A (440 Hz) on the left: {a_left:+.1} dB left; B (660 Hz) on the right: {b_left:+.1} dB left"
    );
    assert!(a_left >= 6.0, "440 Hz {a_left:.1} dB louder left, want ≥ 6");
    assert!(
        b_left <= -6.0,
        "660 Hz {:.1} dB louder right, want ≥ 6",
        -b_left
    );
    // C contributes nothing: no 550 Hz beyond the codec's noise.
    let tone = power(&left, 0, 440.0) + power(&left, 1, 440.0);
    let far = power(&left, 0, 550.0) + power(&left, 1, 550.0);
    assert!(
        far < tone * 1e-3,
        "550 Hz at {:.1} dB of 440 Hz",
        10.0 * (far / tone).log10()
    );

    // A has walked round behind to the right.
    tokio::time::sleep_until(window(std::f64::consts::PI + 0.6)).await;
    let right = record(&tap, Duration::from_millis(200)).await;
    let a_right = balance_db(&right, 440.0);
    println!("A (440 Hz) now on the right: {a_right:+.1} dB left");
    assert!(
        a_right <= -6.0,
        "440 Hz should follow A to the right: {a_right:.1} dB left"
    );

    // Nobody hears themself: A's own mix holds B, not A's 440 Hz.
    let a_heard = std::mem::take(&mut *a_tap.lock().unwrap());
    let own = power(&a_heard, 0, 440.0) + power(&a_heard, 1, 440.0);
    let other = power(&a_heard, 0, 660.0) + power(&a_heard, 1, 660.0);
    assert!(
        other > 0.0 && own < other * 1e-3,
        "A hears itself at {:.1} dB of B",
        10.0 * (own / other).log10()
    );

    // The host's per-listener metadata: the listener heard A and B, never
    // itself or C; D and C (out of everyone's earshot) got no voice bytes.
    let r = listener.report();
    let ids: Vec<u64> = r.voice.speakers.iter().map(|s| s.id).collect();
    assert!(
        ids.contains(&a.id()) && ids.contains(&b.id()),
        "{:?}",
        r.voice
    );
    assert!(
        !ids.contains(&listener.id()) && !ids.contains(&c.id()),
        "{:?}",
        r.voice
    );
    let shares: f64 = r.voice.speakers.iter().map(|s| s.share).sum();
    assert!((shares - 1.0).abs() < 0.05, "shares sum to {shares}");
    let stats = host.audio_stats().await.unwrap();
    for (id, s) in &stats.streams {
        println!(
            "talker {id}: jitter-buffer depth {} frames, jitter {:.1} ms",
            s.depth,
            s.jitter_us as f64 / 1e3
        );
    }
    println!(
        "server-added latency (arrival to mix leaving), 5 members: median {} µs, p99 {} µs; \
         p99 of its parts: wait for the tick {} µs, tick lag {} µs, tick work {} µs",
        stats.latency_p50_us,
        stats.latency_p99_us,
        stats.latency_wait_p99_us,
        stats.tick_lag_p99_us,
        stats.tick_work_p99_us
    );
    assert!(stats.latency_p99_us > 0);
    assert_eq!(
        stats.bytes_to.get(&d.id()),
        None,
        "bytes sent to the far listener"
    );
    assert_eq!(
        stats.bytes_to.get(&c.id()),
        None,
        "bytes sent to the far speaker"
    );
    assert!(d_tap.lock().unwrap().is_empty());
    assert_eq!(d.report().voice.stats.frames_received, 0);
    assert!(r.voice.stats.frames_received > 50, "{:?}", r.voice);
    for h in [listener, a, b, c, d] {
        h.leave("done").await;
    }
}

#[actix_rt::test]
async fn json_sessions_send_voice_as_binary_and_other_binary_is_still_refused() {
    let host = host().await;
    let mut raw = Raw::joined(&host, net::Encoding::Json, "browser").await;
    let voice = net::VoiceFrame {
        stream: 0,
        seq: 1,
        timestamp: 960,
        mix: None,
        packet: vec![0x48, 0, 0, 0],
    };
    raw.binary(&voice.encode()).await;
    // No error for the voice frame: the next reply is the ping's pong.
    raw.still_served().await;
    let control = net::encode(
        &net::ClientMsg::Ping(net::Ping { nonce: 1 }),
        net::Encoding::Binary,
    )
    .unwrap();
    raw.send_frame(control).await;
    let (code, msg) = raw.error().await;
    assert_eq!(code, net::ErrorCode::WrongFrameType, "{msg}");
    // A voice frame that lies about its metadata is refused by name.
    let mut bad = voice.encode();
    bad[1] = 1;
    bad.truncate(13);
    raw.binary(&bad).await;
    let (code, msg) = raw.error().await;
    assert_eq!(code, net::ErrorCode::Malformed, "{msg}");
    assert!(msg.contains("voice frame"), "{msg}");
    raw.still_served().await;
}

/// How well `x` matches a sine of `hz` at its best phase, in [0, 1].
fn tone_correlation(x: &[f32], hz: f64) -> f64 {
    let (mut s, mut c, mut e) = (0.0, 0.0, 0.0);
    for (i, &v) in x.iter().enumerate() {
        let ph = std::f64::consts::TAU * hz * i as f64 / 48_000.0;
        s += f64::from(v) * ph.sin();
        c += f64::from(v) * ph.cos();
        e += f64::from(v) * f64::from(v);
    }
    ((s * s + c * c) / (x.len() as f64 / 2.0) / e.max(1e-12)).sqrt()
}

#[actix_rt::test]
async fn a_lossy_jittery_uplink_is_smoothed_by_the_hosts_jitter_buffer() {
    let host = host().await;
    let (lo, tap) = listening(at(&host, "listener", 0.0, 0.0, 0.0));
    let listener = actors::join(lo).await.unwrap();
    let link = audio::link::LinkConfig {
        loss: 0.05,
        jitter: Duration::from_millis(30),
        seed: 5,
    };
    let mut to = talking(at(&host, "talker", 0.0, 2.0, 0.0), 440.0);
    to.uplink = Some(link);
    let talker = actors::join(to).await.unwrap();
    until(&listener, "the mix to flow", |r| {
        r.voice.stats.frames_played > 10
    })
    .await;
    let concealed_before = listener.report().voice.stats.frames_concealed;
    let heard = record_audio(&tap, 5.0, Duration::from_secs(30)).await;
    let listener_concealed = listener.report().voice.stats.frames_concealed - concealed_before;
    let stats = host.audio_stats().await.unwrap();
    let stream = stats.streams.get(&talker.id()).cloned().unwrap_or_default();
    let sent = talker.report().voice.stats.frames_sent;
    // The same seed replays the link's decisions: the longest loss burst.
    let mut replay = audio::link::Conditioner::new(link);
    let (mut burst, mut run, mut lost) = (0u32, 0u32, 0u32);
    for _ in 0..sent {
        if replay.route().is_none() {
            run += 1;
            lost += 1;
            burst = burst.max(run);
        } else {
            run = 0;
        }
    }
    // The longest wait between two packets the link alone can make: the
    // lost ones' frames and the one after, plus its jitter. Beyond that the
    // packets were held up before the host (the talker and this host share
    // this process's cores: a starved test process stalls them both), and
    // no buffer plays frames that have not come: each frame of such a
    // stall may be concealed.
    let link_gap_us = (u64::from(burst) + 1) * 20_000 + 30_000;
    let stalled = u32::try_from(
        stream
            .longest_gap_us
            .saturating_sub(link_gap_us)
            .div_ceil(20_000),
    )
    .unwrap_or(u32::MAX);
    let left: Vec<f32> = heard.iter().step_by(2).copied().collect();
    // Each 100 ms window's correlation is the mean over its ten 10 ms
    // pieces: a frame concealed while its packet was still on its way
    // (the buffer growing by a frame) shifts the tone's phase by 0.8 of a
    // period, which no whole-window sine matches but nobody hears as a
    // gap; a gap or garbage still drags its window down.
    let windows: Vec<f64> = left
        .chunks_exact(4800)
        .map(|w| {
            w.chunks_exact(480)
                .map(|p| tone_correlation(p, 440.0))
                .sum::<f64>()
                / 10.0
        })
        .collect();
    let worst = windows.iter().copied().fold(1.0, f64::min);
    println!(
        "uplink: {lost} of {sent} lost (longest burst {burst}); host stream {stream:?} (a stall of {stalled} frame(s) beyond the link's {link_gap_us} µs); listener worst 100 ms correlation {worst:.3} over {} windows, {listener_concealed} of its own frames concealed meanwhile; listener {:?}",
        windows.len(),
        listener.report().voice
    );
    assert_eq!(windows.len(), 50, "5 s of audio");
    assert!(stream.fec > 0, "losses were rebuilt from FEC: {stream:?}");
    if burst <= 2 {
        assert!(
            stream.longest_conceal_run <= 1 + stalled,
            "{stream:?}: single losses concealed {} in a row, {stalled} frame(s) of them a stall beyond the link's",
            stream.longest_conceal_run
        );
        // What the listener heard: every window clean of the tone's
        // breaks, but those a frame the listener's own playout concealed
        // (it starved), or a frame of the stall, can spoil: two windows
        // each at most (a frame may straddle two).
        let spoilt = windows.iter().filter(|&&c| c <= 0.9).count();
        let may_spoil = 2 * (listener_concealed as usize + stalled as usize);
        assert!(
            spoilt <= may_spoil,
            "{spoilt} windows at correlation 0.9 or under (worst {worst}), {may_spoil} explained by {listener_concealed} frame(s) the listener concealed and a stall of {stalled}"
        );
    } else {
        println!("a burst of {burst} losses: one frame of FEC cannot cover it");
        assert!(stream.longest_conceal_run <= burst + stalled, "{stream:?}");
    }
    talker.leave("done").await;
    listener.leave("done").await;
}
