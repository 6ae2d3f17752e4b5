//! The meeting across a cluster over a real nats-server (docs/cluster.md,
//! "The meeting in the zone's log"): chat sent at once on two hosts is
//! seen in one order by every member of both, a member moved to another
//! host sees no message twice, a host started after hands went up and the
//! room was locked knows the queue and the lock (from the log's snapshot),
//! and a moderator's `end` on one host ends the meeting on every host.

mod common;

use std::time::{Duration, Instant};

use actors::{ClientHandle, JoinOptions};
use common::nats::nats_server;
use common::process::{Proc, start_host};

/// A host of the cluster at `nats` named `id`, snapshotting the zone's log
/// every 4 entries (so that a later host starts from a snapshot), with a
/// moderator token and `extra` flags.
fn host(nats: &str, id: &str, extra: &[&str]) -> (Proc, String) {
    let mut args = vec![
        "--cluster",
        nats,
        "--host-id",
        id,
        "--cluster-timeout",
        "2",
        "--heartbeat",
        "0.2",
        "--snapshot-every",
        "4",
        "--moderator-token",
        "sesame",
    ];
    args.extend_from_slice(extra);
    start_host(&args)
}

async fn until(what: &str, secs: u64, pred: impl Fn() -> bool) {
    let deadline = Instant::now() + Duration::from_secs(secs);
    while !pred() {
        assert!(Instant::now() < deadline, "timed out waiting for {what}");
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
}

async fn moderator(url: &str, name: &str) -> ClientHandle {
    let mut o = JoinOptions::new(url.to_string(), name);
    o.moderator_token = Some("sesame".into());
    actors::join(o).await.expect("the moderator joins")
}

fn done(r: &Option<net::MeetingResult>) -> bool {
    matches!(r, Some(net::MeetingResult::Done { .. }))
}

/// The room's messages a member has seen, in the order it saw them:
/// (number, text).
fn room_chat(c: &ClientHandle) -> Vec<(u64, String)> {
    c.report()
        .chat_received
        .iter()
        .filter(|m| m.to.is_none())
        .map(|m| (m.seq, m.text.clone()))
        .collect()
}

async fn say(c: &ClientHandle, text: String) {
    let r = c.acts().meet(net::MeetingAct::Say { text }).await;
    assert!(done(&r), "{r:?}");
}

#[actix_rt::test]
async fn chat_sent_at_once_on_two_hosts_is_seen_in_one_order_and_a_moved_member_sees_none_twice() {
    let Some(nats) = nats_server() else { return };
    let (_h1, u1) = host(&nats.url, "h1", &[]);
    let (_h2, u2) = host(&nats.url, "h2", &[]);
    let (h3, u3) = host(&nats.url, "h3", &[]);
    let ada = actors::join(JoinOptions::new(u1.clone(), "ada"))
        .await
        .unwrap();
    let dee = actors::join(JoinOptions::new(u1.clone(), "dee"))
        .await
        .unwrap();
    let bob = actors::join(JoinOptions::new(u2.clone(), "bob"))
        .await
        .unwrap();
    let cy = actors::join(JoinOptions::new(u2.clone(), "cy"))
        .await
        .unwrap();
    // Eve, on h3, moves to h2 when h3 drains.
    let mut eo = JoinOptions::new(u3.clone(), "eve");
    eo.fallback = vec![u2.clone()];
    let eve = actors::join(eo).await.unwrap();
    until("everyone to know everyone", 10, || {
        ["ada", "bob", "cy", "dee", "eve"]
            .iter()
            .all(|n| ada.acts().member(n).is_some() && bob.acts().member(n).is_some())
    })
    .await;
    // Ada on h1 and Bob on h2 write 8 messages each, at the same time.
    let a = async {
        for i in 0..8 {
            say(&ada, format!("ada {i}")).await;
        }
    };
    let b = async {
        for i in 0..8 {
            say(&bob, format!("bob {i}")).await;
        }
    };
    tokio::join!(a, b);
    let all = [&ada, &bob, &cy, &dee, &eve];
    until("every member to see the 16 messages", 10, || {
        all.iter().all(|c| room_chat(c).len() == 16)
    })
    .await;
    let order = room_chat(&ada);
    for (c, name) in all.iter().zip(["ada", "bob", "cy", "dee", "eve"]) {
        assert_eq!(room_chat(c), order, "{name} sees another order than ada");
    }
    let mut numbers: Vec<u64> = order.iter().map(|(n, _)| *n).collect();
    assert!(
        numbers.is_sorted(),
        "numbered in the log's order: {numbers:?}"
    );
    numbers.dedup();
    assert_eq!(numbers.len(), 16, "one number each: {order:?}");
    let interleaved = order
        .windows(2)
        .filter(|w| w[0].1[..3] != w[1].1[..3])
        .count();
    println!("one order on two hosts for 5 members: {interleaved} switches between the writers");

    // A private message is for its two members alone, on whichever host
    // (once ada's chat allowance has one again).
    tokio::time::sleep(Duration::from_millis(600)).await;
    let bob_id = bob.id();
    let r = ada
        .acts()
        .meet(net::MeetingAct::Tell {
            to: bob_id,
            text: "just for bob".into(),
        })
        .await;
    assert!(done(&r), "{r:?}");
    until("bob to get ada's private message", 10, || {
        bob.report()
            .chat_received
            .iter()
            .any(|m| m.text == "just for bob")
    })
    .await;

    // h3 drains: eve resumes on h2, which greets her with the kept chat
    // again; every message is hers once.
    let eve_id = eve.id();
    assert!(
        std::process::Command::new("kill")
            .args(["-TERM", &h3.child.id().to_string()])
            .status()
            .unwrap()
            .success()
    );
    until("eve back on h2", 10, || eve.report().reconnects >= 1).await;
    assert_eq!(eve.id(), eve_id, "the same member");
    say(&cy, "after the move".into()).await;
    until("eve to see cy's message", 10, || {
        room_chat(&eve).iter().any(|(_, t)| t == "after the move")
    })
    .await;
    tokio::time::sleep(Duration::from_millis(300)).await;
    let seen = eve.report().chat_received;
    for (_, text) in &order {
        let times = seen.iter().filter(|m| &m.text == text).count();
        assert_eq!(
            times, 1,
            "eve saw '{text}' {times} times after resuming on h2"
        );
    }
    assert!(
        !seen.iter().any(|m| m.text == "just for bob"),
        "eve got a private message for bob"
    );
    assert!(
        !cy.report()
            .chat_received
            .iter()
            .any(|m| m.text == "just for bob"),
        "cy got a private message for bob"
    );
    // A newcomer on h1 gets the room's history in the same order.
    let late = actors::join(JoinOptions::new(u1.clone(), "fay"))
        .await
        .unwrap();
    until("fay to get the history", 10, || {
        room_chat(&late).len() == 17
    })
    .await;
    assert_eq!(
        room_chat(&late)[..16],
        order[..],
        "the late joiner's history"
    );
}

/// A moderator and cy on `u1`, bob on `u2`, and bob's then cy's hands up,
/// as the moderator sees them: (the moderator, bob, cy, the queue).
async fn hands_up_on_two_hosts(
    u1: &str,
    u2: &str,
) -> (
    ClientHandle,
    ClientHandle,
    ClientHandle,
    Vec<world::AvatarId>,
) {
    let m = moderator(u1, "mod").await;
    let bob = actors::join(JoinOptions::new(u2.to_string(), "bob"))
        .await
        .unwrap();
    let cy = actors::join(JoinOptions::new(u1.to_string(), "cy"))
        .await
        .unwrap();
    until("bob to see the moderator", 10, || {
        bob.report().meeting.moderators == [m.id()]
    })
    .await;
    for c in [&bob, &cy] {
        let r = c.acts().meet(net::MeetingAct::Hand { up: true }).await;
        assert!(done(&r), "{r:?}");
    }
    let queue = vec![bob.id(), cy.id()];
    until("mod to see the queue", 10, || {
        m.report().meeting.hands == queue
    })
    .await;
    (m, bob, cy, queue)
}

#[actix_rt::test]
async fn a_host_started_after_hands_went_up_and_the_room_was_locked_knows_the_queue_and_the_lock() {
    let Some(nats) = nats_server() else { return };
    let (_h1, u1) = host(&nats.url, "h1", &[]);
    let (_h2, u2) = host(&nats.url, "h2", &[]);
    let (m, bob, cy, queue) = hands_up_on_two_hosts(&u1, &u2).await;
    // Bob on h2 turns his microphone off: the moderator on h1 sees it.
    let r = bob
        .acts()
        .meet(net::MeetingAct::SelfMute { muted: true })
        .await;
    assert!(done(&r), "{r:?}");
    until("mod to see bob's microphone off", 10, || {
        m.report().meeting.self_muted == [bob.id()]
    })
    .await;
    // A few messages, so that the log is snapshotted and trimmed past the
    // hands' entries (every 4 entries here).
    for i in 0..6 {
        say(&m, format!("before the lock {i}")).await;
    }
    let r = m.acts().meet(net::MeetingAct::Lock).await;
    assert!(done(&r), "{r:?}");
    for i in 0..4 {
        say(&bob, format!("after the lock {i}")).await;
    }
    until("bob to see the lock", 10, || bob.report().meeting.locked).await;

    // h3 starts now: it learns the meeting from the log's snapshot.
    let (_h3, u3) = host(&nats.url, "h3", &[]);
    let e = actors::join(JoinOptions::new(u3.clone(), "dan"))
        .await
        .err()
        .expect("h3 refuses a newcomer to the locked room");
    assert!(e.to_string().contains("locked"), "{e}");
    // Unlocking on h1 reaches h3 through the log; the queue h3 shows then
    // is the one it learnt at start.
    let r = m.acts().meet(net::MeetingAct::Unlock).await;
    assert!(done(&r), "{r:?}");
    let mut dan = None;
    let deadline = Instant::now() + Duration::from_secs(10);
    while dan.is_none() {
        assert!(
            Instant::now() < deadline,
            "h3 never took dan in after the unlock"
        );
        dan = actors::join(JoinOptions::new(u3.clone(), "dan")).await.ok();
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
    let dan = dan.unwrap();
    until("dan to get h3's meeting", 10, || {
        let s = dan.report().meeting;
        s.hands == queue && s.moderators == [m.id()] && !s.locked && s.self_muted == [bob.id()]
    })
    .await;
    // The history on h3 is everyone's, in the log's order.
    let kept = room_chat(&m);
    until("dan to get the history", 10, || room_chat(&dan) == kept).await;
    // And the moderator's next, on h1, gives bob the floor on h3 too.
    let r = m.acts().meet(net::MeetingAct::Next).await;
    assert!(done(&r), "{r:?}");
    until("dan to see bob given the floor", 10, || {
        let s = dan.report().meeting;
        s.floor == Some(bob.id()) && s.hands == [cy.id()]
    })
    .await;
    // Every moderation act is in h3's /stats, learnt from the log.
    let (_, body) = common::process::http("GET", &u3, "/stats", None);
    let stats: serde_json::Value = serde_json::from_slice(&body).unwrap();
    let acts: Vec<&str> = stats["moderation"]
        .as_array()
        .unwrap()
        .iter()
        .map(|a| a["act"].as_str().unwrap())
        .collect();
    assert!(acts.ends_with(&["unlock", "next"]), "{acts:?}");
}

#[actix_rt::test]
async fn a_moderators_end_on_one_host_ends_the_meeting_on_every_host() {
    let Some(nats) = nats_server() else { return };
    let (_h1, u1) = host(&nats.url, "h1", &[]);
    let (h2, u2) = host(&nats.url, "h2", &[]);
    let m = moderator(&u1, "mod").await;
    let mut bo = JoinOptions::new(u2.clone(), "bob");
    bo.reconnect = false;
    let mut bob = actors::join(bo).await.unwrap();
    until("bob to see the moderator", 10, || {
        bob.report().meeting.moderators == [m.id()]
    })
    .await;
    let r = m.acts().meet(net::MeetingAct::End).await;
    assert!(done(&r), "the moderator's outcome: {r:?}");
    let ev = bob
        .wait_for(Duration::from_secs(10), |e| {
            matches!(e, actors::ClientEvent::Closed { .. })
        })
        .await;
    let Some(actors::ClientEvent::Closed { reason }) = ev else {
        panic!("bob on h2 not closed: {ev:?}")
    };
    assert!(reason.contains("the meeting has ended"), "{reason}");
    assert!(reason.contains("mod ended the meeting"), "{reason}");
    let (status, err) = h2.wait(20);
    assert!(status.success(), "h2 exits cleanly: {status:?}\n{err}");
}

#[actix_rt::test]
async fn a_leavers_hand_comes_down_at_one_turn_on_every_host_so_next_gives_the_same_floor() {
    let Some(nats) = nats_server() else { return };
    let (_h1, u1) = host(&nats.url, "h1", &[]);
    let (_h2, u2) = host(&nats.url, "h2", &[]);
    let (m, bob, cy, queue) = hands_up_on_two_hosts(&u1, &u2).await;
    let dan = actors::join(JoinOptions::new(u2.clone(), "dan"))
        .await
        .unwrap();
    until("dan to see the queue", 10, || {
        dan.report().meeting.hands == queue
    })
    .await;
    // Bob (first in the queue, on h2) leaves, and the moderator on h1 says
    // "next" at once: whichever comes first in the log, both hosts agree.
    let cy_id = cy.id();
    let acts = m.acts();
    let (left, next) = tokio::join!(bob.leave("bye"), acts.meet(net::MeetingAct::Next));
    drop(left);
    let r = next;
    assert!(done(&r), "{r:?}");
    for c in [&m, &dan, &cy] {
        until("the queue to settle without bob", 10, || {
            let s = c.report().meeting;
            !s.hands.contains(&queue[0]) && s.floor != Some(queue[0])
        })
        .await;
    }
    tokio::time::sleep(Duration::from_millis(300)).await;
    let seen: Vec<_> = [&m, &dan, &cy]
        .iter()
        .map(|c| {
            let s = c.report().meeting;
            (s.hands, s.floor)
        })
        .collect();
    assert!(
        seen.iter().all(|s| *s == seen[0]),
        "every host shows one queue and floor: {seen:?}"
    );
    assert!(
        seen[0] == (vec![], Some(cy_id)) || seen[0] == (vec![cy_id], None),
        "{seen:?}"
    );
}
