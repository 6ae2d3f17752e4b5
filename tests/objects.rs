//! Shared objects through the running system: touches that press or point,
//! chairs one sitter at a time, strokes in one order for everyone, refusals
//! that change nothing.

mod common;

use std::time::Duration;

use actors::{ClientHandle, Host};
use common::*;
use glam::{Vec2, Vec3};
use net::{Encoding, ErrorCode, Outcome};
use world::objects::slideboard::BoardAction;
use world::objects::{Intent, Refusal, Room};
use world::{Driver, Viewpoint};

fn room() -> Room {
    world::scene::conference_room()
}

/// Where to stand `d` metres in front of the board's next button, facing it.
fn before_next(d: f32) -> Viewpoint {
    let r = room();
    let b = &r.boards["board"];
    let button = b.button_world(BoardAction::Next);
    let at = Vec3::new(button.x, 0.0, button.z) + b.normal_world() * d;
    Viewpoint::new(at, std::f32::consts::PI)
}

async fn standing(host: &Host, name: &str, at: Viewpoint) -> ClientHandle {
    let mut o = opts(host, name);
    o.driver = Driver::Still;
    o.start = at;
    actors::join(o).await.expect("join")
}

/// Waits until the host has heard where everyone stands (a first state).
async fn placed(watcher: &ClientHandle, others: &[&ClientHandle]) {
    until(watcher, "everyone's first state", |_| {
        others
            .iter()
            .all(|c| c.id() == watcher.id() || updates_from(watcher, c.id()) > 0)
    })
    .await;
}

fn touch_next() -> Intent {
    let r = room();
    let b = &r.boards["board"];
    Intent::Touch {
        sensor: "board.next".into(),
        point: b.button_world(BoardAction::Next),
        normal: b.normal_world(),
    }
}

