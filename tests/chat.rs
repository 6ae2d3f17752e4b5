//! Chat through a real host: room and private messages in one order for
//! everyone, the room's latest 200 for a late joiner, the limits refused
//! with outcomes, hostile values answered with errors, and messages that
//! survive a SIGKILL of the host once acknowledged.

mod common;

use std::time::Duration;

use actors::{ChatLimits, ClientHandle};
use common::process::{Proc, start_host};
use common::*;
use net::{ClientMsg, Encoding, MeetingAct, MeetingRefusal, MeetingResult, ServerMsg};

async fn say(c: &ClientHandle, text: &str) -> MeetingResult {
    c.acts()
        .meet(MeetingAct::Say { text: text.into() })
        .await
        .expect("an outcome")
}

/// The texts a member has received, in order.
fn texts(c: &ClientHandle) -> Vec<String> {
    c.report()
        .chat_received
        .iter()
        .map(|m| m.text.clone())
        .collect()
}

async fn until_texts(c: &ClientHandle, n: usize) {
    until(c, &format!("{n} chat messages"), |r| {
        r.chat_received.len() >= n
    })
    .await;
}

#[actix_rt::test]
async fn room_and_private_messages_reach_the_right_members_in_one_order() {
    let host = host().await;
    let (a, b, c) = (
        client(&host, "ada").await,
        client(&host, "bob").await,
        client(&host, "cy").await,
    );
    until(&a, "the others", |r| r.peers.len() == 2).await;
    until(&c, "the others", |r| r.peers.len() == 2).await;
    // Three talk at once, each several times; one of them whispers.
    let (ra, rb, rc) = tokio::join!(
        async {
            for i in 0..3 {
                assert!(matches!(
                    say(&a, &format!("ada {i}")).await,
                    MeetingResult::Done { chat: Some(_) }
                ));
            }
        },
        async {
            for i in 0..3 {
                say(&b, &format!("bob {i}")).await;
            }
        },
        async {
            let to = c.acts().member("ada").unwrap();
            let r = c
                .acts()
                .meet(MeetingAct::Tell {
                    to,
                    text: "psst, ada".into(),
                })
                .await;
            say(&c, "<img src=x onerror=alert(1)> & ü").await;
            r
        }
    );
    let _ = (ra, rb);
    assert!(matches!(rc, Some(MeetingResult::Done { chat: Some(_) })));
    // Room: 7 each; ada and cy also the private one.
    until_texts(&a, 8).await;
    until_texts(&b, 7).await;
    until_texts(&c, 8).await;
    tokio::time::sleep(Duration::from_millis(200)).await;
    let room = |h: &ClientHandle| -> Vec<(u64, String)> {
        h.report()
            .chat_received
            .iter()
            .filter(|m| m.to.is_none())
            .map(|m| (m.seq, m.text.clone()))
            .collect()
    };
    let order = room(&a);
    assert_eq!(order.len(), 7);
    assert_eq!(room(&b), order, "bob saw another order");
    assert_eq!(room(&c), order, "cy saw another order");
    assert!(order.windows(2).all(|w| w[0].0 < w[1].0), "{order:?}");
    // Each sender's own messages in the order sent.
    let adas: Vec<&str> = order
        .iter()
        .map(|(_, t)| t.as_str())
        .filter(|t| t.starts_with("ada"))
        .collect();
    assert_eq!(adas, ["ada 0", "ada 1", "ada 2"]);
    // The text came as sent, markup and all.
    assert!(texts(&b).contains(&"<img src=x onerror=alert(1)> & ü".to_string()));
    // The private message reached exactly its two members.
    let private = |h: &ClientHandle| {
        h.report()
            .chat_received
            .iter()
            .filter(|m| m.to.is_some())
            .count()
    };
    assert_eq!((private(&a), private(&b), private(&c)), (1, 0, 1));
    // The reports list what each sent, with the host's numbers.
    let sent = c.report().chat_sent;
    assert_eq!(sent.len(), 2);
    assert!(
        sent.iter().all(|s| s.result == "done" && s.seq.is_some()),
        "{sent:?}"
    );
    assert_eq!(sent[0].to, Some(a.id()));

    // A late joiner gets the room's messages in order, not the private one.
    let d = client(&host, "dan").await;
    until_texts(&d, 7).await;
    tokio::time::sleep(Duration::from_millis(100)).await;
    assert_eq!(room(&d), order);
    assert_eq!(private(&d), 0);
    for h in [a, b, c, d] {
        h.leave("done").await;
    }
}

