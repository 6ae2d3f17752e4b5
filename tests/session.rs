//! Joining, seeing each other, leaving, timing out and being refused: a real
//! host and real clients in one process.

mod common;

use std::time::{Duration, Instant};

use actors::{ClientEvent, JoinError};
use common::*;
use net::{LeaveReason, NameProblem, RejectReason};

#[actix_rt::test]
async fn three_clients_see_each_other_by_name() {
    let host = host().await;
    let a = walker(&host, "ada", 0.0).await;
    let b = walker(&host, "bob", 3.0).await;
    let c = walker(&host, "cy", -3.0).await;
    for (me, others) in [
        (&a, ["bob", "cy"]),
        (&b, ["ada", "cy"]),
        (&c, ["ada", "bob"]),
    ] {
        until(me, "both peers with names and states", |r| {
            let mut names: Vec<_> = r
                .peers
                .iter()
                .filter(|p| p.present && p.updates_received > 0)
                .map(|p| p.name.as_str())
                .collect();
            names.sort_unstable();
            names == others
        })
        .await;
    }
    let ids = [a.id(), b.id(), c.id()];
    assert!(ids[0] != ids[1] && ids[1] != ids[2] && ids[0] != ids[2]);
    assert_eq!(host.stats().await.unwrap().members.len(), 3);
}

#[actix_rt::test]
async fn a_leaver_is_announced_within_a_second() {
    let host = host().await;
    let mut a = client(&host, "ada").await;
    let mut b = client(&host, "bob").await;
    let c = client(&host, "cy").await;
    let cid = c.id();
    let t0 = Instant::now();
    let report = c.leave("bye").await;
    assert_eq!(report.closed.as_deref(), Some("left: bye"));
    for watcher in [&mut a, &mut b] {
        let ev = watcher
            .wait_for(Duration::from_secs(1), is_left(cid))
            .await
            .expect("told within a second");
        assert_eq!(
            ev,
            ClientEvent::MemberLeft {
                id: cid,
                reason: LeaveReason::Left
            }
        );
    }
    assert!(t0.elapsed() < Duration::from_secs(1));
    let peer = a.report().peers.into_iter().find(|p| p.id == cid).unwrap();
    assert!(!peer.present);
    assert_eq!(peer.left, Some(LeaveReason::Left));
}

#[actix_rt::test]
async fn a_late_joiner_gets_everyones_state_in_the_welcome() {
    let host = host().await;
    let a = walker(&host, "ada", 5.0).await;
    let b = client(&host, "bob").await;
    until(&b, "ada's states", |_| updates_from(&b, a.id()) >= 5).await;
    let late = client(&host, "late").await;
    let w = late.welcome();
    assert_eq!(w.members.len(), 2);
    let ada = w.members.iter().find(|m| m.name == "ada").unwrap();
    let bob = w.members.iter().find(|m| m.name == "bob").unwrap();
    assert_eq!(ada.id, a.id());
    // Ada walks a circle of radius 1 starting at x = 5: the snapshot puts
    // her on it, moving.
    let s = ada.state.expect("ada's latest state");
    let centre = glam::Vec3::new(6.0, 0.0, 0.0);
    assert!(
        ((s.pos_world - centre).length() - 1.0).abs() < 0.05,
        "{s:?}"
    );
    assert!((s.velocity_world.length() - 1.0).abs() < 0.1, "{s:?}");
    let s = bob.state.expect("bob's latest state");
    assert!(s.pos_world.length() < 1e-6);
    // And the late joiner then sees their updates flow.
    still_flowing(&late, a.id()).await;
}

#[actix_rt::test]
async fn a_client_that_vanishes_is_removed_after_the_timeout_and_the_resume_window() {
    let host = host().await; // 1 s timeout
    let mut a = client(&host, "ada").await;
    let b = client(&host, "bob").await;
    let bid = b.id();
    let t0 = Instant::now();
    b.vanish();
    let ev = a
        .wait_for(Duration::from_secs(4), is_left(bid))
        .await
        .expect("removed after the timeout");
    let waited = t0.elapsed();
    assert_eq!(
        ev,
        ClientEvent::MemberLeft {
            id: bid,
            reason: LeaveReason::TimedOut
        }
    );
    // Not before the timeout (the connection stayed open) and the half
    // second it is held for a resume, and not long after.
    assert!(waited >= Duration::from_millis(1400), "{waited:?}");
    assert!(waited < Duration::from_millis(3000), "{waited:?}");
    assert_eq!(host.stats().await.unwrap().members.len(), 1);
}

