//! Interest management through the running host: a near member hears every
//! update, a member beyond the zone's radius hears none, and one that walks
//! into range is sent a fresh state at once.

mod common;

use std::time::Duration;

use common::*;
use world::interest::Interest;
use world::{Driver, Viewpoint};

const INTEREST: Interest = Interest {
    near_m: 5.0,
    radius_m: 20.0,
    far_interval_s: 0.5,
};

async fn placed(host: &actors::Host, name: &str, x: f32, driver: Driver) -> actors::ClientHandle {
    let mut o = opts(host, name);
    o.driver = driver;
    o.start = Viewpoint::new(glam::Vec3::new(x, 0.0, 0.0), 0.0);
    let c = actors::join(o).await.expect("join");
    until(&c, "a first state sent", |r| r.updates_sent > 0).await;
    c
}

#[actix_rt::test]
async fn a_far_member_gets_nothing_and_a_near_one_everything() {
    let host = host_with(|c| c.interest = INTEREST).await;
    let near = placed(&host, "near", 2.0, Driver::Still).await;
    let far = placed(&host, "far", 60.0, Driver::Still).await;
    // Both are placed before the walker's first state: neither is in the
    // "not yet placed, hears everyone" state.
    tokio::time::sleep(Duration::from_millis(300)).await;
    let walker = placed(
        &host,
        "walker",
        0.0,
        Driver::Circle {
            radius: 1.0,
            speed: 1.0,
        },
    )
    .await;
    let id = walker.welcome().you;
    tokio::time::sleep(Duration::from_millis(1500)).await;
    let sent = walker.leave("done").await.updates_sent;
    assert!(sent >= 10, "the walker sent {sent} updates");
    until(&near, "every update of the walker", |_| {
        updates_from(&near, id) >= sent
    })
    .await;
    assert_eq!(updates_from(&near, id), sent, "exactly every update");
    // The far member knows the walker joined and left, but not where it
    // walked.
    until(&far, "the walker's leaving", |r| {
        r.peers.iter().any(|p| p.id == id && !p.present)
    })
    .await;
    assert_eq!(updates_from(&far, id), 0);
}

#[actix_rt::test]
async fn walking_into_range_brings_a_fresh_state() {
    // A 5 s heartbeat: a member standing still sends its first state and
    // nothing for 5 s after, so only the relay can bring it to a newcomer.
    let host = host_with(|c| {
        c.interest = INTEREST;
        c.reckoning.heartbeat_s = 5.0;
    })
    .await;
    let stander = placed(&host, "stander", 0.0, Driver::Still).await;
    let id = stander.welcome().you;
    // 40 m off, walking towards the stander at 8 m/s: out of range for its
    // first 2.5 s.
    let mut o = opts(&host, "arriving");
    o.driver = Driver::Line { speed: 8.0 };
    o.start = Viewpoint::new(
        glam::Vec3::new(-40.0, 0.0, 0.0),
        std::f32::consts::FRAC_PI_2,
    );
    let arriving = actors::join(o).await.expect("join");
    tokio::time::sleep(Duration::from_millis(1500)).await;
    assert_eq!(updates_from(&arriving, id), 0, "still out of range");
    until(&arriving, "a fresh state on coming into range", |_| {
        updates_from(&arriving, id) > 0
    })
    .await;
    assert_eq!(updates_from(&arriving, id), 1);
    assert_eq!(stander.report().updates_sent, 1, "no heartbeat yet");
}

#[actix_rt::test]
async fn the_far_band_hears_a_capped_rate() {
    let host = host_with(|c| c.interest = INTEREST).await;
    // A listener 12 m off, in the far band: it hears at most two of the
    // circler's ten updates a second (the test host's heartbeat).
    let banded = placed(&host, "banded", 12.0, Driver::Still).await;
    let circler = placed(
        &host,
        "circler",
        0.0,
        Driver::Circle {
            radius: 1.0,
            speed: 1.0,
        },
    )
    .await;
    let id = circler.welcome().you;
    tokio::time::sleep(Duration::from_millis(500)).await;
    let (heard_before, sent_before) = (updates_from(&banded, id), circler.report().updates_sent);
    tokio::time::sleep(Duration::from_secs(2)).await;
    let sent = circler.report().updates_sent - sent_before;
    let heard = updates_from(&banded, id) - heard_before;
    assert!(sent >= 15, "the circler sent {sent} in the window");
    // One per 0.5 s, a tick's slack aside.
    assert!(
        (3..=6).contains(&heard),
        "the far band heard {heard} of {sent}"
    );
}
