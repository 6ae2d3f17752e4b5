//! The meeting through a real host: raised hands in one queue for all and
//! the floor given by a moderator, the raised arm in the host's animation
//! walking and seated; moderators muting, removing, locking and ending;
//! each listener's own volumes and ignores, measured in recorded mixes.

mod common;

use std::time::Duration;

use actors::{ClientHandle, Host};
use common::*;
use glam::Vec3;
use net::{MeetingAct, MeetingRefusal, MeetingResult};
use world::body::Part;
use world::objects::Intent;
use world::{Driver, Viewpoint};

const MODERATOR: &str = "sesame";

async fn meeting_host() -> Host {
    host_with(|c| c.meeting.moderator_token = Some(MODERATOR.into())).await
}

async fn moderator(host: &Host, name: &str) -> ClientHandle {
    let mut o = opts(host, name);
    o.moderator_token = Some(MODERATOR.into());
    actors::join(o).await.expect("a moderator joins")
}

async fn meet(c: &ClientHandle, act: MeetingAct) -> MeetingResult {
    c.acts().meet(act).await.expect("an outcome")
}

fn done(r: &MeetingResult) -> bool {
    matches!(r, MeetingResult::Done { .. })
}

/// Waits until `pred` holds of every member's view of the meeting.
async fn all_see(cs: &[&ClientHandle], what: &str, pred: impl Fn(&net::MeetingState) -> bool) {
    for c in cs {
        until(c, what, |r| pred(&r.meeting)).await;
    }
}

async fn animation(host: &Host, id: u64) -> Option<actors::Animation> {
    host.zone().send(actors::GetAnimation { id }).await.unwrap()
}

/// Waits until the host's animation of `id` has the right wrist above the
/// head (by 10 cm), and says by how much.
async fn hand_above_head(host: &Host, id: u64, what: &str, seated: bool) -> f32 {
    let deadline = tokio::time::Instant::now() + SOON;
    loop {
        if let Some(a) = animation(host, id).await {
            let (wrist, head) = (a.world.pos(Part::RWrist), a.world.pos(Part::Head));
            if wrist.y > head.y + 0.1 && a.sitting == seated {
                return wrist.y - head.y;
            }
            assert!(
                tokio::time::Instant::now() < deadline,
                "{what}: wrist at {:.2} m, head at {:.2} m, sitting {}",
                wrist.y,
                head.y,
                a.sitting
            );
        }
        tokio::time::sleep(Duration::from_millis(30)).await;
    }
}

#[actix_rt::test]
async fn three_hands_queue_in_order_for_everyone_and_next_gives_the_first_the_floor() {
    let host = meeting_host().await;
    let m = moderator(&host, "mod").await;
    // A walks a circle; B stands by a chair; C stands.
    let mut ao = opts(&host, "ada");
    ao.driver = Driver::Circle {
        radius: 1.5,
        speed: 1.0,
    };
    ao.start = Viewpoint::new(Vec3::new(2.0, 0.0, 2.0), 0.0);
    let a = actors::join(ao).await.unwrap();
    let chair = world::scene::conference_room().chairs["chair2"].position;
    let mut bo = opts(&host, "bob");
    bo.start = Viewpoint::new(chair + Vec3::Z * 0.6, std::f32::consts::PI);
    let b = actors::join(bo).await.unwrap();
    let c = client(&host, "cy").await;
    let everyone = [&m, &a, &b, &c];
    all_see(&everyone, "the moderator", |s| s.moderators == [m.id()]).await;

    let sat = b
        .acts()
        .act(Intent::Sit {
            chair: Some("chair2".into()),
        })
        .await;
    assert!(matches!(sat, Some(net::Outcome::Applied { .. })), "{sat:?}");
    for who in [&a, &b, &c] {
        assert!(done(&meet(who, MeetingAct::Hand { up: true }).await));
    }
    let queue = [a.id(), b.id(), c.id()];
    all_see(&everyone, "three hands in order", |s| s.hands == queue).await;

    // The raised arm, in the host's animation: walking, and seated.
    let walking = hand_above_head(&host, a.id(), "ada walking", false).await;
    let p0 = animation(&host, a.id())
        .await
        .unwrap()
        .world
        .pos(Part::Pelvis);
    tokio::time::sleep(Duration::from_millis(300)).await;
    let again = hand_above_head(&host, a.id(), "ada still walking", false).await;
    let p1 = animation(&host, a.id())
        .await
        .unwrap()
        .world
        .pos(Part::Pelvis);
    assert!((p1 - p0).length() > 0.1, "ada walks: {p0} to {p1}");
    let seated = hand_above_head(&host, b.id(), "bob seated", true).await;
    println!("wrist above the head: walking {walking:.2} m and {again:.2} m, seated {seated:.2} m");

    // Only a moderator gives the floor.
    let r = meet(&c, MeetingAct::Next).await;
    assert!(
        matches!(
            &r,
            MeetingResult::Refused {
                reason: MeetingRefusal::NotModerator { .. },
                ..
            }
        ),
        "{r:?}"
    );
    assert!(done(&meet(&m, MeetingAct::Next).await));
    all_see(&everyone, "ada has the floor", |s| {
        s.floor == Some(a.id()) && s.hands == [b.id(), c.id()]
    })
    .await;
    for who in [&m, &b] {
        let notice = who.report().meeting.notice.unwrap_or_default();
        assert!(notice.contains("gave the floor to ada"), "{notice}");
    }
    // Her hand came down in the host's animation.
    let deadline = tokio::time::Instant::now() + SOON;
    loop {
        let an = animation(&host, a.id()).await.unwrap();
        if an.world.pos(Part::RWrist).y < an.world.pos(Part::RShoulder).y {
            break;
        }
        assert!(
            tokio::time::Instant::now() < deadline,
            "ada's hand stays up"
        );
        tokio::time::sleep(Duration::from_millis(30)).await;
    }
    // C lowers its own; B's stays.
    assert!(done(&meet(&c, MeetingAct::Hand { up: false }).await));
    all_see(&everyone, "one hand left", |s| s.hands == [b.id()]).await;
    hand_above_head(&host, b.id(), "bob still seated", true).await;
}
