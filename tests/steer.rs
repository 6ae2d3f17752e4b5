//! A participant that sends its keys (the browser page) rather than
//! positions: the host runs its pilot, with velocity and turn rate taken
//! from the keys, and everyone else sees it as they see any pilot.

mod common;

use std::time::Duration;

use common::*;
use net::{ClientMsg, Encoding, InputMsg, ServerMsg};
use world::steer::{Keys, TURN_RATE, WALK_SPEED};

fn input(keys: Keys) -> ClientMsg {
    ClientMsg::Input(InputMsg {
        keys,
        look_yaw_deg: 0.0,
        look_pitch_deg: 0.0,
    })
}

/// Reads `raw` for `dur`, answering pings, and returns the states of `id`.
async fn states_of(raw: &mut Raw, id: u64, dur: Duration) -> Vec<world::AvatarState> {
    let mut out = Vec::new();
    let t0 = tokio::time::Instant::now();
    while t0.elapsed() < dur {
        match raw.recv().await {
            Recv::Msg(ServerMsg::State(p)) if p.id == id => out.push(p.state),
            Recv::Msg(ServerMsg::Ping(p)) => {
                raw.send(&ClientMsg::Pong(net::Pong { nonce: p.nonce }))
                    .await;
            }
            Recv::Closed(r) => panic!("closed: {r:?}"),
            Recv::Msg(_) => {}
        }
    }
    out
}

/// A host that keeps sessions that only speak when their keys change
/// (as the page does when nobody touches it).
async fn patient_host() -> actors::Host {
    host_with(|c| c.session.timeout = Duration::from_secs(30)).await
}

#[actix_rt::test]
async fn keys_walk_the_avatar_for_everyone_with_the_keys_velocity() {
    let host = patient_host().await;
    let native = client(&host, "native").await;
    let mut observer = Raw::joined(&host, Encoding::Binary, "observer").await;
    let mut page = Raw::joined(&host, Encoding::Json, "page").await;
    until(&native, "the page to join", |r| {
        r.peers.iter().any(|p| p.name == "page")
    })
    .await;
    let id = native
        .report()
        .peers
        .iter()
        .find(|p| p.name == "page")
        .unwrap()
        .id;

    // The first input places the avatar, standing, before the board.
    page.send(&input(Keys::default())).await;
    let first = states_of(&mut observer, id, Duration::from_millis(300)).await;
    let start = first.first().expect("the placed avatar's state");
    assert_eq!(start.velocity_world, glam::Vec3::ZERO);
    let facing = world::heading_of(start.orientation);

    // Forward: the first moving state carries the walking speed along the
    // heading, exactly (not differentiated from positions). (States sent
    // before the keys changed may still be on their way: the test host's
    // heartbeat is a tenth of a second.)
    page.send(&input(Keys {
        forward: true,
        ..Keys::default()
    }))
    .await;
    let walking = states_of(&mut observer, id, Duration::from_millis(1200)).await;
    let v = walking
        .iter()
        .find(|s| s.velocity_world != glam::Vec3::ZERO)
        .expect("a state when walking starts");
    let want = glam::Vec3::new(facing.sin(), 0.0, facing.cos()) * WALK_SPEED;
    assert!(
        (v.velocity_world - want).length() < 1e-4,
        "{} vs {want}",
        v.velocity_world
    );
    assert_eq!(v.motion, world::MotionState::Walking);
    let moved = walking.last().unwrap().pos_world - start.pos_world;
    assert!(moved.dot(want.normalize()) > 1.0, "walked {moved} in 1.2 s");
    // The native client sees it walk too.
    until(&native, "the native client to see the page walk", |r| {
        r.peers.iter().any(|p| {
            p.id == id
                && p.last_position
                    .is_some_and(|q| (glam::Vec3::from(q) - start.pos_world).length() > 0.8)
        })
    })
    .await;

    // Turning while walking: the turn rate is the key's.
    page.send(&input(Keys {
        forward: true,
        turn_left: true,
        ..Keys::default()
    }))
    .await;
    let turning = states_of(&mut observer, id, Duration::from_millis(300)).await;
    let w = turning
        .iter()
        .find(|s| s.angular_velocity_world.y != 0.0)
        .expect("a state when turning starts");
    assert!((w.angular_velocity_world.y - TURN_RATE).abs() < 1e-5);
    assert!((w.curvature - TURN_RATE / WALK_SPEED).abs() < 1e-4);

    // Keys up: a stop, and the avatar stays where it stopped.
    page.send(&input(Keys::default())).await;
    let stopped = states_of(&mut observer, id, Duration::from_millis(500)).await;
    let at = stopped
        .iter()
        .position(|s| s.velocity_world == glam::Vec3::ZERO)
        .expect("a stop");
    let s = &stopped[at];
    assert!(
        stopped[at..]
            .iter()
            .all(|x| (x.pos_world - s.pos_world).length() < 1e-4)
    );

    // A steered session may not also claim positions.
    page.send(&ClientMsg::State(*s)).await;
    let (code, message) = loop {
        match page.recv().await {
            Recv::Msg(ServerMsg::Error(e)) => break (e.code, e.message),
            Recv::Closed(r) => panic!("closed: {r:?}"),
            Recv::Msg(_) => {}
        }
    };
    assert_eq!(code, net::ErrorCode::BadValue);
    assert!(message.contains("input"), "{message}");
}

