//! The network misbehaving: a member that stops reading is let go with a
//! reason while everyone else is served on time.

mod common;

use std::time::{Duration, Instant};

use common::*;
use futures_util::{SinkExt, StreamExt};
use net::{ClientMsg, Encoding, ErrorCode, LeaveReason, Limits, ServerMsg};
use tokio_tungstenite::tungstenite::Message;

type Plain = tokio_tungstenite::WebSocketStream<tokio::net::TcpStream>;

/// A joined raw connection whose socket takes in at most a few kilobytes
/// before the host's writes block: a peer that stops reading fills it at
/// once.
async fn small_window(host: &actors::Host, name: &str) -> (Plain, u64) {
    let sock = tokio::net::TcpSocket::new_v4().unwrap();
    sock.set_recv_buffer_size(4096).unwrap();
    let tcp = sock.connect(host.addr()).await.unwrap();
    let (mut ws, _) = tokio_tungstenite::client_async(host.ws_url(), tcp)
        .await
        .unwrap();
    let mut h = hello(name, Encoding::Binary);
    // Poses too, twenty times a second: more for the host to send.
    h.watch = true;
    ws.send(Message::Binary(binary(&ClientMsg::Hello(h)).into()))
        .await
        .unwrap();
    let limits = Limits {
        max_message_bytes: usize::MAX,
    };
    loop {
        let Some(Ok(Message::Binary(b))) = ws.next().await else {
            panic!("no welcome")
        };
        if let Ok(ServerMsg::Welcome(w)) =
            net::decode::<ServerMsg>(net::Frame::Binary(&b), None, &limits)
        {
            return (ws, w.you);
        }
    }
}

fn binary(msg: &ClientMsg) -> Vec<u8> {
    match net::encode(msg, Encoding::Binary).unwrap() {
        net::OwnedFrame::Binary(b) => b,
        net::OwnedFrame::Text(_) => unreachable!("binary encoding"),
    }
}

/// Round trip of a ping through the host, from a client that reads.
async fn rtt(raw: &mut Raw, nonce: u64) -> Duration {
    let t = Instant::now();
    raw.send(&ClientMsg::Ping(net::Ping { nonce })).await;
    loop {
        match raw.recv().await {
            Recv::Msg(ServerMsg::Pong(p)) if p.nonce == nonce => return t.elapsed(),
            Recv::Msg(_) => {}
            Recv::Closed(why) => panic!("the pinger was closed: {why:?}"),
        }
    }
}

#[actix_rt::test]
async fn a_member_that_stops_reading_is_let_go_and_nobody_else_waits() {
    let host = host_with(|c| {
        c.session.outbox = actors::outbox::OutboxLimits {
            max_control: 64,
            max_voice: 10,
            max_behind: Duration::from_secs(3),
        };
        // Its flood of pings is what makes the host write; no rate limits
        // get in the way of that here.
        c.session.rates = actors::rate::RateLimits {
            messages_per_s: 0,
            bytes_per_s: 0,
            strokes_per_min: 0,
            voice_per_s: 0,
        };
        // It keeps sending, so it never times out: falling behind is what
        // must end it.
        c.session.timeout = Duration::from_secs(30);
    })
    .await;
    let walker = walker(&host, "walker", 0.0).await;
    let mut observer = client(&host, "observer").await;
    let mut pinger = Raw::joined(&host, Encoding::Binary, "pinger").await;
    until(&observer, "the walker's states", |_| {
        updates_from(&observer, walker.id()) > 0
    })
    .await;

    let (mut stuck, stuck_id) = small_window(&host, "stuck").await;
    // Long strokes and pings, never reading: every stroke comes back to
    // everyone as a change (16 KB each) and every ping as a pong, messages
    // the host must deliver, and this socket takes none of them.
    let (stop_tx, mut stop_rx) = tokio::sync::oneshot::channel::<()>();
    let flood = tokio::spawn(async move {
        let ping = binary(&ClientMsg::Ping(net::Ping { nonce: 1 }));
        let points: Vec<glam::Vec2> = (0..2048)
            .map(|i| glam::Vec2::new(i as f32 / 2048.0, 0.5))
            .collect();
        let mut seq = 0;
        loop {
            tokio::select! {
                _ = &mut stop_rx => break,
                () = tokio::time::sleep(Duration::from_millis(5)) => {}
            }
            seq += 1;
            let stroke = binary(&ClientMsg::Intent(net::IntentMsg {
                seq,
                intent: world::objects::Intent::Stroke {
                    board: "board".into(),
                    points: points.clone(),
                    colour: [0, 0, 0],
                    width: 0.01,
                },
            }));
            for m in [stroke, ping.clone()] {
                if stuck.send(Message::Binary(m.into())).await.is_err() {
                    return stuck;
                }
            }
        }
        stuck
    });

    // While it clogs, and until the host gives up on it, everyone else is
    // served as before: pongs come back promptly, states keep flowing.
    let started = Instant::now();
    let mut worst = Duration::ZERO;
    let mut nonce = 0;
    let left = loop {
        nonce += 1;
        worst = worst.max(rtt(&mut pinger, nonce).await);
        if let Some(ev) = observer
            .wait_for(Duration::from_millis(100), is_left(stuck_id))
            .await
        {
            break ev;
        }
        assert!(
            started.elapsed() < Duration::from_secs(20),
            "the host never let the stuck member go"
        );
    };
    let given_up_after = started.elapsed();
    assert_eq!(
        left,
        actors::ClientEvent::MemberLeft {
            id: stuck_id,
            reason: LeaveReason::Behind
        }
    );
    assert!(
        // The pinger reads every stroke change too (a debug build decoding
        // megabytes a second): measured here 50–160 ms.
        worst < Duration::from_millis(500),
        "a ping took {worst:?} while one member was stuck"
    );
    still_flowing(&observer, walker.id()).await;
    println!("given up after {given_up_after:?}; worst ping meanwhile {worst:?}");

    // Reading again, the stuck member finds (after what was already in its
    // socket) why it was let go.
    let _ = stop_tx.send(());
    let mut stuck = flood.await.unwrap();
    let limits = Limits {
        max_message_bytes: usize::MAX,
    };
    let mut error = None;
    let close = loop {
        match tokio::time::timeout(SOON, stuck.next()).await {
            Ok(Some(Ok(Message::Binary(b)))) => {
                if let Ok(ServerMsg::Error(e)) =
                    net::decode::<ServerMsg>(net::Frame::Binary(&b), None, &limits)
                {
                    error = Some(e);
                }
            }
            Ok(Some(Ok(Message::Close(c)))) => break c,
            Ok(Some(Ok(_))) => {}
            other => panic!("expected the close frame, got {other:?}"),
        }
    };
    let close = close.expect("a close frame with a reason");
    assert_eq!(u16::from(close.code), actors::session::close_code::BEHIND);
    assert!(close.reason.contains("fell behind"), "{}", close.reason);
    let error = error.expect("an error before the close");
    assert_eq!(error.code, ErrorCode::Behind);
    assert!(error.message.contains("stop reading"), "{}", error.message);
}
