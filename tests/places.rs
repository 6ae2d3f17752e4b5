//! Acoustic places through a real host: simulated voices (sine tones),
//! the host's per-listener mix by the world file's `[[place]]` tables, and
//! what each native client decodes, measured per tone (Goertzel).
//!
//! Frames: a member facing +Z has +X on its LEFT (world/src/lib.rs).

mod common;

use std::time::Duration;

use actors::{ClientHandle, Host, JoinOptions};
use common::spectral::*;
use common::*;
use world::{Driver, Viewpoint};

/// A host serving a 80 × 80 m room with these `[[place]]` tables.
async fn host_with_places(places: &str) -> Host {
    let text =
        format!("name = \"places\"\n[bounds]\nmin = [-40.0, -40.0]\nmax = [40.0, 40.0]\n{places}");
    let room = world::scene::parse(&text, "places.toml").expect("the test's world parses");
    host_with(|c| c.room = room).await
}

fn at(host: &Host, name: &str, x: f32, z: f32, heading: f32) -> JoinOptions {
    let mut o = opts(host, name);
    o.start = Viewpoint::new(glam::Vec3::new(x, 0.0, z), heading);
    o.driver = Driver::Still;
    o
}

/// A member standing at (x, z) talking `hz` and recording its mix.
async fn member(
    host: &Host,
    name: &str,
    x: f32,
    z: f32,
    heading: f32,
    hz: f32,
) -> (ClientHandle, Tap) {
    let (o, tap) = listening(talking(at(host, name, x, z, heading), hz));
    (actors::join(o).await.expect("join"), tap)
}

/// A tone's level in one channel, dBFS (a full-scale sine is 0).
fn dbfs(stereo: &[f32], ch: usize, hz: f64) -> f64 {
    10.0 * (4.0 * power(stereo, ch, hz)).max(1e-20).log10()
}

/// A tone's level over both ears (their powers summed), dB.
fn both_db(stereo: &[f32], hz: f64) -> f64 {
    10.0 * (4.0 * (power(stereo, 0, hz) + power(stereo, 1, hz)))
        .max(1e-20)
        .log10()
}

/// The louder ear's level of `hz`, dBFS.
fn loudest_ear(stereo: &[f32], hz: f64) -> f64 {
    dbfs(stereo, 0, hz).max(dbfs(stereo, 1, hz))
}

/// Waits for `c`'s mix to flow, then records a second of it.
async fn second_of(c: &ClientHandle, tap: &Tap) -> Vec<f32> {
    until(c, "its mix to flow", |r| r.voice.stats.frames_played > 20).await;
    // The mixes settle: every talker placed, every glide done.
    tokio::time::sleep(Duration::from_millis(500)).await;
    record_audio(tap, 1.0, Duration::from_secs(20)).await
}

const BOOTH: &str =
    "[[place]]\nid = \"booth\"\nkind = \"booth\"\nmin = [1.0, -2.0]\nmax = [5.0, 2.0]\n";

#[actix_rt::test]
async fn a_booth_is_sealed_both_ways_and_its_members_hear_each_other() {
    let host = host_with_places(BOOTH).await;
    // Two talkers in the booth, a listener 2 m outside its edge, and a
    // talker outside.
    let (a, a_tap) = member(&host, "a440", 2.0, 0.0, -std::f32::consts::FRAC_PI_2, 440.0).await;
    let (b, b_tap) = member(&host, "b660", 4.0, 0.0, std::f32::consts::FRAC_PI_2, 660.0).await;
    let (c, _c_tap) = member(&host, "c880", -1.0, 2.0, 0.0, 880.0).await;
    let (lo, l_tap) = listening(at(&host, "outside", -1.0, 0.0, 0.0));
    let l = actors::join(lo).await.unwrap();
    let outside = second_of(&l, &l_tap).await;
    let in_a = second_of(&a, &a_tap).await;
    let in_b = second_of(&b, &b_tap).await;
    let out = |hz| loudest_ear(&outside, hz);
    println!(
        "outside, 2 m from the booth: 440 Hz {:.1} dBFS, 660 Hz {:.1} dBFS (inside); 880 Hz {:.1} dBFS (outside)",
        out(440.0),
        out(660.0),
        out(880.0)
    );
    println!(
        "in the booth: A hears 660 Hz at {:.1} dBFS and 880 Hz at {:.1}; B hears 440 Hz at {:.1} and 880 Hz at {:.1}",
        loudest_ear(&in_a, 660.0),
        loudest_ear(&in_a, 880.0),
        loudest_ear(&in_b, 440.0),
        loudest_ear(&in_b, 880.0)
    );
    assert!(out(440.0) < -60.0 && out(660.0) < -60.0, "the booth leaks");
    assert!(out(880.0) > -30.0, "the outside talker is heard outside");
    assert!(loudest_ear(&in_a, 880.0) < -60.0, "A hears outside");
    assert!(loudest_ear(&in_b, 880.0) < -60.0, "B hears outside");
    // As on an open floor 2 m apart: −6 dB of the source's level (the
    // distance model), the head's shadow aside.
    assert!(loudest_ear(&in_a, 660.0) > -20.0, "A does not hear B");
    assert!(loudest_ear(&in_b, 440.0) > -20.0, "B does not hear A");
    // Nor is a frame of the booth's voices sent to the outside: its
    // mixes name the outside talker alone.
    let r = l.report();
    let ids: Vec<u64> = r.voice.speakers.iter().map(|s| s.id).collect();
    assert_eq!(ids, [c.id()], "{:?}", r.voice);
    // Each report says where the speakers it heard stood, and where it is.
    assert_eq!(r.voice.speakers[0].place, None);
    let ra = a.report();
    let heard_b = ra
        .voice
        .speakers
        .iter()
        .find(|s| s.id == b.id())
        .expect("A heard B");
    assert_eq!(heard_b.place.as_deref(), Some("booth"), "{:?}", ra.voice);
    assert_eq!(ra.place.as_deref(), Some("booth"));
    assert_eq!(r.place, None);
    for h in [a, b, c, l] {
        h.leave("done").await;
    }
}

