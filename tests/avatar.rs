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