async fn until_room(c: &ClientHandle, what: &str, pred: impl Fn(&Room) -> bool) {
    let acts = c.acts();
    let deadline = tokio::time::Instant::now() + SOON;
    while !pred(&acts.room()) {
        assert!(
            tokio::time::Instant::now() < deadline,
            "timed out waiting for {what}"
        );
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
}

#[actix_rt::test]
async fn near_presses_far_points_too_far_is_refused_and_everyone_sees_who() {
    let host = host().await;
    let a = standing(&host, "ada", before_next(0.5)).await;
    let b = standing(&host, "bob", before_next(4.0)).await;
    let c = standing(&host, "cy", before_next(10.0)).await;
    placed(&a, &[&b, &c]).await;
    placed(&c, &[&a, &b]).await;

    let out = a.acts().act(touch_next()).await.unwrap();
    assert_eq!(
        out,
        Outcome::Applied {
            object: "board".into(),
            version: 1
        }
    );
    for m in [&a, &b, &c] {
        until_room(m, "slide 2", |r| r.boards["board"].current == 1).await;
        until(m, "ada's press", |r| {
            r.gestures_seen
                .iter()
                .any(|g| g.who == a.id() && g.gesture == "press")
        })
        .await;
    }

    let out = b.acts().act(touch_next()).await.unwrap();
    assert_eq!(
        out,
        Outcome::Applied {
            object: "board".into(),
            version: 2
        }
    );
    let button = room().boards["board"].button_world(BoardAction::Next);
    for m in [&a, &b, &c] {
        until_room(m, "slide 3", |r| r.boards["board"].current == 2).await;
        until(m, "bob's point", |r| {
            r.gestures_seen
                .iter()
                .any(|g| g.who == b.id() && g.gesture == "point")
        })
        .await;
    }

    match c.acts().act(touch_next()).await.unwrap() {
        Outcome::Refused {
            reason: Refusal::OutOfRange {
                distance, range, ..
            },
            message,
        } => {
            assert!((distance - 10.0).abs() < 0.2, "{distance}");
            assert!((range - 6.0).abs() < 1e-6);
            assert!(
                message.contains("10.0 m") && message.contains("6.0 m"),
                "{message}"
            );
        }
        other => panic!("{other:?}"),
    }
    tokio::time::sleep(Duration::from_millis(200)).await;
    for m in [&a, &b, &c] {
        assert_eq!(
            m.acts().room().boards["board"].current,
            2,
            "the slide stays"
        );
        let r = m.report();
        assert!(
            !r.gestures_seen.iter().any(|g| g.who == c.id()),
            "no gesture for a refusal"
        );
    }
    let _ = button;
}

#[actix_rt::test]
async fn two_at_once_on_one_chair_exactly_one_sits() {
    let host = host().await;
    let chair = room().chairs["chair2"].position;
    let at = Viewpoint::new(chair + Vec3::Z * 0.6, std::f32::consts::PI);
    let p = standing(&host, "pat", at).await;
    let q = standing(&host, "quin", at).await;
    placed(&p, &[&q]).await;
    placed(&q, &[&p]).await;
    let sit = Intent::Sit {
        chair: Some("chair2".into()),
    };
    let (pa, qa) = (p.acts(), q.acts());
    let (x, y) = tokio::join!(pa.act(sit.clone()), qa.act(sit.clone()));
    let outcomes = [x.unwrap(), y.unwrap()];
    let sat = outcomes
        .iter()
        .filter(|o| matches!(o, Outcome::Applied { .. }))
        .count();
    let taken = outcomes
        .iter()
        .filter(|o| {
            matches!(
                o,
                Outcome::Refused {
                    reason: Refusal::Taken { .. },
                    ..
                }
            )
        })
        .count();
    assert_eq!((sat, taken), (1, 1), "{outcomes:?}");
    for m in [&p, &q] {
        until_room(m, "one sitter", |r| r.seated.len() == 1).await;
    }
}

#[actix_rt::test]
async fn strokes_drawn_at_once_come_out_in_one_order_for_everyone() {
    let host = host().await;
    let mut drawers = Vec::new();
    for (i, name) in ["dee", "eve", "fay"].iter().enumerate() {
        drawers.push(
            standing(
                &host,
                name,
                Viewpoint::new(Vec3::new(i as f32, 0.0, 3.0), 0.0),
            )
            .await,
        );
    }
    let mut tasks = Vec::new();
    for (i, d) in drawers.iter().enumerate() {
        let acts = d.acts();
        tasks.push(async move {
            for k in 0..5 {
                let y = (i * 5 + k) as f32 / 20.0;
                let out = acts
                    .act(Intent::Stroke {
                        board: "board".into(),
                        points: vec![Vec2::new(0.1, y), Vec2::new(0.9, y)],
                        colour: [0, 0, 255],
                        width: 0.01,
                    })
                    .await;
                assert!(matches!(out, Some(Outcome::Applied { .. })), "{out:?}");
            }
        });
    }
    futures_util::future::join_all(tasks).await;
    for d in &drawers {
        until_room(d, "15 strokes", |r| {
            r.boards["board"].strokes[0].len() == 15
        })
        .await;
    }
    let order = |d: &ClientHandle| -> Vec<(u64, u32)> {
        d.acts().room().boards["board"].strokes[0]
            .iter()
            .map(|s| (s.author, (s.points[0].y * 20.0).round() as u32))
            .collect()
    };
    let first = order(&drawers[0]);
    for d in &drawers[1..] {
        assert_eq!(order(d), first, "everyone sees one order");
    }
    // Each drawer's own strokes stay in the order it drew them.
    for d in &drawers {
        let mine: Vec<u32> = first
            .iter()
            .filter(|(a, _)| *a == d.id())
            .map(|(_, y)| *y)
            .collect();
        let mut sorted = mine.clone();
        sorted.sort_unstable();
        assert_eq!(mine, sorted);
    }
}

#[actix_rt::test]
async fn malformed_intents_are_refused_with_the_problem_and_change_nothing() {
    let host = host().await;
    let a = standing(&host, "ada", before_next(0.5)).await;
    let acts = a.acts();
    let before = acts.room();
    let refused = |o: Option<Outcome>| match o {
        Some(Outcome::Refused { message, .. }) => message,
        other => panic!("expected a refusal, got {other:?}"),
    };
    let m = refused(
        acts.act(Intent::Slide {
            board: "nope".into(),
            to: world::objects::SlideTo::Next,
        })
        .await,
    );
    assert!(m.contains("no slideboard called 'nope'"), "{m}");
    let m = refused(
        acts.act(Intent::Stroke {
            board: "board".into(),
            points: vec![Vec2::new(f32::NAN, 0.5), Vec2::new(0.5, 0.5)],
            colour: [0; 3],
            width: 0.01,
        })
        .await,
    );
    assert!(m.contains("not a finite number"), "{m}");
    let m = refused(
        acts.act(Intent::Stroke {
            board: "board".into(),
            points: vec![Vec2::splat(0.5); 3000],
            colour: [0; 3],
            width: 0.01,
        })
        .await,
    );
    assert!(m.contains("3000 points is over the limit of 2048"), "{m}");
    let chair = Intent::Sit {
        chair: Some("chair2".into()),
    };
    assert!(matches!(
        acts.act(chair.clone()).await,
        Some(Outcome::Applied { .. })
    ));
    let m = refused(acts.act(chair).await);
    assert!(m.contains("already sitting on 'chair2'"), "{m}");
    let now = acts.room();
    assert_eq!(now.boards, before.boards, "no refusal touched the board");

    // 100 000 points do not fit a message at all: the frame is refused.
    let mut raw = Raw::joined(&host, Encoding::Binary, "raw").await;
    raw.send(&net::ClientMsg::Intent(net::IntentMsg {
        seq: 1,
        intent: Intent::Stroke {
            board: "board".into(),
            points: vec![Vec2::splat(0.5); 100_000],
            colour: [0; 3],
            width: 0.01,
        },
    }))
    .await;
    let (code, message) = raw.error().await;
    assert_eq!(code, ErrorCode::TooLarge, "{message}");
    raw.still_served().await;
    // And the session goes on.
    let out = acts.act(Intent::Stand).await;
    assert!(matches!(out, Some(Outcome::Applied { .. })), "{out:?}");
}

#[actix_rt::test]
async fn a_sitter_who_leaves_is_stood_up_for_everyone() {
    let host = host().await;
    let watcher = client(&host, "wat").await;
    let sitter = standing(&host, "sid", Viewpoint::new(Vec3::new(0.0, 0.0, -0.5), 0.0)).await;
    assert!(matches!(
        sitter.acts().act(Intent::Sit { chair: None }).await,
        Some(Outcome::Applied { .. })
    ));
    until_room(&watcher, "a sitter", |r| r.seated.len() == 1).await;
    sitter.leave("bye").await;
    until_room(&watcher, "the chair free again", |r| r.seated.is_empty()).await;
}

async fn animation(host: &Host, id: u64) -> Option<actors::Animation> {
    host.zone().send(actors::GetAnimation { id }).await.unwrap()
}

/// Waits until the host's animation of `id` satisfies `pred`.
async fn until_animated(
    host: &Host,
    id: u64,
    what: &str,
    pred: impl Fn(&actors::Animation) -> bool,
) {
    let deadline = tokio::time::Instant::now() + SOON;
    loop {
        if let Some(a) = animation(host, id).await
            && pred(&a)
        {
            return;
        }
        if tokio::time::Instant::now() >= deadline {
            let a = animation(host, id).await;
            panic!(
                "timed out waiting for {what}: {:?}",
                a.map(|a| (
                    a.palm,
                    a.beam,
                    a.sitting,
                    a.world.pos(world::body::Part::LHip),
                    a.world.pos(world::body::Part::LKnee)
                ))
            );
        }
        tokio::time::sleep(Duration::from_millis(30)).await;
    }
}

#[actix_rt::test]
async fn the_hosts_drones_play_press_point_and_sit() {
    let host = host().await;
    let a = standing(&host, "ada", before_next(0.5)).await;
    let b = standing(&host, "bob", before_next(4.0)).await;
    placed(&a, &[&b]).await;
    placed(&b, &[&a]).await;
    let button = room().boards["board"].button_world(BoardAction::Next);

    a.acts().act(touch_next()).await.unwrap();
    until_animated(&host, a.id(), "ada's palm on the button", |an| {
        // The palm's centre on the button, within a centimetre.
        an.palm
            .is_some_and(|(palm, _)| (palm - button).length() < 0.01)
    })
    .await;

    b.acts().act(touch_next()).await.unwrap();
    until_animated(&host, b.id(), "bob's beam through the button", |an| {
        an.beam.is_some_and(|(origin, dir)| {
            let t = (button - origin).dot(dir).max(0.0);
            (origin + dir * t - button).length() < 0.01
        })
    })
    .await;

    let chair = room().chairs["chair2"].position;
    let c = standing(
        &host,
        "cy",
        Viewpoint::new(chair + Vec3::Z * 0.6, std::f32::consts::PI),
    )
    .await;
    placed(&a, &[&c]).await;
    let out = c
        .acts()
        .act(Intent::Sit {
            chair: Some("chair2".into()),
        })
        .await;
    assert!(matches!(out, Some(Outcome::Applied { .. })), "{out:?}");
    until_animated(&host, c.id(), "cy seated", |an| an.sitting).await;
}

#[actix_rt::test]
async fn each_member_is_animated_with_its_own_skeleton() {
    let Some(nancy) = world::testdata::require("hanim_vrml/NancyPrototypes.wrl") else {
        return;
    };
    let host = host().await;
    let plain = client(&host, "plain").await;
    let mut o = opts(&host, "nancy");
    o.avatar = Some(std::fs::read(&nancy).unwrap());
    let worn = actors::join(o).await.unwrap();
    placed(&plain, &[&worn]).await;
    placed(&worn, &[&plain]).await;
    use world::body::{Body, Part};
    // The left thigh: the bone the host's character of each member bends.
    let thigh = |w: &world::anim::World| (w.pos(Part::LHip) - w.pos(Part::LKnee)).length();
    let rest_thigh = |b: &Body| (b.rest[&Part::LHip] - b.rest[&Part::LKnee]).length();
    let want_default = rest_thigh(&world::hanim::default_avatar().body);
    let want_nancy = rest_thigh(&world::hanim::load_file(&nancy).unwrap().body);
    assert!(
        (want_default - want_nancy).abs() > 0.005,
        "the two avatars differ: {want_default} m and {want_nancy} m"
    );
    until_animated(&host, plain.id(), "the default thigh", |an| {
        (thigh(&an.world) - want_default).abs() < 1e-3
    })
    .await;
    until_animated(
        &host,
        worn.id(),
        &format!("Nancy's thigh {want_nancy}"),
        |an| (thigh(&an.world) - want_nancy).abs() < 1e-3,
    )
    .await;
}

/// A member wearing a VRM file: the others see its hash, the host serves
/// the file and its body, and animates the member with the VRM's own
/// skeleton (the robot's 0.50 m thigh, its T-pose arms lowered to hang).
#[actix_rt::test]
async fn a_vrm_member_is_animated_with_its_own_skeleton() {
    let Some(robot) = world::testdata::require("vrm/debug_robot.vrm") else {
        return;
    };
    let file = std::fs::read(&robot).unwrap();
    let hash = actors::content_hash(&file);
    let host = host().await;
    let plain = client(&host, "plain").await;
    let mut o = opts(&host, "robot");
    o.avatar = Some(file.clone());
    let worn = actors::join(o).await.unwrap();
    placed(&plain, &[&worn]).await;
    placed(&worn, &[&plain]).await;
    let seen = plain
        .report()
        .peers
        .into_iter()
        .find(|p| p.name == "robot")
        .expect("plain sees the robot");
    assert_eq!(seen.avatar.as_deref(), Some(hash.as_str()));
    use world::body::Part;
    let body = world::hanim::load_file(&robot).unwrap().body;
    let want = (body.rest[&Part::LHip] - body.rest[&Part::LKnee]).length();
    let default = world::hanim::default_avatar().body;
    let other = (default.rest[&Part::LHip] - default.rest[&Part::LKnee]).length();
    assert!((want - other).abs() > 0.02, "{want} m and {other} m");
    until_animated(
        &host,
        worn.id(),
        &format!("the robot's thigh {want}"),
        |an| {
            let w = &an.world;
            (w.pos(Part::LHip) - w.pos(Part::LKnee)).length() - want < 1e-3
            && (w.pos(Part::LHip) - w.pos(Part::LKnee)).length() - want > -1e-3
            // Standing, its arms hang: each wrist below its elbow.
            && w.pos(Part::LWrist).y < w.pos(Part::LElbow).y
            && w.pos(Part::RWrist).y < w.pos(Part::RElbow).y
        },
    )
    .await;
    // The host serves on this thread: ask from another.
    let url = format!("http://{}", host.addr());
    let get = |path: String| {
        let url = url.clone();
        tokio::task::spawn_blocking(move || common::process::http("GET", &url, &path, None))
    };
    let (status, served) = get(format!("/avatars/{hash}")).await.unwrap();
    assert_eq!(status, 200);
    assert_eq!(served, file);
    let (status, glb) = get(format!("/avatars/{hash}/body.glb")).await.unwrap();
    assert_eq!(status, 200);
    let want_glb = world::hanim::glb::write(&world::hanim::parse(&file, "x").unwrap()).unwrap();
    assert_eq!(glb, want_glb.bytes);
}