#[actix_rt::test]
async fn a_late_joiner_gets_the_latest_200_room_messages_in_order() {
    let host = host_with(|c| {
        c.meeting.chat_limits = ChatLimits {
            burst: 1000.0,
            per_s: 1000.0,
        }
    })
    .await;
    let a = client(&host, "ada").await;
    for i in 0..230 {
        assert!(matches!(
            say(&a, &format!("m{i}")).await,
            MeetingResult::Done { .. }
        ));
    }
    let late = client(&host, "late").await;
    until_texts(&late, 200).await;
    tokio::time::sleep(Duration::from_millis(200)).await;
    let want: Vec<String> = (30..230).map(|i| format!("m{i}")).collect();
    assert_eq!(texts(&late), want);
}

#[actix_rt::test]
async fn too_long_and_too_fast_are_refused_with_outcomes_and_hostile_values_with_errors() {
    let host = host().await;
    let a = client(&host, "ada").await;
    let b = client(&host, "bob").await;
    // 2,000 bytes is the limit; 2,001 are refused, and so is an empty one.
    assert!(matches!(
        say(&a, &"é".repeat(1000)).await,
        MeetingResult::Done { .. }
    ));
    let r = say(&a, &"x".repeat(2001)).await;
    let MeetingResult::Refused { reason, message } = r else {
        panic!("{r:?}")
    };
    assert!(
        matches!(
            reason,
            MeetingRefusal::TooLong {
                bytes: 2001,
                max: 2000
            }
        ),
        "{message}"
    );
    assert!(matches!(
        say(&a, "  ").await,
        MeetingResult::Refused {
            reason: MeetingRefusal::Empty,
            ..
        }
    ));
    // Over the rate: refused with when to send again, and another member
    // is not held up.
    let mut refused = None;
    for i in 0..20 {
        if let MeetingResult::Refused { reason, message } = say(&a, &format!("flood {i}")).await {
            refused = Some((i, reason, message));
            break;
        }
    }
    let (i, reason, message) = refused.expect("a flood is refused");
    assert!(i >= 6, "refused after {i}");
    assert!(
        matches!(reason, MeetingRefusal::RateLimited { retry_after_ms, .. } if retry_after_ms > 0),
        "{message}"
    );
    assert!(matches!(
        say(&b, "me too").await,
        MeetingResult::Done { .. }
    ));
    // A private message to nobody here.
    let r = a
        .acts()
        .meet(MeetingAct::Tell {
            to: 999,
            text: "hi".into(),
        })
        .await
        .unwrap();
    assert!(
        matches!(
            r,
            MeetingResult::Refused {
                reason: MeetingRefusal::UnknownMember { id: 999 },
                ..
            }
        ),
        "{r:?}"
    );

    // Hostile values on a raw socket: errors, and the host serves on.
    let mut raw = Raw::joined(&host, Encoding::Json, "raw").await;
    for (json, code) in [
        (
            r#"{"meeting":{"seq":1,"act":{"volume":{"who":1,"percent":1e9}}}}"#,
            net::ErrorCode::BadValue,
        ),
        (
            r#"{"meeting":{"seq":2,"act":{"volume":{"who":1,"percent":NaN}}}}"#,
            net::ErrorCode::Malformed,
        ),
        (
            r#"{"meeting":{"seq":3,"act":{"say":{"text":7}}}}"#,
            net::ErrorCode::Malformed,
        ),
    ] {
        raw.text(json).await;
        let (got, message) = raw.error().await;
        assert_eq!(got, code, "{json}: {message}");
    }
    // A non-moderator's mute of itself, of another, and an unknown
    // member: refused.
    let me = host
        .stats()
        .await
        .unwrap()
        .members
        .iter()
        .find(|m| m.name == "raw")
        .unwrap()
        .id;
    for act in [
        MeetingAct::Mute { who: me },
        MeetingAct::Mute { who: a.id() },
        MeetingAct::Ignore { who: 4242 },
    ] {
        raw.send(&ClientMsg::Meeting(net::MeetingMsg { seq: 9, act }))
            .await;
        loop {
            match raw.recv_skipping_pings().await {
                Recv::Msg(ServerMsg::MeetingOutcome(o)) => {
                    assert!(matches!(o.result, MeetingResult::Refused { .. }), "{o:?}");
                    break;
                }
                Recv::Msg(_) => {}
                Recv::Closed(r) => panic!("closed: {r:?}"),
            }
        }
    }
    raw.still_served().await;
    still_flowing(&a, b.id()).await;
}