#[actix_rt::test]
async fn a_steered_avatar_stops_at_the_rooms_wall() {
    let host = patient_host().await;
    let mut observer = Raw::joined(&host, Encoding::Binary, "observer").await;
    let mut page = Raw::joined(&host, Encoding::Json, "page").await;
    page.send(&input(Keys {
        back: true,
        ..Keys::default()
    }))
    .await;
    // Find the page's id from the first state anyone sees.
    let id = loop {
        if let Recv::Msg(ServerMsg::State(p)) = observer.recv().await {
            break p.id;
        }
    };
    // Backing away from the board towards the far wall (z = 6 in the
    // built-in room) for long enough to reach it: 8.5 m at 0.7 m/s.
    let mut last = None;
    for _ in 0..13 {
        let got = states_of(&mut observer, id, Duration::from_secs(1)).await;
        last = got.last().copied().or(last);
    }
    let last = last.expect("states while backing");
    let wall = 6.0 - world::steer::WALL_MARGIN;
    assert!((last.pos_world.z - wall).abs() < 1e-3, "{}", last.pos_world);
    assert!(
        last.velocity_world.length() < 1e-6,
        "{}",
        last.velocity_world
    );
}

/// The head's yaw relative to the pelvis in the host's animation, degrees
/// (positive looks left).
async fn head_yaw_deg(host: &actors::Host, id: u64) -> Option<f32> {
    use world::body::Part;
    let a = host
        .zone()
        .send(actors::GetAnimation { id })
        .await
        .unwrap()?;
    let rel = a.world.rot(Part::Pelvis).inverse() * a.world.rot(Part::Head);
    let ahead = rel * glam::Vec3::Z;
    Some(ahead.x.atan2(ahead.z).to_degrees())
}

#[actix_rt::test]
async fn the_inputs_look_turns_the_head_in_the_hosts_animation() {
    let host = patient_host().await;
    let mut observer = Raw::joined(&host, Encoding::Binary, "observer").await;
    let mut page = Raw::joined(&host, Encoding::Json, "page").await;
    page.send(&input(Keys::default())).await;
    let id = loop {
        if let Recv::Msg(ServerMsg::State(p)) = observer.recv().await {
            break p.id;
        }
    };
    let look = |yaw: f32| {
        ClientMsg::Input(InputMsg {
            keys: Keys::default(),
            look_yaw_deg: yaw,
            look_pitch_deg: 0.0,
        })
    };
    for (asked, want) in [
        (40.0, 40.0),
        (-200.0, -world::steer::MAX_LOOK_DEG),
        (0.0, 0.0),
    ] {
        page.send(&look(asked)).await;
        let deadline = tokio::time::Instant::now() + SOON;
        loop {
            let got = head_yaw_deg(&host, id).await;
            if got.is_some_and(|y| (y - want).abs() < 8.0) {
                break;
            }
            assert!(
                tokio::time::Instant::now() < deadline,
                "asked to look {asked}°, the head is at {got:?}° (want {want}°)"
            );
            tokio::time::sleep(Duration::from_millis(50)).await;
        }
    }
}
