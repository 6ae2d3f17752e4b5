//! A single host (no cluster) restarted on SIGTERM (docs/deploy.md,
//! "Upgrading"): its members are told it is restarting (close code
//! `RESTARTING`), kept in the store, and resume on the host started again
//! on the same `--data` — same id, seat and avatar, the meeting's hands
//! and each listener's own mix, nobody told anyone left; a member that
//! does not come back is gone once the resume window is over.

mod common;

use std::time::{Duration, Instant};

use actors::{ClientEvent, ClientHandle, JoinOptions};
use common::process::Proc;
use glam::Vec3;
use world::Viewpoint;
use world::objects::Intent;

/// The hosts' resume window, seconds.
const WINDOW_S: f64 = 6.0;

/// A free port on the loopback (the restarted host takes it again, so its
/// members' clients find it where it was).
fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

/// A host on `port` keeping its store in `data`.
fn host(port: u16, data: &std::path::Path) -> (Proc, String) {
    let bind = format!("127.0.0.1:{port}");
    let window = WINDOW_S.to_string();
    let h = Proc::spawn(&[
        "host",
        "--bind",
        &bind,
        "--data",
        data.to_str().unwrap(),
        "--resume-window",
        &window,
    ]);
    h.line_with("listening on", 20);
    (h, format!("ws://{bind}/ws"))
}

fn sigterm(p: &Proc) {
    assert!(
        std::process::Command::new("kill")
            .args(["-TERM", &p.child.id().to_string()])
            .status()
            .unwrap()
            .success()
    );
}

async fn seated(url: &str, name: &str, chair: &str, avatar: Option<Vec<u8>>) -> ClientHandle {
    let mut o = JoinOptions::new(url.to_string(), name);
    o.avatar = avatar;
    common::seated(o, chair).await
}

/// What a newcomer to `url` is told member `id` wears (it says goodbye
/// at once).
async fn worn(url: &str, id: u64) -> Option<String> {
    let zed = actors::join(JoinOptions::new(url.to_string(), "zed"))
        .await
        .unwrap();
    let hash = zed
        .welcome()
        .members
        .iter()
        .find(|m| m.id == id)
        .map(|m| m.avatar.clone())
        .expect("the member is listed");
    zed.leave("seen").await;
    hash
}

/// Every event `c` has had until now.
async fn drain(c: &mut ClientHandle) -> Vec<ClientEvent> {
    let mut got = Vec::new();
    while let Some(e) = c.next_event(Duration::from_millis(20)).await {
        got.push(e);
    }
    got
}

