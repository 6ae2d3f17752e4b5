//! The host runs one Avatar actor per member, and one pose source entry
//! each, as members join, resume and leave: a real host and real clients.

mod common;

use std::time::Duration;

use actors::Host;
use common::*;

/// Waits until the host runs as many avatar actors, and holds as many
/// entries in its pose source, as its roster has members (`n`).
async fn avatars_match(host: &Host, n: usize, what: &str) {
    let deadline = tokio::time::Instant::now() + SOON;
    loop {
        let s = host.stats().await.unwrap();
        if s.members.len() == n && s.avatars == n && s.poses == n {
            return;
        }
        assert!(
            tokio::time::Instant::now() < deadline,
            "{what}: {} members, {} avatars, {} poses",
            s.members.len(),
            s.avatars,
            s.poses
        );
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
}

#[actix_rt::test]
async fn one_avatar_actor_per_member_as_members_join_resume_and_leave() {
    let host = host_with(|c| c.resume_window = Duration::from_secs(30)).await;
    avatars_match(&host, 0, "an empty zone").await;
    let proxy = Cutter::start(host.addr()).await;
    let a = walker(&host, "ada", 0.0).await;
    let b = walker(&host, "bob", 3.0).await;
    avatars_match(&host, 2, "two joined").await;
    let mut c = actors::join(actors::JoinOptions::new(proxy.url(), "cy"))
        .await
        .expect("join through the proxy");
    let cid = c.id();
    avatars_match(&host, 3, "three joined").await;

    // A dropped connection is held for a resume: its avatar stays, and
    // coming back makes no second one.
    proxy.cut();
    let back = c
        .wait_for(Duration::from_secs(10), |e| {
            matches!(e, actors::ClientEvent::Reconnected { .. })
        })
        .await
        .expect("the client reconnects by itself");
    assert_eq!(
        back,
        actors::ClientEvent::Reconnected {
            id: cid,
            resumed: true
        }
    );
    avatars_match(&host, 3, "one resumed").await;

    let _ = b.leave("bye").await;
    avatars_match(&host, 2, "one left").await;
    let _ = c.leave("bye").await;
    let _ = a.leave("bye").await;
    avatars_match(&host, 0, "all left").await;
    host.shutdown("done").await;
}

/// The options of a member standing at `x` on the X axis.
fn standing(host: &Host, name: &str, x: f32) -> actors::JoinOptions {
    let mut o = opts(host, name);
    o.start = world::Viewpoint::new(glam::Vec3::new(x, 0.0, 0.0), 0.0);
    o
}

#[actix_rt::test]
async fn the_pose_frames_and_the_mixer_place_a_member_by_its_one_drone() {
    let host = host().await;
    let (lo, _tap) = common::spectral::listening(standing(&host, "listener", 0.0));
    let listener = actors::join(lo).await.unwrap();
    let talker = actors::join(common::spectral::talking(
        standing(&host, "talker", 6.0),
        440.0,
    ))
    .await
    .unwrap();
    let tid = talker.id();
    let mut raw = Raw::connect(&host, net::Encoding::Json).await;
    let mut h = hello("viewer", net::Encoding::Json);
    h.watch = true;
    raw.send(&net::ClientMsg::Hello(h)).await;
    // The viewer is shown the talker where its drone stands...
    let deadline = tokio::time::Instant::now() + SOON;
    let root = loop {
        assert!(
            tokio::time::Instant::now() < deadline,
            "no pose frame of the talker"
        );
        if let Recv::Msg(net::ServerMsg::Poses(f)) = raw.recv().await
            && let Some(p) = f.avatars.iter().find(|p| p.id == tid)
        {
            break p.root;
        }
    };
    assert!((root.x - 6.0).abs() < 0.3 && root.z.abs() < 0.3, "{root}");
    // ...and the mixer, reading the same entry, places its voice in the
    // listener's earshot.
    until(&listener, "the talker's voice", |r| {
        r.voice.stats.frames_played > 10
    })
    .await;
    let s = host.stats().await.unwrap();
    assert_eq!(s.members.len(), 3);
    assert_eq!((s.avatars, s.poses), (3, 3), "one avatar and entry each");
    let a = host.audio_stats().await.unwrap();
    assert!(a.bytes_to.get(&listener.id()).copied().unwrap_or(0) > 0);
    host.shutdown("done").await;
}