fn read_json(path: &std::path::Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

#[test]
fn acknowledged_messages_survive_sigkill_of_the_host() {
    let data = tempfile::tempdir().unwrap();
    let data_arg = data.path().to_str().unwrap().to_string();
    let dir = tempfile::tempdir().unwrap();
    let script = dir.path().join("talk.txt");
    std::fs::write(&script, "0.2 say before the crash\n0.3 say  and  again\n").unwrap();
    let r1 = dir.path().join("first.json");
    let (mut host, url) = start_host(&["--data", &data_arg]);
    let p = Proc::spawn(&[
        "join",
        &url,
        "--name",
        "ada",
        "--script",
        script.to_str().unwrap(),
        "--duration",
        "1",
        "--report",
        r1.to_str().unwrap(),
    ]);
    let (status, err) = p.wait(20);
    assert!(status.success(), "{err}");
    let first = read_json(&r1);
    let sent = first["chat_sent"].as_array().unwrap();
    assert_eq!(sent.len(), 2, "{first}");
    assert!(sent.iter().all(|s| s["result"] == "done"), "{first}");
    assert_eq!(sent[1]["text"], "and  again");

    host.child.kill().unwrap();
    host.child.wait().unwrap();

    let r2 = dir.path().join("second.json");
    let (_host2, url2) = start_host(&["--data", &data_arg]);
    let p = Proc::spawn(&[
        "join",
        &url2,
        "--name",
        "bob",
        "--duration",
        "0.5",
        "--report",
        r2.to_str().unwrap(),
    ]);
    let out = p.line_with("chat ada", 20);
    assert!(out.contains("before the crash"), "{out}");
    let (status, err) = p.wait(20);
    assert!(status.success(), "{err}");
    let second = read_json(&r2);
    let got: Vec<&str> = second["chat_received"]
        .as_array()
        .unwrap()
        .iter()
        .map(|m| m["text"].as_str().unwrap())
        .collect();
    assert_eq!(got, ["before the crash", "and  again"], "{second}");
}

#[test]
fn a_moderator_ends_the_meeting_for_everyone_and_the_host_exits_cleanly() {
    let dir = tempfile::tempdir().unwrap();
    let script = dir.path().join("end.txt");
    std::fs::write(&script, "0.3 say closing now\n0.8 end\n").unwrap();
    let (host, url) = start_host(&["--moderator-token", "sesame"]);
    let bob = Proc::spawn(&["join", &url, "--name", "bob", "--duration", "20"]);
    bob.line_with("other(s) here", 20);
    let report = dir.path().join("mod.json");
    let m = Proc::spawn(&[
        "join",
        &url,
        "--name",
        "mod",
        "--moderator-token",
        "sesame",
        "--script",
        script.to_str().unwrap(),
        "--duration",
        "20",
        "--report",
        report.to_str().unwrap(),
    ]);
    let line = bob.line_with("connection ended", 20);
    assert!(
        line.contains("the meeting has ended") && line.contains("mod ended"),
        "{line}"
    );
    let (status, err) = host.wait(20);
    assert!(status.success(), "{err}");
    let (status, err) = m.wait(20);
    assert!(status.success(), "{err}");
    let r = read_json(&report);
    assert_eq!(r["meeting_acts"][0]["result"], "done", "{r}");
    assert_eq!(r["meeting"]["moderators"][0], r["id"], "{r}");
    let (status, err) = bob.wait(20);
    assert!(status.success(), "{err}");
}