#[actix_rt::test]
async fn a_single_hosts_members_resume_on_it_after_a_restart_and_nobody_is_told_they_left() {
    let data = tempfile::tempdir().unwrap();
    let port = free_port();
    let (h, url) = host(port, data.path());
    let file = world::testdata::require("hanim_x3d/BoxMan.x3d").map(|p| std::fs::read(p).unwrap());
    let file_given = file.is_some();
    let mut ada = seated(&url, "ada", "chair1", None).await;
    let mut bob = seated(&url, "bob", "chair2", file).await;
    let (ada_id, bob_id) = (ada.id(), bob.id());
    let bob_avatar = worn(&url, bob_id).await;
    assert_eq!(
        bob_avatar.is_some(),
        file_given,
        "bob's avatar as the host took it"
    );
    // The meeting goes with them: bob's raised hand, and bob at 50 % in
    // ada's own mix.
    let up = bob.acts().meet(net::MeetingAct::Hand { up: true }).await;
    assert!(
        matches!(up, Some(net::MeetingResult::Done { .. })),
        "{up:?}"
    );
    let half = ada
        .acts()
        .meet(net::MeetingAct::Volume {
            who: bob_id,
            percent: 50.0,
        })
        .await;
    assert!(
        matches!(half, Some(net::MeetingResult::Done { .. })),
        "{half:?}"
    );
    drain(&mut ada).await;
    drain(&mut bob).await;

    sigterm(&h);
    let stopped = Instant::now();
    h.line_with("stopped (2 members kept for their resume)", 20);
    let (status, err) = h.wait(20);
    assert!(
        status.success(),
        "the host exits 0 on SIGTERM: {status:?}\n{err}"
    );
    // Started again on the same --data and port, as a service manager does.
    tokio::time::sleep(Duration::from_millis(500)).await;
    let (_h2, url2) = host(port, data.path());
    assert_eq!(url2, url);
    for (c, id, name) in [(&mut ada, ada_id, "ada"), (&mut bob, bob_id, "bob")] {
        let back = c
            .wait_for(Duration::from_secs_f64(WINDOW_S), |e| {
                matches!(e, ClientEvent::Reconnected { .. })
            })
            .await
            .unwrap_or_else(|| panic!("{name} did not come back"));
        assert_eq!(
            back,
            ClientEvent::Reconnected { id, resumed: true },
            "{name} back as the same member"
        );
    }
    println!(
        "both back {:.2} s after the SIGTERM",
        stopped.elapsed().as_secs_f64()
    );
    let deadline = Instant::now() + Duration::from_secs(5);
    loop {
        let r = ada.report();
        if r.meeting.hands == [bob_id] && r.mix.volumes == [(bob_id, 50.0)] {
            break;
        }
        assert!(
            Instant::now() < deadline,
            "ada's meeting after the restart: {:?}, her mix {:?}",
            r.meeting,
            r.mix
        );
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    // Seats and the avatar kept, as a newcomer and each other see them.
    let cy = actors::join(JoinOptions::new(url.clone(), "cy"))
        .await
        .unwrap();
    let room = cy.acts().room();
    assert_eq!(room.seat_of(ada_id), Some("chair1"));
    assert_eq!(room.seat_of(bob_id), Some("chair2"));
    assert_eq!(
        worn(&url, bob_id).await,
        bob_avatar,
        "bob wears the same avatar"
    );
    tokio::time::sleep(Duration::from_secs_f64(WINDOW_S + 0.5)).await;
    // Past the window nobody has been told anyone left, and both are
    // members still.
    for (c, name) in [(&mut ada, "ada"), (&mut bob, "bob")] {
        let events = drain(c).await;
        assert!(
            !events.iter().any(|e| matches!(e, ClientEvent::MemberLeft { id, .. } if *id == ada_id || *id == bob_id)),
            "{name} was told ada or bob left: {events:?}"
        );
    }
    assert!(cy.acts().member("ada").is_some() && cy.acts().member("bob").is_some());
}

#[actix_rt::test]
async fn a_member_that_does_not_come_back_after_a_restart_is_gone_once_the_window_is_over() {
    let data = tempfile::tempdir().unwrap();
    let port = free_port();
    let (h, url) = host(port, data.path());
    // Eve does not reconnect when the host goes.
    let mut o = JoinOptions::new(url.clone(), "eve");
    o.reconnect = false;
    let room = world::scene::conference_room();
    o.start = Viewpoint::new(room.chairs["chair3"].position + Vec3::Z * 0.6, 0.0);
    let mut eve = actors::join(o).await.unwrap();
    let eve_id = eve.id();
    let sat = eve
        .acts()
        .act(Intent::Sit {
            chair: Some("chair3".into()),
        })
        .await;
    assert!(matches!(sat, Some(net::Outcome::Applied { .. })), "{sat:?}");
    sigterm(&h);
    let stopped = Instant::now();
    let (status, _) = h.wait(20);
    assert!(status.success());
    let _ = drain(&mut eve).await;
    let (_h2, _) = host(port, data.path());
    // Eve does not come back: a newcomer sees her held, seated, ...
    let mut fay = actors::join(JoinOptions::new(url.clone(), "fay"))
        .await
        .unwrap();
    assert!(
        fay.acts().member("eve").is_some(),
        "eve held for her resume"
    );
    assert_eq!(fay.acts().room().seat_of(eve_id), Some("chair3"));
    // ... and told she left once the window since the stop is over, her
    // seat freed.
    let left = fay
        .wait_for(
            Duration::from_secs_f64(WINDOW_S + 2.0),
            common::is_left(eve_id),
        )
        .await;
    let after = stopped.elapsed().as_secs_f64();
    assert!(
        matches!(
            left,
            Some(ClientEvent::MemberLeft {
                reason: net::LeaveReason::TimedOut,
                ..
            })
        ),
        "{left:?}"
    );
    assert!(
        (WINDOW_S - 0.5..WINDOW_S + 2.0).contains(&after),
        "gone {after:.2} s after the stop, with a window of {WINDOW_S} s"
    );
    let c = fay.acts();
    let deadline = Instant::now() + Duration::from_secs(3);
    while c.room().seat_of(eve_id).is_some() {
        assert!(Instant::now() < deadline, "eve's seat was not freed");
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    let e = actors::join(JoinOptions::new(url.clone(), "eve")).await;
    assert!(e.is_ok(), "her name is free again: {:?}", e.err());
}

#[actix_rt::test]
async fn a_page_and_a_native_join_come_back_to_a_restarted_single_host_as_themselves() {
    let _alone = common::cdp::ONE_BROWSER.lock().await;
    let Some(chrome) = common::cdp::chromium() else {
        return;
    };
    let data = tempfile::tempdir().unwrap();
    let port = free_port();
    let (h, url) = host(port, data.path());
    let ada = Proc::spawn(&["join", &url, "--name", "Ada", "--duration", "60"]);
    let joined = ada.line_with("joined ", 20);
    let ada_id = joined
        .split("(avatar ")
        .nth(1)
        .and_then(|r| r.split(')').next())
        .expect("join prints its avatar id")
        .to_string();
    let page_url = url.replace("ws://", "http://").replace("/ws", "/?name=Pat");
    let mut page = common::cdp::Chrome::open(chrome, &page_url).await;
    page.wait_for("window.livingspace.joined", "the page to join", 20)
        .await;
    let me = page.eval("window.livingspace.me()").await;
    assert!(me.as_u64().is_some(), "{me}");

    sigterm(&h);
    h.line_with("stopped (2 members kept for their resume)", 20);
    let (status, _) = h.wait(20);
    assert!(status.success());
    let (_h2, _) = host(port, data.path());
    let back = ada.line_with("reconnected", 20);
    assert_eq!(
        back,
        format!("reconnected as avatar {ada_id}"),
        "join comes back as itself"
    );
    page.wait_for(
        "window.livingspace.reconnects >= 1 && window.livingspace.joined",
        "the page back",
        20,
    )
    .await;
    assert_eq!(page.eval("window.livingspace.resumed").await, true);
    assert_eq!(
        page.eval("window.livingspace.me()").await,
        me,
        "the page comes back as itself"
    );
    assert_eq!(
        page.eval("document.getElementById('status').textContent")
            .await,
        "back as Pat"
    );
}
