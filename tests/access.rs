//! Who may do what: rate limits per connection, caps on connections, the
//! viewer's Origin, avatar uploads and the paths they are served under, and
//! that a member acts only as itself. Each rule is tried by a client that
//! breaks it, while the others go on being served.

mod common;

use std::time::Duration;

use common::*;
use net::{ClientMsg, Encoding, ErrorCode, ServerMsg};
use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio_tungstenite::tungstenite;

fn limits(
    messages_per_s: u32,
    bytes_per_s: u32,
    strokes_per_min: u32,
    voice_per_s: u32,
) -> actors::RateLimits {
    actors::RateLimits {
        messages_per_s,
        bytes_per_s,
        strokes_per_min,
        voice_per_s,
    }
}

/// The next error, skipping whatever else the host sends meanwhile.
async fn next_error(raw: &mut Raw) -> (ErrorCode, String) {
    loop {
        match raw.recv().await {
            Recv::Msg(ServerMsg::Error(e)) => return (e.code, e.message),
            Recv::Msg(_) => {}
            Recv::Closed(why) => panic!("closed instead of an error: {why:?}"),
        }
    }
}

async fn expect_limited(raw: &mut Raw, says: &str) {
    let (code, message) = next_error(raw).await;
    assert_eq!(code, ErrorCode::RateLimited, "{message}");
    assert!(message.contains(says), "'{message}' should say '{says}'");
}

/// A pong arrives for a fresh ping once the buckets have refilled a
/// little (well within the test host's 1 s heartbeat timeout).
async fn served_again(raw: &mut Raw) {
    tokio::time::sleep(Duration::from_millis(300)).await;
    raw.send(&ClientMsg::Ping(net::Ping { nonce: 4242 })).await;
    loop {
        match raw.recv().await {
            Recv::Msg(ServerMsg::Pong(p)) if p.nonce == 4242 => return,
            Recv::Msg(_) => {}
            Recv::Closed(why) => panic!("closed: {why:?}"),
        }
    }
}

