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
/// once. It watches (pose frames twenty times a second), for more to send.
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
        c.session.outbox = actors::OutboxLimits {
            max_control: 64,
            max_voice: 10,
            max_behind: Duration::from_secs(3),
        };
        // Its flood of pings is what makes the host write; no rate limits
        // get in the way of that here.
        c.session.rates = actors::RateLimits {
            messages_per_s: 0,
            bytes_per_s: 0,
            strokes_per_min: 0,
            voice_per_s: 0,
        };
        // It keeps sending, so it never times out: falling behind is what
        // must end it.
        c.session.timeout = Duration::from_secs(30);
        // The kernel's share of the backlog, kept small so that the host's
        // own queue fills within seconds (with 4 KiB on the other side).
        c.socket_send_buffer = Some(16 * 1024);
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
    // Pings, never reading the pongs: every one is a message the host must
    // deliver to this member alone, and its socket takes none of them.
    let (stop_tx, mut stop_rx) = tokio::sync::oneshot::channel::<()>();
    let flood = tokio::spawn(async move {
        let ping = binary(&ClientMsg::Ping(net::Ping { nonce: 1 }));
        loop {
            tokio::select! {
                _ = &mut stop_rx => break,
                () = tokio::time::sleep(Duration::from_millis(2)) => {}
            }
            for _ in 0..4 {
                if stuck
                    .send(Message::Binary(ping.clone().into()))
                    .await
                    .is_err()
                {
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
        worst < Duration::from_millis(250),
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
    assert_eq!(u16::from(close.code), actors::close_code::BEHIND);
    assert!(close.reason.contains("fell behind"), "{}", close.reason);
    let error = error.expect("an error before the close");
    assert_eq!(error.code, ErrorCode::Behind);
    assert!(error.message.contains("stop reading"), "{}", error.message);
}

fn about(id: u64) -> impl Fn(&actors::ClientEvent) -> bool {
    move |e| {
        matches!(e, actors::ClientEvent::MemberLeft { id: got, .. }
            | actors::ClientEvent::MemberJoined { id: got, .. } if *got == id)
    }
}

#[actix_rt::test]
async fn a_cut_connection_comes_back_as_the_same_member_on_its_seat_and_place() {
    let host = host_with(|c| c.resume_window = Duration::from_secs(30)).await;
    let proxy = Cutter::start(host.addr()).await;
    let mut observer = client(&host, "observer").await;
    let room = observer.welcome().room.clone();
    let (chair, at) = room
        .chairs
        .iter()
        .next()
        .map(|(id, c)| (id.clone(), c.position))
        .expect("the conference room has chairs");
    let mut o = actors::JoinOptions::new(proxy.url(), "sitter");
    o.start = world::Viewpoint::new(at + glam::Vec3::new(0.0, 0.0, 0.8), 0.0);
    let mut sitter = actors::join(o).await.expect("join through the proxy");
    let id = sitter.id();
    let outcome = sitter
        .acts()
        .act(world::objects::Intent::Sit {
            chair: Some(chair.clone()),
        })
        .await;
    assert!(
        matches!(outcome, Some(net::Outcome::Applied { .. })),
        "{outcome:?}"
    );
    until(&observer, "the sitter's state", |_| {
        updates_from(&observer, id) > 0
    })
    .await;
    let before = host
        .stats()
        .await
        .unwrap()
        .members
        .into_iter()
        .find(|m| m.id == id)
        .and_then(|m| m.state)
        .expect("the host knows where the sitter is");
    // Whatever the observer heard of the sitter so far is not the point.
    while observer
        .next_event(Duration::from_millis(50))
        .await
        .is_some()
    {}

    proxy.cut();
    let back = sitter
        .wait_for(Duration::from_secs(10), |e| {
            matches!(e, actors::ClientEvent::Reconnected { .. })
        })
        .await
        .expect("the client reconnects by itself");
    assert_eq!(back, actors::ClientEvent::Reconnected { id, resumed: true });
    let report = sitter.report();
    assert_eq!(report.reconnects, 1, "{report:#?}");
    assert_eq!(report.id, id);
    // Its seat and its place were kept...
    let late = client(&host, "late").await;
    assert_eq!(late.welcome().room.seat_of(id), Some(chair.as_str()));
    let member = late
        .welcome()
        .members
        .iter()
        .find(|m| m.id == id)
        .cloned()
        .expect("still a member");
    let after = member.state.expect("its place");
    assert!(
        (after.pos_world - before.pos_world).length() < 0.05,
        "{:?} then {:?}",
        before.pos_world,
        after.pos_world
    );
    // ...its updates flow again...
    let heard = updates_from(&observer, id);
    until(&observer, "the sitter's updates again", |_| {
        updates_from(&observer, id) > heard
    })
    .await;
    // ...and the others were told nothing: no leave, no join.
    assert_eq!(
        observer
            .wait_for(Duration::from_millis(300), about(id))
            .await,
        None,
        "the observer saw the sitter leave or join"
    );
    assert!(
        observer
            .report()
            .peers
            .iter()
            .any(|p| p.id == id && p.present)
    );
}

/// A raw hello with a resume token: the welcome.
async fn hello_with(
    host: &actors::Host,
    name: &str,
    resume: Option<String>,
) -> (Raw, net::Welcome) {
    let mut raw = Raw::connect(host, Encoding::Binary).await;
    let mut h = hello(name, Encoding::Binary);
    h.resume = resume;
    raw.send(&ClientMsg::Hello(h)).await;
    match raw.recv_skipping_pings().await {
        Recv::Msg(ServerMsg::Welcome(w)) => (raw, w),
        _ => panic!("no welcome"),
    }
}

#[actix_rt::test]
async fn after_the_resume_window_the_member_leaves_and_its_token_joins_afresh() {
    let host = host_with(|c| c.resume_window = Duration::from_millis(800)).await;
    let mut observer = client(&host, "observer").await;
    let (raw, first) = hello_with(&host, "gone", None).await;
    assert!(!first.resumed);
    assert_eq!(first.resume_token.len(), 32, "128 bits in hex");
    assert_eq!(first.resume_window_ms, 800);
    observer
        .wait_for(SOON, |e| {
            matches!(e, actors::ClientEvent::MemberJoined { .. })
        })
        .await
        .unwrap();
    // The connection drops without a goodbye.
    drop(raw);
    let t0 = Instant::now();
    let left = observer
        .wait_for(SOON, is_left(first.you))
        .await
        .expect("told once the window has passed");
    assert_eq!(
        left,
        actors::ClientEvent::MemberLeft {
            id: first.you,
            reason: LeaveReason::Disconnected
        }
    );
    assert!(
        t0.elapsed() >= Duration::from_millis(700),
        "{:?}",
        t0.elapsed()
    );
    // The spent membership's token is no error: a fresh member.
    let (_raw, again) = hello_with(&host, "gone", Some(first.resume_token.clone())).await;
    assert!(!again.resumed);
    assert_ne!(again.you, first.you);
    // A token nobody was given, likewise.
    let (_raw2, other) = hello_with(&host, "guess", Some("0".repeat(32))).await;
    assert!(!other.resumed);
}

#[actix_rt::test]
async fn resuming_while_the_old_connection_lives_takes_it_over() {
    let host = host().await;
    let mut observer = client(&host, "observer").await;
    let (mut old, first) = hello_with(&host, "twice", None).await;
    let (_new, second) = hello_with(&host, "ignored", Some(first.resume_token.clone())).await;
    assert!(second.resumed);
    assert_eq!(second.you, first.you);
    assert_eq!(
        second.name, "twice",
        "the membership's name, not the hello's"
    );
    assert_ne!(
        second.resume_token, first.resume_token,
        "a new token each welcome"
    );
    // The old connection is told and closed.
    loop {
        match old.recv().await {
            Recv::Msg(ServerMsg::Closing(c)) => {
                assert!(c.reason.contains("reconnected"), "{}", c.reason);
            }
            Recv::Msg(_) => {}
            Recv::Closed(_) => break,
        }
    }
    // Its end does not remove the member.
    assert_eq!(
        observer
            .wait_for(Duration::from_millis(500), is_left(first.you))
            .await,
        None
    );
    assert!(
        host.stats()
            .await
            .unwrap()
            .members
            .iter()
            .any(|m| m.id == first.you)
    );
}

#[actix_rt::test]
async fn a_walker_whose_connection_drops_stops_where_it_was_for_everyone() {
    let host = host_with(|c| c.resume_window = Duration::from_secs(30)).await;
    let mut observer = Raw::joined(&host, Encoding::Binary, "observer").await;
    let (mut walker, w) = hello_with(&host, "walker", None).await;
    let walking = world::AvatarState {
        time_us: 1_000,
        pos_world: glam::Vec3::new(0.0, 0.0, -1.0),
        velocity_world: glam::Vec3::new(1.0, 0.0, 0.0),
        motion: world::MotionState::Walking,
        ..world::AvatarState::default()
    };
    walker.send(&ClientMsg::State(walking)).await;
    // The observer hears it walk...
    loop {
        if let Recv::Msg(ServerMsg::State(s)) = observer.recv().await
            && s.id == w.you
        {
            assert_eq!(s.state.velocity_world.x, 1.0);
            break;
        }
    }
    tokio::time::sleep(Duration::from_millis(300)).await;
    // ...then its connection drops without a goodbye: held for a resume,
    // it is not carried on walking by its last state, in the host or in
    // anyone's drone. The others get it at rest where the host drew it.
    drop(walker);
    let rest = loop {
        match observer.recv().await {
            Recv::Msg(ServerMsg::State(s)) if s.id == w.you => break s.state,
            Recv::Msg(ServerMsg::MemberLeft(l)) => panic!("told it left: {l:?}"),
            Recv::Msg(_) => {}
            Recv::Closed(r) => panic!("closed: {r:?}"),
        }
    };
    assert_eq!(rest.velocity_world, glam::Vec3::ZERO, "{rest:?}");
    assert_eq!(rest.motion, world::MotionState::Still);
    assert!(rest.time_us > walking.time_us);
    assert!(
        rest.pos_world.x > 0.2 && rest.pos_world.x < 3.0,
        "it stops about where it had walked to: {:?}",
        rest.pos_world
    );
    // It stays there: a late joiner finds it at the same place.
    tokio::time::sleep(Duration::from_millis(500)).await;
    let late = client(&host, "late").await;
    let held = late
        .welcome()
        .members
        .iter()
        .find(|m| m.id == w.you)
        .and_then(|m| m.state)
        .expect("still a member, with its place");
    assert_eq!(held, rest);
}

/// A tmpfs of `mib` MiB mounted on a fresh folder (root only); unmounted
/// when dropped. `None`, said, where mounting is not allowed.
struct SmallDisk {
    dir: tempfile::TempDir,
}

impl SmallDisk {
    fn mount(mib: u32) -> Option<SmallDisk> {
        let dir = tempfile::tempdir().unwrap();
        let ok = std::process::Command::new("mount")
            .args(["-t", "tmpfs", "-o", &format!("size={mib}m"), "tmpfs"])
            .arg(dir.path())
            .status()
            .is_ok_and(|s| s.success());
        if !ok {
            let required = std::env::var("LIVINGSPACE_REQUIRE_DATA").is_ok_and(|v| v == "1");
            assert!(
                !required,
                "cannot mount a tmpfs (run as root); LIVINGSPACE_REQUIRE_DATA=1 needs it"
            );
            eprintln!("skipped: cannot mount a small tmpfs here (needs root)");
            return None;
        }
        Some(SmallDisk { dir })
    }
}

impl Drop for SmallDisk {
    fn drop(&mut self) {
        let _ = std::process::Command::new("umount")
            .arg("-l")
            .arg(self.dir.path())
            .status();
    }
}

#[actix_rt::test]
async fn a_full_disk_refuses_changes_with_a_reason_and_they_resume_when_space_returns() {
    use world::objects::{Intent, Refusal};
    let Some(disk) = SmallDisk::mount(4) else {
        return;
    };
    let data = disk.dir.path().join("data");
    let start = |data: std::path::PathBuf| host_with(move |c| c.data = Some(data));
    let host = start(data.clone()).await;
    let ada = client(&host, "ada").await;
    let bob = walker(&host, "bob", 1.0).await;
    // The disk all but full: a filler file takes what the store left.
    let filler = disk.dir.path().join("filler");
    let free = || {
        let out = std::process::Command::new("df")
            .args(["--output=avail", "-B1"])
            .arg(disk.dir.path())
            .output()
            .unwrap();
        String::from_utf8_lossy(&out.stdout)
            .lines()
            .nth(1)
            .and_then(|l| l.trim().parse::<u64>().ok())
            .unwrap()
    };
    let room = free().saturating_sub(64 * 1024);
    std::fs::write(&filler, vec![0u8; usize::try_from(room).unwrap()]).unwrap();
    let stroke = |i: usize| Intent::Stroke {
        board: "board".into(),
        // Long strokes (as many points as a stroke may have) fill it fast.
        points: (0..200)
            .map(|k| glam::Vec2::new(k as f32 / 200.0, (i % 50) as f32 / 50.0))
            .collect(),
        colour: [0, 0, 200],
        width: 0.01,
    };
    let mut acked = 0;
    let mut refused = 0;
    let mut i = 0;
    while refused < 3 {
        assert!(i < 2000, "the disk never filled ({acked} strokes kept)");
        match ada.acts().act(stroke(i)).await {
            Some(net::Outcome::Applied { .. }) => acked += 1,
            Some(net::Outcome::Refused { reason, message }) => {
                assert!(
                    matches!(reason, Refusal::StoreUnavailable(_)),
                    "stroke {i}: {reason:?} {message}"
                );
                assert!(message.contains("try again later"), "{message}");
                refused += 1;
            }
            // The board's slide is full: the next slide takes the rest.
            None => panic!("stroke {i} had no outcome"),
        }
        i += 1;
    }
    assert!(acked > 0, "nothing was kept before the disk filled");
    // Relaying went on: bob's walk still reaches ada.
    still_flowing(&ada, bob.id()).await;
    // Space back: strokes apply again.
    std::fs::remove_file(&filler).unwrap();
    let mut back = false;
    for _ in 0..20 {
        if matches!(
            ada.acts().act(stroke(i)).await,
            Some(net::Outcome::Applied { .. })
        ) {
            back = true;
            acked += 1;
            break;
        }
        i += 1;
        tokio::time::sleep(Duration::from_millis(100)).await;
    }
    assert!(back, "strokes were still refused after space returned");
    drop((ada, bob));
    host.shutdown("done").await;
    // Every acknowledged stroke is there after a restart.
    let host = start(data).await;
    let late = client(&host, "late").await;
    let kept: usize = late.welcome().room.boards["board"]
        .strokes
        .iter()
        .map(Vec::len)
        .sum();
    assert_eq!(kept, acked, "{acked} acknowledged, {kept} kept");
    println!(
        "{acked} strokes kept, {refused} refused with store_unavailable while the disk was full"
    );
}
