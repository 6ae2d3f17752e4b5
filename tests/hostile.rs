//! Every byte from the network is hostile: each bad input gets an error that
//! says what was wrong, the offending session goes on (or, when it keeps at
//! it, is closed), and everyone else is served undisturbed.

mod common;

use std::time::Duration;

use actors::{ClientHandle, Host};
use common::*;
use net::codec::FRAME_CONTROL;
use net::{ClientMsg, Encoding, ErrorCode, LeaveReason, OwnedFrame, ServerMsg};
use world::AvatarState;

/// A host with a walker and an observer watching it.
async fn room() -> (Host, ClientHandle, ClientHandle) {
    room_with(|_| {}).await
}

async fn room_with(f: impl FnOnce(&mut actors::HostConfig)) -> (Host, ClientHandle, ClientHandle) {
    let host = host_with(f).await;
    let walker = walker(&host, "walker", 0.0).await;
    let observer = client(&host, "observer").await;
    until(&observer, "the walker's states", |_| {
        updates_from(&observer, walker.id()) > 0
    })
    .await;
    (host, walker, observer)
}

async fn expect_error(raw: &mut Raw, code: ErrorCode, says: &str) {
    let (got, message) = raw.error().await;
    assert_eq!(got, code, "{message}");
    assert!(message.contains(says), "'{message}' should say '{says}'");
}