#[actix_rt::test]
async fn a_leaking_booth_is_heard_outside_its_leak_down() {
    let host =
        host_with_places(&BOOTH.replace("max = [5.0, 2.0]\n", "max = [5.0, 2.0]\nleak_db = -20\n"))
            .await;
    // The listener faces +Z at the origin: A in the booth 3 m to its left,
    // B on the open floor 3 m to its right, the same distance and angle.
    let (a, _) = member(&host, "a440", 3.0, 0.0, 0.0, 440.0).await;
    let (b, _) = member(&host, "b660", -3.0, 0.0, 0.0, 660.0).await;
    let (lo, tap) = listening(at(&host, "outside", 0.0, 0.0, 0.0));
    let l = actors::join(lo).await.unwrap();
    let heard = second_of(&l, &tap).await;
    let down = both_db(&heard, 660.0) - both_db(&heard, 440.0);
    println!(
        "a voice from a booth with leak_db = -20, heard outside: {down:.1} dB below one from the open floor"
    );
    assert!((down - 20.0).abs() <= 2.0, "{down:.1} dB down, want 20 ± 2");
    for h in [a, b, l] {
        h.leave("done").await;
    }
}

#[actix_rt::test]
async fn six_at_a_table_hear_the_five_others_alike_from_where_they_sit() {
    let host = host_with_places(
        "[[place]]\nid = \"table\"\nkind = \"table\"\nmin = [-3.0, -2.0]\nmax = [3.0, 2.0]\nlevel_db = -6\n",
    )
    .await;
    // Two rows of three facing each other across the table, 2.5 to 5.8 m
    // apart: the south row faces +Z (north), the north row −Z.
    let seats: [(f32, f32, f32, f32); 6] = [
        (-2.5, -1.5, 0.0, 300.0),
        (0.0, -1.5, 0.0, 450.0),
        (2.5, -1.5, 0.0, 600.0),
        (-2.5, 1.5, std::f32::consts::PI, 750.0),
        (0.0, 1.5, std::f32::consts::PI, 900.0),
        (2.5, 1.5, std::f32::consts::PI, 1050.0),
    ];
    let mut members = Vec::new();
    for (i, &(x, z, h, hz)) in seats.iter().enumerate() {
        members.push(member(&host, &format!("m{i}"), x, z, h, hz).await);
    }
    for (i, (c, tap)) in members.iter().enumerate() {
        let heard = second_of(c, tap).await;
        let levels: Vec<(f32, f64)> = seats
            .iter()
            .enumerate()
            .filter(|(j, _)| *j != i)
            .map(|(_, s)| (s.3, both_db(&heard, f64::from(s.3))))
            .collect();
        let (lo, hi) = levels.iter().fold((f64::MAX, f64::MIN), |(lo, hi), l| {
            (lo.min(l.1), hi.max(l.1))
        });
        println!(
            "m{i} at the table hears {}: a spread of {:.2} dB",
            levels
                .iter()
                .map(|(hz, db)| format!("{hz} Hz {db:.1} dB"))
                .collect::<Vec<_>>()
                .join(", "),
            hi - lo
        );
        assert!(
            hi - lo <= 1.5,
            "m{i}: the five others spread over {:.2} dB",
            hi - lo
        );
        // The ones beside it along its row: the one to its left (+X for the
        // south row, −X for the north row) louder in its left ear.
        let (x, _, h, _) = seats[i];
        let left_dir = if h == 0.0 { 1.0 } else { -1.0 };
        for (j, s) in seats.iter().enumerate() {
            if j == i || s.1 != seats[i].1 {
                continue;
            }
            let bal = balance_db(&heard, f64::from(s.3));
            let on_left = (s.0 - x) * left_dir > 0.0;
            println!(
                "  m{j} ({} Hz) on its {}: {bal:+.1} dB left",
                s.3,
                if on_left { "left" } else { "right" }
            );
            if on_left {
                assert!(bal >= 6.0, "m{i}: m{j} on its left at {bal:.1} dB left");
            } else {
                assert!(bal <= -6.0, "m{i}: m{j} on its right at {bal:.1} dB left");
            }
        }
    }
    for (c, _) in members {
        c.leave("done").await;
    }
}