#[actix_rt::test]
async fn each_rate_limit_is_enforced_with_a_reason_and_others_are_unaffected() {
    let host = host_with(|c| c.session.rates = limits(50, 20_000, 6, 10)).await;
    let w = walker(&host, "walker", 0.0).await;
    let obs = client(&host, "observer").await;

    // Messages a second.
    let mut raw = Raw::joined(&host, Encoding::Binary, "chatty").await;
    for n in 0..80 {
        raw.send(&ClientMsg::Ping(net::Ping { nonce: n })).await;
    }
    expect_limited(&mut raw, "50 messages a second").await;
    served_again(&mut raw).await;

    // Bytes a second: JSON may carry whitespace, and it all counts.
    let mut json = Raw::joined(&host, Encoding::Json, "wordy").await;
    let padded = format!(r#"{{"ping":{{"nonce":1}}}}{}"#, " ".repeat(15_000));
    json.text(&padded).await;
    json.text(&padded).await;
    expect_limited(&mut json, "20000 bytes a second").await;
    served_again(&mut json).await;

    // Strokes a minute.
    let mut ink = Raw::joined(&host, Encoding::Binary, "ink").await;
    for seq in 1..=3 {
        ink.send(&ClientMsg::Intent(net::IntentMsg {
            seq,
            intent: short_stroke(0.1),
        }))
        .await;
    }
    expect_limited(&mut ink, "6 strokes a minute").await;

    // Voice frames a second.
    let mut talker = Raw::joined(&host, Encoding::Binary, "talker").await;
    for seq in 0..30u16 {
        let frame = net::VoiceFrame {
            stream: 0,
            seq,
            timestamp: u32::from(seq) * 960,
            mix: None,
            packet: vec![0xf8, 0xff, 0xfe],
        };
        talker.binary(&frame.encode()).await;
    }
    expect_limited(&mut talker, "10 voice frames a second").await;

    still_flowing(&obs, w.id()).await;
}

fn short_stroke(y: f32) -> world::objects::Intent {
    world::objects::Intent::Stroke {
        board: "board".into(),
        points: vec![glam::Vec2::new(0.1, y), glam::Vec2::new(0.2, y)],
        colour: [0, 0, 0],
        width: 0.01,
    }
}

#[actix_rt::test]
async fn a_stroke_over_the_limit_is_refused_with_when_to_retry() {
    // 6 strokes a minute: a burst of one, then one every 10 s.
    let host = host_with(|c| c.session.rates = limits(0, 0, 6, 0)).await;
    let ada = client(&host, "ada").await;
    let acts = ada.acts();
    let first = tokio::time::timeout(SOON, acts.act(short_stroke(0.2)))
        .await
        .expect("an outcome for the first stroke");
    assert!(
        matches!(first, Some(net::Outcome::Applied { .. })),
        "{first:?}"
    );
    // The second waits for no timeout: it is answered at once.
    let second = tokio::time::timeout(SOON, acts.act(short_stroke(0.4)))
        .await
        .expect("an outcome for the stroke over the limit, not silence");
    match second {
        Some(net::Outcome::Refused {
            reason:
                world::objects::Refusal::RateLimited {
                    limit,
                    retry_after_ms,
                },
            message,
        }) => {
            assert!(limit.contains("6 strokes a minute"), "{limit}");
            assert!(
                (9_000..=10_000).contains(&retry_after_ms),
                "the bucket refills one stroke in 10 s: {retry_after_ms} ms"
            );
            assert!(message.contains("send it again in"), "{message}");
        }
        other => panic!("refused as rate limited, not {other:?}"),
    }
    let row = ada.report().actions[1].clone();
    assert_eq!(row.result, "refused", "{row:?}");
    // Nothing of it reached the board.
    let board = &ada.report().boards["board"];
    assert_eq!(board.strokes, 1, "{board:?}");
}

#[actix_rt::test]
async fn an_intent_dropped_unread_gives_up_after_the_act_timeout() {
    // 40 messages a second: the client's pings and states stay under it,
    // a burst of intents does not, and what is over is dropped unread.
    let host = host_with(|c| c.session.rates = limits(40, 0, 0, 0)).await;
    let mut o = opts(&host, "ada");
    o.act_timeout = Duration::from_secs(1);
    let ada = actors::join(o).await.expect("join");
    let acts = ada.acts();
    let wave = || world::objects::Intent::Express {
        gesture: world::objects::Expression::Wave,
    };
    let all = futures_util::future::join_all((0..80).map(|_| acts.act(wave())));
    let outcomes = tokio::time::timeout(Duration::from_secs(5), all)
        .await
        .expect("every act ends: answered, or given up on after its timeout");
    let answered = outcomes.iter().filter(|o| o.is_some()).count();
    assert!(answered >= 1, "the burst's first intents are answered");
    assert!(
        answered < 80,
        "the burst's rest was dropped unread: {answered} of 80 answered"
    );
    let report = ada.report();
    let unanswered: Vec<_> = report
        .actions
        .iter()
        .filter(|a| a.result == "unanswered")
        .collect();
    assert_eq!(unanswered.len(), 80 - answered, "{:?}", report.actions);
    for a in unanswered {
        let why = a.reason.as_deref().unwrap_or("");
        assert!(why.contains("no outcome within 1 s"), "{why}");
    }
    // The member goes on being served.
    let again = tokio::time::timeout(SOON, async {
        loop {
            tokio::time::sleep(Duration::from_millis(300)).await;
            if acts.act(wave()).await.is_some() {
                return;
            }
        }
    })
    .await;
    assert!(again.is_ok(), "an intent after the burst is answered");
}

#[actix_rt::test]
async fn a_persistent_flood_is_closed_and_the_others_told_why() {
    let host = host_with(|c| c.session.rates = limits(50, 0, 0, 0)).await;
    let w = walker(&host, "walker", 0.0).await;
    let mut obs = client(&host, "observer").await;
    let mut raw = Raw::joined(&host, Encoding::Binary, "flood").await;
    let flood_id = host
        .stats()
        .await
        .unwrap()
        .members
        .iter()
        .find(|m| m.name == "flood")
        .unwrap()
        .id;
    let ping = net::encode(&ClientMsg::Ping(net::Ping { nonce: 1 }), Encoding::Binary).unwrap();
    let started = std::time::Instant::now();
    let mut limited = 0;
    let mut open = true;
    let closed = loop {
        assert!(
            started.elapsed() < Duration::from_secs(10),
            "a flood of {limited} rate errors was never closed"
        );
        // A burst over the limit each round, however slowly a loaded
        // machine runs this loop.
        for _ in 0..60 {
            if !open {
                break;
            }
            use futures_util::SinkExt;
            let net::OwnedFrame::Binary(b) = ping.clone() else {
                unreachable!()
            };
            open = raw
                .ws
                .send(tungstenite::Message::Binary(b.into()))
                .await
                .is_ok();
        }
        // Drain what has arrived without waiting for more.
        while let Ok(Some(msg)) = tokio::time::timeout(
            Duration::from_millis(1),
            futures_util::StreamExt::next(&mut raw.ws),
        )
        .await
        {
            match msg {
                Ok(tungstenite::Message::Binary(b)) => {
                    let lim = net::Limits {
                        max_message_bytes: usize::MAX,
                    };
                    if let Ok(ServerMsg::Error(e)) =
                        net::decode::<ServerMsg>(net::Frame::Binary(&b), None, &lim)
                        && e.code == ErrorCode::RateLimited
                    {
                        limited += 1;
                    }
                }
                Ok(tungstenite::Message::Close(_)) | Err(_) => {
                    open = false;
                    break;
                }
                _ => {}
            }
        }
        if let Some(ev) = obs
            .wait_for(Duration::from_millis(1), is_left(flood_id))
            .await
        {
            break ev;
        }
    };
    assert_eq!(
        closed,
        actors::ClientEvent::MemberLeft {
            id: flood_id,
            reason: net::LeaveReason::Expelled
        }
    );
    assert!(limited >= 1, "the flood was told it was over the limit");
    still_flowing(&obs, w.id()).await;
}

/// The HTTP status and body of a WebSocket handshake the host refused.
fn refusal<T>(r: Result<T, tungstenite::Error>) -> (u16, String) {
    match r {
        Err(tungstenite::Error::Http(resp)) => (
            resp.status().as_u16(),
            String::from_utf8(resp.body().clone().unwrap_or_default()).unwrap(),
        ),
        Err(e) => panic!("expected an HTTP refusal, got {e}"),
        Ok(_) => panic!("expected an HTTP refusal, the host let us in"),
    }
}

#[actix_rt::test]
async fn connections_are_capped_per_address_and_in_total() {
    let host = host_with(|c| {
        c.max_per_address = 2;
        // Loopback is exempt by default (a TLS proxy connects from there);
        // this test is the remote address.
        c.per_address_exempt.clear();
    })
    .await;
    let _a = Raw::connect(&host, Encoding::Binary).await;
    let _b = Raw::connect(&host, Encoding::Binary).await;
    let (status, body) = refusal(tokio_tungstenite::connect_async(host.ws_url()).await);
    assert_eq!(status, 429);
    assert!(body.contains("limit per address"), "{body}");
    drop(_a);
    // The slot comes back once the connection is gone.
    let deadline = tokio::time::Instant::now() + SOON;
    while tokio_tungstenite::connect_async(host.ws_url())
        .await
        .is_err()
    {
        assert!(
            tokio::time::Instant::now() < deadline,
            "the slot never came back"
        );
        tokio::time::sleep(Duration::from_millis(50)).await;
    }

    let host = host_with(|c| c.max_connections = 2).await;
    let _a = client(&host, "a").await;
    let _b = Raw::connect(&host, Encoding::Binary).await;
    let (status, body) = refusal(tokio_tungstenite::connect_async(host.ws_url()).await);
    assert_eq!(status, 503);
    assert!(body.contains("2 connections open"), "{body}");
}

/// Opens the WebSocket as a page from `origin` would.
async fn connect_from(host: &actors::Host, origin: &str) -> Result<(), tungstenite::Error> {
    use tungstenite::client::IntoClientRequest;
    let mut req = host.ws_url().into_client_request().unwrap();
    req.headers_mut().insert("origin", origin.parse().unwrap());
    tokio_tungstenite::connect_async(req).await.map(|_| ())
}

#[actix_rt::test]
async fn the_websocket_checks_the_pages_origin() {
    let host = host_with(|c| c.allowed_origins = vec!["https://app.example.org".into()]).await;
    let own = format!("http://{}", host.addr());
    connect_from(&host, &own)
        .await
        .expect("the host's own page");
    connect_from(&host, "https://app.example.org")
        .await
        .expect("a listed origin");
    let (status, body) = refusal(connect_from(&host, "https://evil.example").await);
    assert_eq!(status, 403);
    assert!(
        body.contains("evil.example") && body.contains("app.example.org"),
        "{body}"
    );
    // Non-browser clients send no Origin at all, and are let in.
    let _c = client(&host, "native").await;
}

/// Opens a WebSocket by hand on a plain TCP stream (the test then writes
/// frames byte by byte).
async fn handshake(host: &actors::Host) -> tokio::net::TcpStream {
    let mut tcp = tokio::net::TcpStream::connect(host.addr()).await.unwrap();
    let req = format!(
        "GET /ws HTTP/1.1\r\nHost: {}\r\nUpgrade: websocket\r\nConnection: Upgrade\r\n\
         Sec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ==\r\nSec-WebSocket-Version: 13\r\n\r\n",
        host.addr()
    );
    tcp.write_all(req.as_bytes()).await.unwrap();
    let mut got = Vec::new();
    while !got.ends_with(b"\r\n\r\n") {
        let mut b = [0u8; 1];
        tcp.read_exact(&mut b).await.unwrap();
        got.push(b[0]);
    }
    assert!(
        got.starts_with(b"HTTP/1.1 101"),
        "{}",
        String::from_utf8_lossy(&got)
    );
    tcp
}

#[actix_rt::test]
async fn a_100_mib_upload_is_cut_off_at_its_header_unread() {
    let host = host().await;
    let w = walker(&host, "walker", 0.0).await;
    let obs = client(&host, "observer").await;
    let mut tcp = handshake(&host).await;
    // A masked binary frame announcing 100 MiB: the hello of a huge avatar.
    let mut header = vec![0x82, 0x80 | 127];
    header.extend_from_slice(&(100u64 << 20).to_be_bytes());
    header.extend_from_slice(&[1, 2, 3, 4]);
    tcp.write_all(&header).await.unwrap();
    // A megabyte of it, then wait: the host must not be waiting for the
    // other 99.
    let _ = tokio::time::timeout(SOON, tcp.write_all(&vec![0u8; 1 << 20])).await;
    let mut answer = Vec::new();
    let read = tokio::time::timeout(SOON, async {
        let mut buf = [0u8; 4096];
        loop {
            match tcp.read(&mut buf).await {
                Ok(0) | Err(_) => return,
                Ok(n) => answer.extend_from_slice(&buf[..n]),
            }
        }
    })
    .await;
    assert!(
        read.is_ok(),
        "the host kept the connection open, reading on"
    );
    // What it said before closing: a close frame (0x88) naming the limit.
    assert_eq!(answer.first(), Some(&0x88), "{answer:?}");
    let text = String::from_utf8_lossy(&answer);
    assert!(text.contains("too long"), "{text}");
    still_flowing(&obs, w.id()).await;
}

#[actix_rt::test]
async fn an_avatar_over_4_mib_is_refused_with_the_limit() {
    assert_eq!(net::MAX_AVATAR_BYTES, 4 << 20);
    let host = host().await;
    let mut raw = Raw::connect(&host, Encoding::Binary).await;
    let mut h = hello("big", Encoding::Binary);
    h.avatar = Some(vec![b' '; 5 << 20]);
    raw.send(&ClientMsg::Hello(h)).await;
    match raw.recv_skipping_pings().await {
        Recv::Msg(ServerMsg::Reject(r)) => {
            assert!(
                r.message.contains("limit of 4194304 bytes"),
                "{}",
                r.message
            );
        }
        _ => panic!("expected a reject"),
    }
    // An avatar named by URL is not something a hello can say: the host
    // fetches nothing.
    let mut json = Raw::connect(&host, Encoding::Json).await;
    json.text(&format!(
        r#"{{"hello":{{"protocol":{},"name":"url","token":null,"encoding":"json","avatar":"http://169.254.169.254/latest"}}}}"#,
        net::PROTOCOL_VERSION
    ))
    .await;
    let (code, message) = next_error(&mut json).await;
    assert_eq!(code, ErrorCode::Malformed, "{message}");
}

/// The server's next frame on a hand-made WebSocket: opcode and payload.
async fn server_frame(tcp: &mut tokio::net::TcpStream) -> (u8, Vec<u8>) {
    let mut head = [0u8; 2];
    tcp.read_exact(&mut head).await.unwrap();
    let len = match head[1] & 0x7f {
        126 => u64::from(tcp.read_u16().await.unwrap()),
        127 => tcp.read_u64().await.unwrap(),
        n => u64::from(n),
    };
    let mut payload = vec![0u8; usize::try_from(len).unwrap()];
    tcp.read_exact(&mut payload).await.unwrap();
    (head[0] & 0x0f, payload)
}

/// A hello that takes longer to arrive than the heartbeat timeout (a big
/// avatar on a slow uplink) is read to its end and answered, not dropped for
/// silence; a connection that sends nothing at all is still dropped, once
/// the hello timeout has passed.
#[actix_rt::test]
async fn a_slow_hello_is_answered_and_a_silent_connection_still_dropped() {
    let host = host_with(|c| c.session.hello_timeout = Duration::from_secs(5)).await;
    let mut h = hello("slow", Encoding::Binary);
    h.avatar = Some(vec![b' '; 5 << 20]);
    let net::OwnedFrame::Binary(payload) =
        net::encode(&ClientMsg::Hello(h), Encoding::Binary).unwrap()
    else {
        panic!("a binary hello")
    };
    let mut tcp = handshake(&host).await;
    let mask = [7u8, 1, 9, 3];
    let mut frame = vec![0x82, 0x80 | 127];
    frame.extend_from_slice(&(payload.len() as u64).to_be_bytes());
    frame.extend_from_slice(&mask);
    frame.extend(payload.iter().enumerate().map(|(i, b)| b ^ mask[i % 4]));
    // Ten pieces, a quarter of a second apart: 2.5 s for the whole hello,
    // against the test host's 1 s heartbeat timeout.
    let started = std::time::Instant::now();
    for piece in frame.chunks(frame.len().div_ceil(10)) {
        tcp.write_all(piece)
            .await
            .expect("the host reads the hello on");
        tokio::time::sleep(Duration::from_millis(250)).await;
    }
    assert!(started.elapsed() > Duration::from_secs(2));
    let (op, answer) = tokio::time::timeout(SOON, server_frame(&mut tcp))
        .await
        .expect("an answer to the hello");
    assert_eq!(
        op,
        0x2,
        "a binary message, not a close: {:?}",
        String::from_utf8_lossy(&answer)
    );
    let limits = net::Limits {
        max_message_bytes: usize::MAX,
    };
    match net::decode::<ServerMsg>(net::Frame::Binary(&answer), Some(Encoding::Binary), &limits) {
        Ok(ServerMsg::Reject(r)) => {
            assert!(
                r.message.contains("limit of 4194304 bytes"),
                "{}",
                r.message
            );
        }
        other => panic!("expected the avatar's reject, got {other:?}"),
    }

    // Silence before any hello ends with a close for it.
    let mut quiet = handshake(&host).await;
    let (op, why) = tokio::time::timeout(Duration::from_secs(15), server_frame(&mut quiet))
        .await
        .expect("the host closes a connection that never says hello");
    assert_eq!(op, 0x8, "{:?}", String::from_utf8_lossy(&why));
    assert_eq!(
        u16::from_be_bytes([why[0], why[1]]),
        actors::close_code::TIMEOUT
    );
}

/// A raw HTTP GET: the status line and the body.
async fn get(host: &actors::Host, path: &str) -> (u16, String) {
    let mut tcp = tokio::net::TcpStream::connect(host.addr()).await.unwrap();
    let req = format!(
        "GET {path} HTTP/1.1\r\nHost: {}\r\nConnection: close\r\n\r\n",
        host.addr()
    );
    tcp.write_all(req.as_bytes()).await.unwrap();
    let mut got = String::new();
    tokio::time::timeout(SOON, tcp.read_to_string(&mut got))
        .await
        .unwrap()
        .unwrap();
    let status = got
        .split_whitespace()
        .nth(1)
        .and_then(|s| s.parse().ok())
        .unwrap_or(0);
    (status, got)
}

#[actix_rt::test]
async fn avatars_are_served_only_under_their_content_hash() {
    let host = host().await;
    let mut o = opts(&host, "worn");
    o.avatar = Some(world::hanim::DEFAULT_AVATAR_X3D.to_vec());
    let _c = actors::join(o).await.unwrap();
    let hash = actors::content_hash(world::hanim::DEFAULT_AVATAR_X3D);
    let (status, body) = get(&host, &format!("/avatars/{hash}")).await;
    assert_eq!(status, 200, "{body}");
    for path in [
        "/avatars/../../etc/passwd",
        "/avatars/..%2F..%2Fetc%2Fpasswd",
        "/avatars/%2e%2e%2f%2e%2e%2fetc%2fpasswd",
        "/avatars/%2E%2E/%2E%2E/etc/passwd",
        "/avatars/....//....//etc/passwd",
        "/avatars/..\\..\\etc\\passwd",
        &format!("/avatars/{}", hash.to_uppercase()),
        &format!("/avatars/{hash}/../../../etc/passwd"),
        "/../../etc/passwd",
        "/avatars/..%2F..%2Fetc%2Fpasswd/body.glb",
        "/avatars/%2e%2e/body.glb",
        &format!("/avatars/{}/body.glb", hash.to_uppercase()),
        &format!("/avatars/{hash}/body.glb/../../x"),
    ] {
        let (status, body) = get(&host, path).await;
        assert!(status == 400 || status == 404, "{path}: {status} {body}");
        assert!(!body.contains("root:"), "{path}: {body}");
    }
    let (status, body) = get(&host, "/avatars/..%2F..%2Fetc%2Fpasswd").await;
    assert_eq!(status, 400);
    assert!(body.contains("64 hex digits"), "{body}");
}

#[actix_rt::test]
async fn a_member_moves_only_its_own_avatar() {
    let host = host().await;
    let w = walker(&host, "walker", 0.0).await;
    let obs = client(&host, "observer").await;
    let mut json = Raw::joined(&host, Encoding::Json, "mallory").await;
    let mallory = host
        .stats()
        .await
        .unwrap()
        .members
        .iter()
        .find(|m| m.name == "mallory")
        .unwrap()
        .id;
    until(&obs, "the observer to know mallory", |r| {
        r.peers.iter().any(|p| p.id == mallory)
    })
    .await;
    // A state naming the walker's avatar: the wire has no such field (a
    // state is always the sender's), so the name is ignored and the state
    // moves mallory alone.
    let state = format!(
        r#"{{"state":{{"id":{},"avatar":{},"time_us":1,"pos_world":[3,0,2.5],"orientation":[0,0,0,1],"velocity_world":[0,0,0],"acceleration_world":[0,0,0],"angular_velocity_world":[0,0,0],"curvature":0,"motion":"still","gait":null,"gait_cleared":false}}}}"#,
        w.id(),
        w.id()
    );
    json.text(&state).await;
    until(&obs, "mallory's state", |r| {
        r.peers
            .iter()
            .any(|p| p.id == mallory && p.last_position == Some([3.0, 0.0, 2.5]))
    })
    .await;
    still_flowing(&obs, w.id()).await;
    let walker_at = obs
        .report()
        .peers
        .iter()
        .find(|p| p.id == w.id())
        .and_then(|p| p.last_position)
        .unwrap();
    // The walker circles the origin (radius 1 m): never where mallory
    // said it was.
    assert!(
        walker_at[0].hypot(walker_at[2]) < 2.0,
        "the walker was moved: {walker_at:?}"
    );
}

#[actix_rt::test]
async fn a_zone_with_a_password_refuses_hellos_without_it() {
    let host = host_with(|c| c.password = Some("blue door".into())).await;
    let Err(actors::JoinError::Rejected(r)) = actors::join(opts(&host, "ada")).await else {
        panic!("expected a reject")
    };
    assert_eq!(r.reason, net::RejectReason::BadPassword);
    assert!(r.message.contains("--password"), "{}", r.message);
    let mut o = opts(&host, "ada");
    o.password = Some("blue doors".into());
    assert!(actors::join(o).await.is_err());
    let mut o = opts(&host, "ada");
    o.password = Some("blue door".into());
    let ada = actors::join(o).await.expect("the right password");
    // A resume token is no way around it either.
    let mut raw = Raw::connect(&host, Encoding::Binary).await;
    let mut h = hello("ada again", Encoding::Binary);
    h.resume = Some(ada.welcome().resume_token.clone());
    raw.send(&ClientMsg::Hello(h)).await;
    match raw.recv_skipping_pings().await {
        Recv::Msg(ServerMsg::Reject(r)) => assert_eq!(r.reason, net::RejectReason::BadPassword),
        _ => panic!("expected a reject"),
    }
}

#[actix_rt::test]
async fn strokes_are_cleared_only_as_the_zone_allows() {
    use world::objects::{ClearRule, Intent, Refusal};
    let stroke = |y: f32| Intent::Stroke {
        board: "board".into(),
        points: vec![glam::Vec2::new(0.1, y), glam::Vec2::new(0.9, y)],
        colour: [0, 0, 200],
        width: 0.01,
    };
    let clear = || Intent::ClearStrokes {
        board: "board".into(),
    };
    let applied = |o: Option<net::Outcome>| matches!(o, Some(net::Outcome::Applied { .. }));
    let authors = |room: &world::objects::Room| -> Vec<u64> {
        let b = &room.boards["board"];
        b.strokes[b.current].iter().map(|s| s.author).collect()
    };

    // The default: each clears its own.
    let host = host().await;
    let ada = client(&host, "ada").await;
    let bob = client(&host, "bob").await;
    let cy = client(&host, "cy").await;
    assert_eq!(ada.welcome().room.clear, ClearRule::Author);
    assert!(applied(ada.acts().act(stroke(0.2)).await));
    assert!(applied(bob.acts().act(stroke(0.4)).await));
    assert!(applied(ada.acts().act(stroke(0.6)).await));
    assert!(applied(bob.acts().act(clear()).await));
    assert_eq!(
        authors(&client(&host, "late").await.welcome().room),
        [ada.id(), ada.id()],
        "bob's stroke went, ada's stayed"
    );
    // One with no strokes there is refused, with the rule named.
    match cy.acts().act(clear()).await {
        Some(net::Outcome::Refused { reason, message }) => {
            assert!(
                matches!(reason, Refusal::NotYourStrokes { .. }),
                "{reason:?}"
            );
            assert!(message.contains("[strokes] clear"), "{message}");
        }
        other => panic!("expected a refusal, got {other:?}"),
    }
    assert_eq!(
        authors(&client(&host, "later").await.welcome().room).len(),
        2
    );
    host.shutdown("done").await;

    // A zone that says everyone: anyone clears the slide.
    let host = host_with(|c| c.room.clear = ClearRule::Everyone).await;
    let ada = client(&host, "ada").await;
    let cy = client(&host, "cy").await;
    assert_eq!(cy.welcome().room.clear, ClearRule::Everyone);
    assert!(applied(ada.acts().act(stroke(0.2)).await));
    assert!(applied(cy.acts().act(clear()).await));
    assert!(authors(&client(&host, "late").await.welcome().room).is_empty());
}