#[actix_rt::test]
async fn malformed_frames_get_an_error_and_the_session_goes_on() {
    let (host, w, obs) = room().await;
    let mut bin = Raw::joined(&host, Encoding::Binary, "bin").await;
    bin.binary(&[FRAME_CONTROL, 1, 0xff, 0xff, 0xff]).await;
    expect_error(&mut bin, ErrorCode::Malformed, "malformed").await;
    bin.binary(&[]).await;
    expect_error(&mut bin, ErrorCode::Malformed, "empty frame").await;
    bin.still_served().await;

    let mut json = Raw::joined(&host, Encoding::Json, "json").await;
    json.text("{\"state\": {\"time_us\": ").await;
    expect_error(&mut json, ErrorCode::Malformed, "not JSON").await;
    json.text("[1, 2, 3]").await;
    expect_error(
        &mut json,
        ErrorCode::Malformed,
        "one key naming the message kind",
    )
    .await;
    json.text(r#"{"ping": {"nonce": "seven"}}"#).await;
    expect_error(&mut json, ErrorCode::Malformed, "ping").await;
    json.still_served().await;
    still_flowing(&obs, w.id()).await;
}

#[actix_rt::test]
async fn unknown_message_kinds_are_named() {
    let (host, w, obs) = room().await;
    let mut json = Raw::joined(&host, Encoding::Json, "json").await;
    json.text(r#"{"teleport": {"to": [0, 0, 0]}}"#).await;
    expect_error(&mut json, ErrorCode::UnknownKind, "'teleport'").await;
    let mut bin = Raw::joined(&host, Encoding::Binary, "bin").await;
    bin.binary(&[FRAME_CONTROL, 99]).await;
    expect_error(&mut bin, ErrorCode::UnknownKind, "#99").await;
    bin.binary(&[0x51, 1, 2, 3]).await;
    expect_error(&mut bin, ErrorCode::UnknownKind, "0x51").await;
    // 0x56 is the voice frame kind (net::voice): a short one is malformed.
    bin.binary(&[0x56, 1, 2, 3]).await;
    expect_error(&mut bin, ErrorCode::Malformed, "voice frame").await;
    json.still_served().await;
    bin.still_served().await;
    still_flowing(&obs, w.id()).await;
}

#[actix_rt::test]
async fn frames_of_the_wrong_type_are_refused() {
    let (host, w, obs) = room().await;
    let mut json = Raw::joined(&host, Encoding::Json, "json").await;
    let ping = net::encode(&ClientMsg::Ping(net::Ping { nonce: 1 }), Encoding::Binary).unwrap();
    json.send_frame(ping).await;
    expect_error(
        &mut json,
        ErrorCode::WrongFrameType,
        "binary frame on a json session",
    )
    .await;
    json.still_served().await;

    let mut bin = Raw::joined(&host, Encoding::Binary, "bin").await;
    bin.text(r#"{"ping":{"nonce":1}}"#).await;
    expect_error(&mut bin, ErrorCode::WrongFrameType, "send binary frames").await;
    bin.still_served().await;

    // A hello whose stated encoding contradicts its frame.
    let mut raw = Raw::connect(&host, Encoding::Binary).await;
    raw.send(&ClientMsg::Hello(hello("liar", Encoding::Json)))
        .await;
    expect_error(
        &mut raw,
        ErrorCode::WrongFrameType,
        "JSON goes in text frames",
    )
    .await;
    still_flowing(&obs, w.id()).await;
}

#[actix_rt::test]
async fn over_size_frames_are_refused_with_the_limit() {
    let (host, w, obs) = room().await;
    let mut json = Raw::joined(&host, Encoding::Json, "json").await;
    let big = format!(r#"{{"leave":{{"reason":"{}"}}}}"#, "x".repeat(70_000));
    json.text(&big).await;
    expect_error(
        &mut json,
        ErrorCode::TooLarge,
        "exceeds the limit of 65536 bytes",
    )
    .await;
    json.still_served().await;
    still_flowing(&obs, w.id()).await;

    // Far beyond what the socket layer buffers: that connection is cut,
    // and only that one.
    let mut huge = Raw::joined(&host, Encoding::Binary, "huge").await;
    let _ = tokio::time::timeout(SOON, async {
        use futures_util::SinkExt;
        let _ = huge
            .ws
            .send(tokio_tungstenite::tungstenite::Message::Binary(
                vec![FRAME_CONTROL; 2 << 20].into(),
            ))
            .await;
    })
    .await;
    loop {
        match huge.recv().await {
            Recv::Closed(_) => break,
            Recv::Msg(_) => {}
        }
    }
    still_flowing(&obs, w.id()).await;
}

#[actix_rt::test]
async fn the_message_limit_is_configurable() {
    let (host, _w, _obs) = room_with(|c| c.session.limits.max_message_bytes = 1024).await;
    let mut json = Raw::joined(&host, Encoding::Json, "json").await;
    json.text(&format!(
        r#"{{"leave":{{"reason":"{}"}}}}"#,
        "x".repeat(2000)
    ))
    .await;
    expect_error(&mut json, ErrorCode::TooLarge, "limit of 1024 bytes").await;
    json.still_served().await;
}

#[actix_rt::test]
async fn non_finite_numbers_are_refused() {
    let (host, w, obs) = room().await;
    let mut bin = Raw::joined(&host, Encoding::Binary, "bin").await;
    let mut s = AvatarState::default();
    s.pos_world.y = f32::INFINITY;
    bin.send(&ClientMsg::State(s)).await;
    expect_error(
        &mut bin,
        ErrorCode::NonFinite,
        "'pos_world' is not a finite number",
    )
    .await;
    s.pos_world.y = 0.0;
    s.orientation.w = f32::NAN;
    bin.send(&ClientMsg::State(s)).await;
    expect_error(&mut bin, ErrorCode::NonFinite, "'orientation'").await;

    let mut json = Raw::joined(&host, Encoding::Json, "json").await;
    json.text(r#"{"state":{"time_us":0,"pos_world":[0,0,0],"orientation":[0,0,0,1],"velocity_world":[1e39,0,0],"acceleration_world":[0,0,0],"angular_velocity_world":[0,0,0],"curvature":0,"motion":"still","gait":null,"gait_cleared":false}}"#).await;
    expect_error(&mut json, ErrorCode::NonFinite, "'velocity_world'").await;
    json.still_served().await;
    bin.still_served().await;
    // The refused states reached nobody. (Wait for the observer to have
    // heard of bin at all: on a loaded machine its member_joined can trail.)
    until(&obs, "the observer to know bin", |r| {
        r.peers.iter().any(|p| p.name == "bin")
    })
    .await;
    let report = obs.report();
    let bin_peer = report.peers.iter().find(|p| p.name == "bin").unwrap();
    assert_eq!(bin_peer.updates_received, 0);
    still_flowing(&obs, w.id()).await;
}

#[actix_rt::test]
async fn a_second_hello_is_refused() {
    let (host, w, obs) = room().await;
    let mut bin = Raw::joined(&host, Encoding::Binary, "bin").await;
    bin.send(&ClientMsg::Hello(hello("again", Encoding::Binary)))
        .await;
    expect_error(&mut bin, ErrorCode::DuplicateHello, "already joined").await;
    bin.still_served().await;
    // Still known by its first name only.
    let names: Vec<_> = host
        .stats()
        .await
        .unwrap()
        .members
        .into_iter()
        .map(|m| m.name)
        .collect();
    assert!(names.contains(&"bin".to_string()) && !names.contains(&"again".to_string()));
    still_flowing(&obs, w.id()).await;
}

#[actix_rt::test]
async fn updates_before_hello_are_refused_then_hello_works() {
    let (host, w, obs) = room().await;
    for enc in [Encoding::Binary, Encoding::Json] {
        let mut raw = Raw::connect(&host, enc).await;
        raw.send(&ClientMsg::State(AvatarState::default())).await;
        expect_error(&mut raw, ErrorCode::NotJoined, "send a hello first").await;
        raw.send(&ClientMsg::Ping(net::Ping { nonce: 1 })).await;
        expect_error(&mut raw, ErrorCode::NotJoined, "'ping' before hello").await;
        raw.send(&ClientMsg::Hello(hello(&format!("late-{enc}"), enc)))
            .await;
        match raw.recv_skipping_pings().await {
            Recv::Msg(ServerMsg::Welcome(wel)) => {
                let names: Vec<_> = wel.members.iter().map(|m| m.name.as_str()).collect();
                assert!(
                    names.contains(&"walker") && names.contains(&"observer"),
                    "{names:?}"
                );
            }
            _ => panic!("no welcome after the hello"),
        }
    }
    still_flowing(&obs, w.id()).await;
}

#[actix_rt::test]
async fn a_session_that_keeps_sending_garbage_is_closed() {
    let (host, w, mut obs) = room().await;
    let mut raw = Raw::joined(&host, Encoding::Binary, "noisy").await;
    let noisy = host
        .stats()
        .await
        .unwrap()
        .members
        .into_iter()
        .find(|m| m.name == "noisy")
        .unwrap()
        .id;
    let strikes = actors::SessionConfig::default().max_strikes;
    for _ in 0..strikes {
        raw.binary(&[FRAME_CONTROL, 99]).await;
        expect_error(&mut raw, ErrorCode::UnknownKind, "unknown message kind").await;
    }
    raw.binary(&[FRAME_CONTROL, 99]).await;
    expect_error(&mut raw, ErrorCode::UnknownKind, "unknown").await;
    expect_error(&mut raw, ErrorCode::TooManyErrors, "closing this session").await;
    match raw.recv().await {
        Recv::Closed(reason) => assert!(reason.unwrap_or_default().contains("bad messages")),
        Recv::Msg(m) => panic!("expected the close, got {m:?}"),
    }
    let ev = obs
        .wait_for(Duration::from_secs(1), is_left(noisy))
        .await
        .expect("the others are told");
    assert_eq!(
        ev,
        actors::ClientEvent::MemberLeft {
            id: noisy,
            reason: LeaveReason::Expelled
        }
    );
    still_flowing(&obs, w.id()).await;

    // Garbage before any hello is closed the same way.
    let mut raw = Raw::connect(&host, Encoding::Json).await;
    for _ in 0..=strikes {
        raw.text("garbage").await;
    }
    let mut codes = Vec::new();
    loop {
        match raw.recv().await {
            Recv::Msg(ServerMsg::Error(e)) => codes.push(e.code),
            Recv::Msg(_) => {}
            Recv::Closed(_) => break,
        }
    }
    assert_eq!(codes.last(), Some(&ErrorCode::TooManyErrors));
    assert_eq!(codes.len(), strikes + 2);
}

#[actix_rt::test]
async fn a_frame_kind_from_the_future_is_not_a_panic() {
    let (host, w, obs) = room().await;
    let mut raw = Raw::connect(&host, Encoding::Binary).await;
    // A hello from a newer protocol with a body we cannot parse.
    raw.send_frame(OwnedFrame::Binary(vec![FRAME_CONTROL, 0, 99, 0xde, 0xad]))
        .await;
    match raw.recv().await {
        Recv::Msg(ServerMsg::Reject(r)) => {
            assert!(r.message.contains("version 99"), "{}", r.message)
        }
        _ => panic!("expected a reject"),
    }
    still_flowing(&obs, w.id()).await;
}