#[actix_rt::test]
async fn a_talker_on_the_stage_is_heard_35_m_away_at_the_stages_level() {
    let host = host_with_places(
        "[[place]]\nid = \"stage\"\nkind = \"stage\"\ncenter = [0.0, -28.0]\nradius = 2.0\nlevel_db = -12\n",
    )
    .await;
    // The listener at (0, 7) faces the stage (−Z); the stage's talker is
    // 35 m ahead, and a talker on the open floor 4 m ahead is heard at
    // the distance model's 1/4, −12.04 dB: the stage's level.
    let (s, _) = member(&host, "stage440", 0.0, -28.0, 0.0, 440.0).await;
    let (b, _) = member(&host, "near660", 0.0, 3.0, 0.0, 660.0).await;
    let (lo, tap) = listening(at(&host, "far", 0.0, 7.0, std::f32::consts::PI));
    let l = actors::join(lo).await.unwrap();
    let heard = second_of(&l, &tap).await;
    let (stage, near) = (both_db(&heard, 440.0), both_db(&heard, 660.0));
    let off = stage - near - (-12.0 - 20.0 * 0.25f64.log10());
    println!(
        "the stage's talker 35 m away: {stage:.1} dB, the open floor's at 4 m (−12.04 dB): {near:.1} dB; the stage {off:+.2} dB off its level"
    );
    assert!(off.abs() <= 2.0, "the stage is {off:+.2} dB off its level");
    for h in [s, b, l] {
        h.leave("done").await;
    }
}