#[actix_rt::test]
async fn wrong_token_is_rejected_with_its_reason() {
    let host = host_with(|c| c.token = Some("open sesame".into())).await;
    let mut o = opts(&host, "ada");
    o.token = Some("guess".into());
    match actors::join(o).await {
        Err(JoinError::Rejected(r)) => {
            assert_eq!(r.reason, RejectReason::BadToken);
            assert!(r.message.contains("wrong token"), "{}", r.message);
        }
        other => panic!("{:?}", other.err()),
    }
    let o = opts(&host, "ada"); // no token at all
    assert!(matches!(actors::join(o).await, Err(JoinError::Rejected(_))));
    let mut o = opts(&host, "ada");
    o.token = Some("open sesame".into());
    actors::join(o).await.expect("the right token gets in");
}

#[actix_rt::test]
async fn wrong_protocol_version_is_rejected_naming_both() {
    let host = host().await;
    let mut o = opts(&host, "ada");
    o.protocol_override = Some(net::PROTOCOL_VERSION + 41);
    match actors::join(o).await {
        Err(JoinError::Rejected(r)) => {
            assert_eq!(
                r.reason,
                RejectReason::ProtocolMismatch {
                    ours: net::PROTOCOL_VERSION,
                    theirs: net::PROTOCOL_VERSION + 41
                }
            );
            let e = JoinError::Rejected(r).to_string();
            assert!(
                e.contains(&format!("version {}", net::PROTOCOL_VERSION + 41)),
                "{e}"
            );
        }
        other => panic!("{:?}", other.err()),
    }
}

#[actix_rt::test]
async fn bad_names_are_rejected_and_the_host_goes_on() {
    let host = host().await;
    let a = walker(&host, "ada", 0.0).await;
    let b = client(&host, "bob").await;
    let long = "x".repeat(65);
    for (name, want) in [
        ("", NameProblem::Empty),
        ("   ", NameProblem::Empty),
        (long.as_str(), NameProblem::TooLong { chars: 65, max: 64 }),
        ("ADA", NameProblem::Taken("ADA".into())),
        ("tab\tname", NameProblem::ControlCharacters),
    ] {
        match actors::join(opts(&host, name)).await {
            Err(JoinError::Rejected(r)) => {
                assert_eq!(r.reason, RejectReason::BadName(want), "{name:?}");
            }
            other => panic!("{name:?}: {:?}", other.err()),
        }
    }
    actors::join(opts(&host, &"y".repeat(64)))
        .await
        .expect("64 characters is fine");
    still_flowing(&b, a.id()).await;
}

#[actix_rt::test]
async fn a_full_zone_says_so() {
    let host = host_with(|c| c.capacity = 2).await;
    let _a = client(&host, "ada").await;
    let _b = client(&host, "bob").await;
    match actors::join(opts(&host, "cy")).await {
        Err(JoinError::Rejected(r)) => {
            assert_eq!(r.reason, RejectReason::ZoneFull { capacity: 2 });
        }
        other => panic!("{:?}", other.err()),
    }
}

#[actix_rt::test]
async fn shutdown_tells_every_client() {
    let host = host().await;
    let mut a = client(&host, "ada").await;
    let mut b = client(&host, "bob").await;
    host.shutdown("maintenance").await;
    for c in [&mut a, &mut b] {
        match c
            .wait_for(SOON, |e| matches!(e, ClientEvent::Closed { .. }))
            .await
        {
            Some(ClientEvent::Closed { reason }) => {
                assert!(reason.contains("maintenance"), "{reason}");
            }
            other => panic!("{other:?}"),
        }
        assert!(c.report().errors.is_empty(), "{:?}", c.report().errors);
    }
}

#[actix_rt::test]
async fn ids_are_not_reused_across_restarts_with_a_data_dir() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().to_path_buf();
    let host1 = host_with(|c| c.data = Some(path.clone())).await;
    let first = client(&host1, "ada").await.id();
    host1.shutdown("restart").await;
    let host2 = host_with(|c| c.data = Some(path.clone())).await;
    let second = client(&host2, "ada").await.id();
    assert!(second > first, "{first} then {second}");
}