#[actix_rt::test]
async fn walking_into_a_booth_fades_over_the_glide_without_a_click() {
    let host = host_with_places(BOOTH).await;
    // Inside the booth a talker at 600 Hz, outside one at 900 Hz (both a
    // whole number of periods in 20 ms, so that the windows keep them
    // apart). The listener walks east at 1 m/s along z = −0.5 from
    // x = −1.5 and crosses into the booth at x = 1, 2.5 s on.
    let (inside, _) = member(&host, "in600", 3.0, 1.0, 0.0, 600.0).await;
    let (outside, _) = member(&host, "out900", 0.0, 4.0, 0.0, 900.0).await;
    let mut lo = at(&host, "walker", -1.5, -0.5, std::f32::consts::FRAC_PI_2);
    lo.driver = Driver::Line { speed: 1.0 };
    let (lo, tap) = listening(lo);
    let l = actors::join(lo).await.unwrap();
    let heard = record_audio(&tap, 4.5, Duration::from_secs(30)).await;
    let left: Vec<f32> = heard.iter().step_by(2).copied().collect();
    // Each tone's amplitude (the left ear) per 20 ms window, hopped by 10 ms.
    let env = |hz: f64| -> Vec<f64> {
        left.windows(960)
            .step_by(480)
            .map(|w| {
                let mono: Vec<f32> = w.iter().flat_map(|&x| [x, x]).collect();
                2.0 * power(&mono, 0, hz).sqrt()
            })
            .collect()
    };
    let (out, inn) = (env(900.0), env(600.0));
    let db = |a: f64| 20.0 * a.max(1e-10).log10();
    println!(
        "900 Hz / 600 Hz by 100 ms: {}",
        (0..out.len())
            .step_by(10)
            .map(|i| format!("{:.0}/{:.0}", db(out[i]), db(inn[i])))
            .collect::<Vec<_>>()
            .join(" ")
    );
    let top = out.iter().copied().fold(0.0, f64::max);
    let t10 = out
        .iter()
        .position(|&a| a < 0.1 * top)
        .expect("the outside voice fades");
    assert!(
        t10 > 20,
        "faded {} ms in: the walk had not reached the booth",
        t10 * 10
    );
    // Where it began to fall: the last window at 90 % of the level it had
    // 300 ms before it was gone.
    let before = out[t10.saturating_sub(30)];
    let t90 = (0..t10).rev().find(|&i| out[i] >= 0.9 * before).unwrap();
    let fade_ms = (t10 - t90) * 10;
    // After it, over the rest of the recording (as the booth test
    // measures: a 20 ms window holds the codec's noise of the booth's
    // voice).
    let after: Vec<f32> = heard[(t10 + 30) * 960..].to_vec();
    let gone = 2.0 * power(&after, 0, 900.0).sqrt();
    println!(
        "the outside voice fell from 90 % to 10 % in {fade_ms} ms (a linear 200 ms glide: 160 ms); afterwards {:.1} dBFS; the booth's voice rose to {:.1} dBFS",
        20.0 * gone.max(1e-10).log10(),
        20.0 * (2.0 * power(&after, 0, 600.0).sqrt()).log10()
    );
    assert!((100..=260).contains(&fade_ms), "faded over {fade_ms} ms");
    // The walker was told it came into the booth, once.
    let r = l.report();
    let entered: Vec<Option<&str>> = r
        .places_entered
        .iter()
        .map(|p| p.place.as_deref())
        .collect();
    assert_eq!(entered, [Some("booth")], "{:?}", r.places_entered);
    assert_eq!(r.place.as_deref(), Some("booth"));
    assert!(
        20.0 * gone.max(1e-10).log10() < -60.0,
        "the outside voice is still heard in the booth"
    );
    // No click: no sample step in the crossing beyond the steepest of the
    // two tones' own at their levels before and after.
    let span = |a: usize, b: usize| -> f32 {
        left[a * 480..(b * 480 + 960).min(left.len())]
            .windows(2)
            .map(|w| (w[1] - w[0]).abs())
            .fold(0.0, f32::max)
    };
    let steady = span(t90.saturating_sub(40), t90.saturating_sub(10)).max(span(t10 + 20, t10 + 50));
    let crossing = span(t90.saturating_sub(5), t10 + 5);
    println!("the largest sample step crossing: {crossing:.4}; steady either side: {steady:.4}");
    assert!(
        crossing <= 1.25 * steady,
        "a step of {crossing} crossing, {steady} steady"
    );
    for h in [inside, outside, l] {
        h.leave("done").await;
    }
}

/// The head's turn from the upper back in the host's animation of `id`.
async fn head_angle(host: &Host, id: u64) -> f32 {
    use world::body::Part;
    let a = host
        .zone()
        .send(actors::GetAnimation { id })
        .await
        .unwrap()
        .expect("animated");
    a.world
        .rot(Part::Head)
        .angle_between(a.world.rot(Part::UpperBack))
}

#[actix_rt::test]
async fn a_talkers_head_moves_in_the_hosts_animation_and_a_silent_ones_rests() {
    let host = host().await;
    let (t, _) = member(&host, "talker", 0.0, 0.0, 0.0, 220.0).await;
    let (so, _) = listening(at(&host, "silent", 2.0, 0.0, 0.0));
    let s = actors::join(so).await.unwrap();
    until(&s, "the talker's voice", |r| {
        r.voice.stats.frames_played > 20
    })
    .await;
    let (mut talker, mut silent) = (Vec::new(), Vec::new());
    for _ in 0..20 {
        talker.push(head_angle(&host, t.id()).await);
        silent.push(head_angle(&host, s.id()).await);
        tokio::time::sleep(Duration::from_millis(40)).await;
    }
    let range = |v: &[f32]| {
        let (lo, hi) = v
            .iter()
            .fold((f32::MAX, f32::MIN), |(a, b), &x| (a.min(x), b.max(x)));
        hi - lo
    };
    println!(
        "the head in the host's animation over 0.8 s: the talker's moved over {:.1}°, the silent member's over {:.2}°",
        range(&talker).to_degrees(),
        range(&silent).to_degrees()
    );
    assert!(
        range(&talker).to_degrees() > 2.0,
        "the talker's head hardly moves: {talker:?}"
    );
    assert!(
        range(&silent).to_degrees() < 0.1,
        "the silent member's head moves: {silent:?}"
    );
    for h in [t, s] {
        h.leave("done").await;
    }
}
