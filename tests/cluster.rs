//! A zone served by three `livingspace host` processes over a real
//! nats-server (docs/cluster.md): clients on different hosts see each other
//! move, a late joiner's welcome lists members of every host, and when one
//! host is killed its members' departure reaches the others within the
//! cluster's heartbeat timeout; shared-object changes from every host come
//! to every member in one order through the zone's log, a contested chair
//! goes to the same sitter everywhere, and a host started later holds the
//! same room.

mod common;

use std::time::{Duration, Instant};

use actors::ChangeSeen;
use actors::{ClientHandle, JoinOptions};
use common::is_left;
use common::nats::nats_server;
use common::process::{Proc, http, start_host};
use common::spectral::{balance_db, listening, power, record, talking};
use glam::{Vec2, Vec3};
use net::Outcome;
use world::objects::{Intent, SlideTo};
use world::{Driver, Viewpoint};

/// The hosts' `--cluster-timeout`.
const TIMEOUT_S: f64 = 2.0;

fn cluster_host(nats: &str, id: &str) -> (Proc, String) {
    timed_host(nats, id, &[])
}

/// [`cluster_host`] holding dropped members for `window_s`.
fn windowed_host(nats: &str, id: &str, window_s: f64) -> (Proc, String) {
    timed_host(nats, id, &["--resume-window", &window_s.to_string()])
}

/// A host with the test's timeout and heartbeat, and `extra` besides.
fn timed_host(nats: &str, id: &str, extra: &[&str]) -> (Proc, String) {
    let timeout = TIMEOUT_S.to_string();
    let mut args = vec!["--cluster-timeout", &timeout, "--heartbeat", "0.2"];
    args.extend_from_slice(extra);
    cluster_host_with(nats, id, &args)
}

/// A host of the cluster at `nats` named `id`, with these flags besides.
fn cluster_host_with(nats: &str, id: &str, extra: &[&str]) -> (Proc, String) {
    let mut args = vec!["--cluster", nats, "--host-id", id];
    args.extend_from_slice(extra);
    start_host(&args)
}

/// A member of `url` that sits on `chair` (acknowledged) and does not
/// reconnect when its host goes.
async fn seated_for_good(url: &str, name: &str, chair: &str) -> ClientHandle {
    let mut o = JoinOptions::new(url.to_string(), name);
    o.reconnect = false;
    common::seated(o, chair).await
}

async fn walker(url: &str, name: &str, x: f32) -> ClientHandle {
    let mut o = JoinOptions::new(url.to_string(), name);
    o.driver = Driver::Circle {
        radius: 1.0,
        speed: 1.0,
    };
    o.start = Viewpoint::new(glam::Vec3::new(x, 0.0, 0.0), 0.0);
    actors::join(o).await.expect("join")
}

/// What `watcher` has seen of `peer`: updates and the last position.
fn seen(watcher: &ClientHandle, peer: u64) -> (u64, Option<[f32; 3]>) {
    watcher
        .report()
        .peers
        .iter()
        .find(|p| p.id == peer)
        .map_or((0, None), |p| (p.updates_received, p.last_position))
}

async fn until(what: &str, secs: u64, pred: impl Fn() -> bool) {
    let deadline = Instant::now() + Duration::from_secs(secs);
    while !pred() {
        assert!(Instant::now() < deadline, "timed out waiting for {what}");
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
}

#[actix_rt::test]
async fn three_hosts_serve_one_zone_and_a_killed_hosts_members_leave_in_time() {
    let Some(nats) = nats_server() else { return };
    let (_h1, u1) = cluster_host(&nats.url, "h1");
    let (_h2, u2) = cluster_host(&nats.url, "h2");
    let (mut h3, u3) = cluster_host(&nats.url, "h3");

    // One walker per host, each circling its own spot.
    let spots = [0.0f32, 4.0, -4.0];
    let ada = walker(&u1, "ada", spots[0]).await;
    let bob = walker(&u2, "bob", spots[1]).await;
    let cy = walker(&u3, "cy", spots[2]).await;
    let clients = [&ada, &bob, &cy];
    let ids: Vec<u64> = clients.iter().map(|c| c.id()).collect();
    // Ids come from each host's own reserved block: no two alike.
    assert!(
        ids[0] != ids[1] && ids[1] != ids[2] && ids[0] != ids[2],
        "{ids:?}"
    );

    // Everyone sees everyone else move, where they really are.
    for (i, watcher) in clients.iter().enumerate() {
        for (j, peer) in ids.iter().enumerate() {
            if i == j {
                continue;
            }
            until(&format!("client {i} to see client {j} move"), 10, || {
                seen(watcher, *peer).0 >= 5
            })
            .await;
            let (n0, p0) = seen(watcher, *peer);
            until(&format!("client {i} to keep seeing client {j}"), 5, || {
                seen(watcher, *peer).0 >= n0 + 3
            })
            .await;
            let (_, p1) = seen(watcher, *peer);
            let (p0, p1) = (p0.unwrap(), p1.unwrap());
            assert_ne!(p0, p1, "client {j} seen moving by client {i}");
            // On its circle of radius 1 (the circle's centre is a metre to
            // the walker's left of where it started).
            let start = Viewpoint::new(glam::Vec3::new(spots[j], 0.0, 0.0), 0.0);
            let centre = start.pos_world + start.left();
            let r = glam::Vec2::new(p1[0] - centre.x, p1[2] - centre.z).length();
            assert!(
                (0.5..1.5).contains(&r),
                "client {j} seen {r} m from its circle's centre"
            );
        }
    }

    // A late joiner's welcome lists the members of every host, with states.
    let dan = walker(&u1, "dan", 1.0).await;
    let listed = &dan.welcome().members;
    for id in &ids {
        let m = listed
            .iter()
            .find(|m| m.id == *id)
            .unwrap_or_else(|| panic!("the welcome lists {id}: {listed:?}"));
        assert!(m.state.is_some(), "{m:?}");
    }
    // Names are unique across hosts.
    let clash = actors::join(JoinOptions::new(u2.clone(), "cy")).await;
    assert!(clash.is_err(), "a second 'cy' on another host was admitted");

    // SIGKILL the third host: its member's departure reaches the others
    // within the timeout (hosts look for silence every 50 ms).
    let killed = Instant::now();
    h3.child.kill().unwrap();
    let mut ada = ada;
    let mut bob = bob;
    for (name, c) in [("ada", &mut ada), ("bob", &mut bob)] {
        let left = c
            .wait_for(Duration::from_secs_f64(TIMEOUT_S + 2.0), is_left(ids[2]))
            .await;
        let after = killed.elapsed().as_secs_f64();
        assert!(left.is_some(), "{name} was not told that cy left");
        eprintln!(
            "{name} told of cy's departure {after:.2} s after SIGKILL (timeout {TIMEOUT_S} s)"
        );
        assert!(after <= TIMEOUT_S + 0.3, "{name} told after {after:.2} s");
    }
    drop(cy);
    // The two hosts left go on serving each other's members.
    let (n, _) = seen(&ada, ids[1]);
    until("ada to keep seeing bob", 5, || {
        seen(&ada, ids[1]).0 >= n + 3
    })
    .await;
    let (n, _) = seen(&bob, ids[0]);
    until("bob to keep seeing ada", 5, || {
        seen(&bob, ids[0]).0 >= n + 3
    })
    .await;
}

async fn standing(url: &str, name: &str, at: Viewpoint) -> ClientHandle {
    let mut o = JoinOptions::new(url.to_string(), name);
    o.driver = Driver::Still;
    o.start = at;
    actors::join(o).await.expect("join")
}

fn stroke(y: f32) -> Intent {
    Intent::Stroke {
        board: "board".into(),
        points: vec![Vec2::new(0.1, y), Vec2::new(0.9, y)],
        colour: [0, 0, 255],
        width: 0.01,
    }
}

fn changes(c: &ClientHandle) -> Vec<ChangeSeen> {
    c.report().changes_seen
}

fn applied(got: &Option<Outcome>) -> bool {
    matches!(got, Some(Outcome::Applied { .. }))
}

#[actix_rt::test]
async fn shared_objects_change_in_one_order_on_every_host_and_a_late_host_sees_the_same_room() {
    let Some(nats) = nats_server() else { return };
    // Snapshots every 7 entries, so that the late host (after 15 or 16)
    // loads one and replays the rest. A dead host's sitter keeps its seat
    // for the resume window (a second here) before it is stood up.
    let log_host = |id| {
        cluster_host_with(
            &nats.url,
            id,
            &[
                "--cluster-timeout",
                &TIMEOUT_S.to_string(),
                "--snapshot-every",
                "7",
                "--resume-window",
                "1",
            ],
        )
    };
    let (h1, u1) = log_host("h1");
    let (mut h2, u2) = log_host("h2");
    let room = world::scene::conference_room();
    let chair = room.chairs["chair2"].position;
    let at = Viewpoint::new(chair + Vec3::Z * 0.6, std::f32::consts::PI);
    let ada = standing(&u1, "ada", at).await;
    let bob = standing(&u2, "bob", at).await;
    until("the hosts to see each other's members placed", 10, || {
        seen(&ada, bob.id()).1.is_some() && seen(&bob, ada.id()).1.is_some()
    })
    .await;

    // Strokes and slide changes from both hosts at once: every one
    // acknowledged, and both members told of all twelve in one order.
    let (a, b) = (ada.acts(), bob.acts());
    let work = |acts: actors::Acts, base: f32| async move {
        for i in 0..6u8 {
            let intent = if i % 3 == 2 {
                Intent::Slide {
                    board: "board".into(),
                    to: SlideTo::Next,
                }
            } else {
                stroke(base + f32::from(i) * 0.02)
            };
            let got = acts.act(intent).await;
            assert!(applied(&got), "{got:?}");
        }
    };
    tokio::join!(work(a.clone(), 0.2), work(b.clone(), 0.6));
    until("both members to be told of all twelve changes", 10, || {
        changes(&ada).len() >= 12 && changes(&bob).len() >= 12
    })
    .await;
    let order = changes(&ada);
    assert_eq!(order.len(), 12, "{order:?}");
    assert_eq!(changes(&bob), order, "both members saw one order");
    let by = |id| order.iter().filter(|c| c.who == id).count();
    assert_eq!((by(ada.id()), by(bob.id())), (6, 6), "{order:?}");
    assert_eq!(a.room(), b.room(), "the two hosts' rooms went one way");

    // Two sitters, one chair, on two hosts at once: exactly one sits, the
    // same one everywhere.
    let sit = Intent::Sit {
        chair: Some("chair2".into()),
    };
    let (x, y) = tokio::join!(a.act(sit.clone()), b.act(sit.clone()));
    assert!(
        applied(&x) != applied(&y),
        "one of the two sits: {x:?} {y:?}"
    );
    let sitter = if applied(&x) { ada.id() } else { bob.id() };
    until("both rooms to seat the one sitter", 5, || {
        a.room().seat_of(sitter) == Some("chair2") && b.room().seat_of(sitter) == Some("chair2")
    })
    .await;
    assert_eq!(a.room(), b.room());

    // One more acknowledged change from bob's host, then that host dies:
    // the change stays, and bob, if he sat, is stood up by the host left
    // once the resume window has passed without him.
    let got = b.act(stroke(0.9)).await;
    assert!(applied(&got), "{got:?}");
    // The snapshot after entry 14 is written by that entry's host (either),
    // after the entry's turn and apart from the acks: 20-80 ms after this
    // ack in ten runs at load average 16 (h2's in four), and a host killed
    // before it is stored leaves the late host the one after entry 7. Only
    // once it is stored (and the log trimmed below it) does h2 die.
    until("the snapshot after entry 14 to be stored", 10, || {
        [&h1, &h2].iter().any(|h| {
            h.stderr
                .lock()
                .unwrap()
                .lines()
                .any(|l| l.contains("trimmed the zone's log") && l.contains("snapshot=14"))
        })
    })
    .await;
    h2.child.kill().unwrap();
    let mut ada = ada;
    let left = ada
        .wait_for(Duration::from_secs_f64(TIMEOUT_S + 3.0), is_left(bob.id()))
        .await;
    assert!(left.is_some(), "ada was not told that bob's host died");
    drop(bob);
    until("the dead host's sitter to be stood up", 5, || {
        a.room().seat_of(sitter) == (sitter == ada.id()).then_some("chair2")
    })
    .await;

    // A host started after all this loads the latest snapshot, replays the
    // log after it, and its member's room is ada's.
    let (h3, u3) = log_host("h3");
    let cy = standing(&u3, "cy", Viewpoint::new(Vec3::new(0.0, 0.0, 2.0), 0.0)).await;
    let c = cy.acts();
    assert_eq!(c.room(), a.room(), "the late host's room is everyone's");
    assert_eq!(
        c.room().boards["board"]
            .strokes
            .iter()
            .map(Vec::len)
            .sum::<usize>(),
        9
    );
    let caught = h3.stderr.lock().unwrap().clone();
    let line = caught
        .lines()
        .find(|l| l.contains("room caught up"))
        .unwrap_or_else(|| panic!("the late host says how it caught up: {caught}"));
    assert!(
        line.contains("from_snapshot=14") && !line.contains("replayed=0"),
        "the late host started from the snapshot after entry 14 and replayed the rest: {line}"
    );

    // And it takes part: its member's change reaches ada in the same turn.
    let got = c.act(stroke(0.3)).await;
    assert!(applied(&got), "{got:?}");
    until("ada to be told of cy's stroke", 5, || {
        changes(&ada).last().is_some_and(|l| l.who == cy.id())
    })
    .await;
    until("the rooms to match", 5, || a.room() == c.room()).await;
}

/// Joins `url` standing still at (x, 0, z) facing `heading`.
fn placed(url: &str, name: &str, x: f32, z: f32, heading: f32) -> JoinOptions {
    let mut o = JoinOptions::new(url.to_string(), name);
    o.driver = Driver::Still;
    o.start = Viewpoint::new(Vec3::new(x, 0.0, z), heading);
    o
}

async fn voice_counters(url: &str) -> actors::VoiceCounters {
    load::host_stats(url).await.expect("GET /stats").voice
}

#[actix_rt::test]
async fn a_listener_hears_a_talker_of_another_host_on_the_side_it_stands() {
    let Some(nats) = nats_server() else { return };
    let (_h1, u1) = cluster_host(&nats.url, "h1");
    let (_h2, u2) = cluster_host(&nats.url, "h2");
    // Two listeners on h2, at the origin and behind it, facing +Z: +X is
    // their left. A talker on h1 at the listener's left (440 Hz), one on
    // h2 at its right (660 Hz).
    let (lo, tap) = listening(placed(&u2, "listener", 0.0, 0.0, 0.0));
    let listener = actors::join(lo).await.unwrap();
    let (lo, _second_tap) = listening(placed(&u2, "second", 0.0, -1.5, 0.0));
    let second = actors::join(lo).await.unwrap();
    let a = actors::join(talking(placed(&u1, "a440", 2.0, 0.0, 0.0), 440.0))
        .await
        .unwrap();
    let b = actors::join(talking(placed(&u2, "b660", -2.0, 0.0, 0.0), 660.0))
        .await
        .unwrap();
    let heard = |c: &ClientHandle, id| c.report().voice.speakers.iter().any(|s| s.id == id);
    until("the listener to hear both talkers", 15, || {
        heard(&listener, a.id()) && heard(&listener, b.id())
    })
    .await;
    until(
        "the second listener to hear the other host's talker",
        5,
        || heard(&second, a.id()),
    )
    .await;

    let got = record(&tap, Duration::from_millis(600)).await;
    assert!(got.len() >= 2 * 960 * 20, "{} samples in 600 ms", got.len());
    let (a_left, b_left) = (balance_db(&got, 440.0), balance_db(&got, 660.0));
    println!(
        "heard on h2: the h1 talker (440 Hz) {a_left:+.1} dB left, the h2 talker (660 Hz) {b_left:+.1} dB left"
    );
    assert!(
        a_left >= 6.0,
        "the other host's talker should be on the left: {a_left:.1} dB"
    );
    assert!(
        b_left <= -6.0,
        "this host's talker should be on the right: {b_left:.1} dB"
    );

    // Each of a's frames crossed the bus once, for both of h2's listeners
    // (and b's once the other way). h2 is read first: h1, read after, has
    // put on at least as many as h2 took off, and not many more (the
    // frames of the moment between the two reads).
    let s2 = voice_counters(&u2).await;
    let s1 = voice_counters(&u1).await;
    println!(
        "h1: {} frames in from its talker, {} put on the bus; h2: {} taken off it, {} in from its own talker, {} mixes out",
        s1.frames_in, s1.bus_frames_out, s2.bus_frames_in, s2.frames_in, s2.frames_out
    );
    assert_eq!(
        s1.bus_frames_out, s1.frames_in,
        "h1 put each frame on the bus once"
    );
    assert_eq!(
        s2.bus_frames_out, s2.frames_in,
        "h2 put each frame on the bus once"
    );
    assert!(s1.bus_frames_out >= 30, "{s1:?}");
    assert!(
        s2.bus_frames_in <= s1.bus_frames_out && s2.bus_frames_in + 50 >= s1.bus_frames_out,
        "h2 took each of h1's frames off the bus once: {s2:?} {s1:?}"
    );
}

/// A door in front of a host that shuts every connection at once until it
/// is opened to a host, then passes them through: a fallback host that
/// cannot be reached for a while, or one URL in front of hosts that are
/// replaced (a load balancer), opened to a host started later.
struct Gate {
    addr: std::net::SocketAddr,
    to: std::sync::Arc<std::sync::Mutex<Option<std::net::SocketAddr>>>,
}

impl Gate {
    async fn closed() -> Gate {
        let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await.unwrap();
        let addr = listener.local_addr().unwrap();
        let to = std::sync::Arc::new(std::sync::Mutex::new(None));
        let target = to.clone();
        tokio::spawn(async move {
            while let Ok((mut inbound, _)) = listener.accept().await {
                let Some(to) = *target.lock().unwrap() else {
                    continue; // dropped: closed at once
                };
                tokio::spawn(async move {
                    if let Ok(mut outbound) = tokio::net::TcpStream::connect(to).await {
                        let _ = tokio::io::copy_bidirectional(&mut inbound, &mut outbound).await;
                    }
                });
            }
        });
        Gate { addr, to }
    }

    fn url(&self) -> String {
        format!("ws://{}/ws", self.addr)
    }

    /// From now on, connections pass through to the host at `url`.
    fn open_to(&self, url: &str) {
        let to = url
            .trim_start_matches("ws://")
            .trim_end_matches("/ws")
            .parse()
            .unwrap();
        *self.to.lock().unwrap() = Some(to);
    }
}

/// Joins `url` standing by `chair`, with `fallback` hosts, sits and draws a
/// stroke (both acknowledged).
async fn sitter(url: &str, fallback: String, name: &str, chair: &str, y: f32) -> ClientHandle {
    sitter_wearing(url, fallback, name, chair, y, None).await
}

/// [`sitter`], wearing the avatar file `avatar`.
async fn sitter_wearing(
    url: &str,
    fallback: String,
    name: &str,
    chair: &str,
    y: f32,
    avatar: Option<Vec<u8>>,
) -> ClientHandle {
    let room = world::scene::conference_room();
    let at = room.chairs[chair].position;
    let mut o = JoinOptions::new(url.to_string(), name);
    o.fallback = vec![fallback];
    o.avatar = avatar;
    o.start = Viewpoint::new(at + Vec3::Z * 0.6, std::f32::consts::PI);
    let c = actors::join(o).await.expect("join");
    let acts = c.acts();
    let sat = acts
        .act(Intent::Sit {
            chair: Some(chair.into()),
        })
        .await;
    assert!(applied(&sat), "{name} sits: {sat:?}");
    let drew = acts.act(stroke(y)).await;
    assert!(applied(&drew), "{name} draws: {drew:?}");
    c
}

/// Waits for `c` to reconnect and checks that it came back as member `id`,
/// resumed (`what` says who and where, for the messages).
async fn back_as(c: &mut ClientHandle, id: u64, within: Duration, what: &str) {
    let back = c
        .wait_for(within, |e| {
            matches!(e, actors::ClientEvent::Reconnected { .. })
        })
        .await
        .unwrap_or_else(|| panic!("{what}: no reconnection within {within:?}"));
    assert_eq!(
        back,
        actors::ClientEvent::Reconnected { id, resumed: true },
        "{what}: back with the same avatar id, resumed"
    );
}

/// The members `c`'s welcome listed: ids and names.
fn listed(c: &ClientHandle) -> Vec<(u64, String)> {
    c.welcome()
        .members
        .iter()
        .map(|m| (m.id, m.name.clone()))
        .collect()
}

fn strokes_by(room: &world::objects::Room, id: u64) -> usize {
    room.boards["board"]
        .strokes
        .iter()
        .flatten()
        .filter(|s| s.author == id)
        .count()
}

#[actix_rt::test]
async fn a_killed_hosts_members_resume_on_another_host_with_their_identity_seat_and_strokes() {
    let Some(nats) = nats_server() else { return };
    let (mut h1, u1) = cluster_host(&nats.url, "h1");
    let (_h2, u2) = cluster_host(&nats.url, "h2");
    let (_h3, u3) = cluster_host(&nats.url, "h3");
    let mut cy = standing(&u3, "cy", Viewpoint::new(Vec3::new(0.0, 0.0, 3.0), 0.0)).await;
    // Two members of h1, each sitting and with a stroke drawn: ada falls
    // back on h2 at once; bo's fallback (h2 too) cannot be reached until
    // h3 has told cy that bo left. bo wears his own avatar (when the test
    // data is there): a hello with a file is checked before it is parsed,
    // and h2, holding bo as its orphan, must not refuse him his own name.
    let gate = Gate::closed().await;
    let file = world::testdata::require("hanim_x3d/BoxMan.x3d").map(|p| std::fs::read(p).unwrap());
    let mut ada = sitter(&u1, u2.clone(), "ada", "chair1", 0.2).await;
    let mut bo = sitter_wearing(&u1, gate.url(), "bo", "chair2", 0.4, file).await;
    let (ada_id, bo_id) = (ada.id(), bo.id());
    let c = cy.acts();
    until("cy to see both strokes and seats", 10, || {
        let room = c.room();
        strokes_by(&room, ada_id) == 1
            && strokes_by(&room, bo_id) == 1
            && room.seat_of(ada_id) == Some("chair1")
            && room.seat_of(bo_id) == Some("chair2")
    })
    .await;
    while cy.next_event(Duration::from_millis(50)).await.is_some() {}

    let killed = Instant::now();
    h1.child.kill().unwrap();
    back_as(&mut ada, ada_id, Duration::from_secs(5), "ada on h2").await;
    eprintln!(
        "ada back on h2 {:.2} s after SIGKILL",
        killed.elapsed().as_secs_f64()
    );
    assert_eq!(ada.report().host, u2, "ada is on h2 now");
    // cy is told that bo left within the cluster's timeout...
    let left = cy
        .wait_for(Duration::from_secs_f64(TIMEOUT_S + 2.0), is_left(bo_id))
        .await;
    let after = killed.elapsed().as_secs_f64();
    assert!(left.is_some(), "cy was not told that bo left");
    eprintln!("cy told of bo's departure {after:.2} s after SIGKILL (timeout {TIMEOUT_S} s)");
    assert!(after <= TIMEOUT_S + 0.3, "cy told after {after:.2} s");
    // ...and then, once bo reaches h2, sees the same member come back.
    gate.open_to(&u2);
    back_as(
        &mut bo,
        bo_id,
        Duration::from_secs(8),
        "bo through the gate to h2",
    )
    .await;
    let mut seen = Vec::new();
    let joined = cy
        .wait_for(
            Duration::from_secs(5),
            |e| matches!(e, actors::ClientEvent::MemberJoined { name, .. } if name == "bo"),
        )
        .await;
    seen.extend(joined.clone());
    assert!(
        matches!(joined, Some(actors::ClientEvent::MemberJoined { id, .. }) if id == bo_id),
        "cy sees bo back as the same member: {joined:?}"
    );
    // cy was never told ada left or joined: to cy she never went away.
    while let Some(e) = cy.next_event(Duration::from_millis(300)).await {
        seen.push(e);
    }
    assert!(
        !seen.iter().any(|e| matches!(e,
            actors::ClientEvent::MemberLeft { id, .. } | actors::ClientEvent::MemberJoined { id, .. }
                if *id == ada_id)),
        "cy heard nothing of ada: {seen:?}"
    );
    // Both kept their seats and their strokes, on every host left.
    let late = standing(&u2, "late", Viewpoint::new(Vec3::new(0.0, 0.0, 2.0), 0.0)).await;
    for (who, room) in [
        ("cy", c.room()),
        ("late (h2)", late.welcome().room.clone()),
        ("ada", ada.acts().room()),
        ("bo", bo.acts().room()),
    ] {
        assert_eq!(room.seat_of(ada_id), Some("chair1"), "{who}'s room");
        assert_eq!(room.seat_of(bo_id), Some("chair2"), "{who}'s room");
        assert_eq!(strokes_by(&room, ada_id), 1, "{who}'s room");
        assert_eq!(strokes_by(&room, bo_id), 1, "{who}'s room");
    }
    let names = listed(&late);
    for (id, name) in [(ada_id, "ada"), (bo_id, "bo")] {
        assert!(
            names.contains(&(id, name.to_string())),
            "h2 lists {name} once, as {id}: {names:?}"
        );
    }
    assert_eq!(names.len(), 3, "{names:?}");
    // And they take part from there: a stroke of ada's reaches cy.
    let got = ada.acts().act(stroke(0.6)).await;
    assert!(applied(&got), "{got:?}");
    until("cy to see ada's new stroke", 5, || {
        strokes_by(&c.room(), ada_id) == 2
    })
    .await;
}

#[actix_rt::test]
async fn a_member_of_a_dead_host_resumes_on_a_host_started_after_it_died() {
    let Some(nats) = nats_server() else { return };
    // A window the test outlasts, to see that the host that held ada as
    // an orphan lets her go rather than stand her up at its end.
    const WINDOW_S: f64 = 15.0;
    let with_window = |id: &str| windowed_host(&nats.url, id, WINDOW_S);
    let (mut h1, u1) = with_window("h1");
    let (_h2, u2) = with_window("h2");
    let mut bob = standing(&u2, "bob", Viewpoint::new(Vec3::new(0.0, 0.0, 3.0), 0.0)).await;
    // ada's only fallback is one URL in front of replaceable hosts, which
    // leads nowhere until the host that replaces h1 is up.
    let gate = Gate::closed().await;
    // She wears her own avatar when the test data is there.
    let file = world::testdata::require("hanim_x3d/BoxMan.x3d").map(|p| std::fs::read(p).unwrap());
    let hash = file.as_deref().map(actors::content_hash);
    let mut ada = sitter_wearing(&u1, gate.url(), "ada", "chair1", 0.2, file.clone()).await;
    let ada_id = ada.id();
    let b = bob.acts();
    until("bob to see ada's stroke and seat", 10, || {
        let room = b.room();
        strokes_by(&room, ada_id) == 1 && room.seat_of(ada_id) == Some("chair1")
    })
    .await;
    while bob.next_event(Duration::from_millis(50)).await.is_some() {}

    let killed = Instant::now();
    h1.child.kill().unwrap();
    let left = bob
        .wait_for(Duration::from_secs_f64(TIMEOUT_S + 2.0), is_left(ada_id))
        .await;
    assert!(left.is_some(), "bob was not told that ada left");
    // h2 holds her for the window, name and all.
    let clash = actors::join(JoinOptions::new(u2.clone(), "Ada")).await;
    assert!(
        matches!(&clash, Err(e) if e.to_string().contains("taken")),
        "a new 'Ada' on the host holding ada: {:?}",
        clash.as_ref().map(|c| c.id())
    );
    // h3 starts after h2 has noticed: it never heard of ada.
    let (_h3, u3) = with_window("h3");
    let h3_up = killed.elapsed().as_secs_f64();
    gate.open_to(&u3);
    back_as(&mut ada, ada_id, Duration::from_secs(20), "ada on h3").await;
    eprintln!(
        "ada back on h3 {:.2} s after SIGKILL (h3 up at {h3_up:.2} s)",
        killed.elapsed().as_secs_f64()
    );
    let report = ada.report();
    assert_eq!(report.host, gate.url());
    assert_eq!((report.id, report.name.as_str()), (ada_id, "ada"));
    assert!(
        !report.errors.iter().any(|e| e.contains("joined afresh")),
        "{:?}",
        report.errors
    );
    let room = ada.acts().room();
    assert_eq!(room.seat_of(ada_id), Some("chair1"), "ada's welcome on h3");
    assert_eq!(strokes_by(&room, ada_id), 1, "ada's welcome on h3");
    // bob sees the same member come back, and her pilot's next state.
    let joined = bob
        .wait_for(Duration::from_secs(5), |e| {
            matches!(e, actors::ClientEvent::MemberJoined { .. })
        })
        .await;
    assert_eq!(
        joined,
        Some(actors::ClientEvent::MemberJoined {
            id: ada_id,
            name: "ada".into()
        }),
        "bob sees ada back as the same member"
    );
    until("bob to see a state of ada's from h3", 10, || {
        seen(&bob, ada_id).0 >= 1
    })
    .await;
    let chair = world::scene::conference_room().chairs["chair1"].position;
    let at = Vec3::from(seen(&bob, ada_id).1.unwrap());
    assert!(
        (at - (chair + Vec3::Z * 0.6)).length() < 0.1,
        "bob sees ada where her pilot is: {at}"
    );
    // A member of h3 lists her once, under her name, on her seat.
    let late = standing(&u3, "late", Viewpoint::new(Vec3::new(0.0, 0.0, 2.0), 0.0)).await;
    let names = listed(&late);
    assert!(names.contains(&(ada_id, "ada".into())), "{names:?}");
    assert_eq!(
        names.iter().filter(|(_, n)| n == "ada").count(),
        1,
        "{names:?}"
    );
    assert_eq!(late.welcome().room.seat_of(ada_id), Some("chair1"));
    // In her own avatar, which h3 serves though it never saw her join.
    let listed_ada = late
        .welcome()
        .members
        .iter()
        .find(|m| m.id == ada_id)
        .cloned();
    assert_eq!(
        listed_ada.and_then(|m| m.avatar),
        hash,
        "what h3 says ada wears"
    );
    if let (Some(file), Some(hash)) = (file, &hash) {
        let url = format!(
            "{}/avatars/{hash}",
            u3.replace("ws://", "http://").replace("/ws", "")
        );
        let (status, body) = tokio::task::spawn_blocking(move || fetch(&url))
            .await
            .unwrap();
        assert_eq!(status, 200);
        assert!(body == file, "h3 serves ada's file byte for byte");
    }
    // She takes part from there: a stroke of hers reaches bob.
    let got = ada.acts().act(stroke(0.6)).await;
    assert!(applied(&got), "{got:?}");
    until("bob to see ada's new stroke", 5, || {
        strokes_by(&b.room(), ada_id) == 2
    })
    .await;
    // Past the window h2 held her for as an orphan: nobody stood her up.
    let window_end = Duration::from_secs_f64(TIMEOUT_S + WINDOW_S + 1.0);
    tokio::time::sleep(window_end.saturating_sub(killed.elapsed())).await;
    let l = late.acts();
    for (who, room) in [
        ("bob", b.room()),
        ("late", l.room()),
        ("ada", ada.acts().room()),
    ] {
        assert_eq!(
            room.seat_of(ada_id),
            Some("chair1"),
            "{who}'s room after the window"
        );
    }
    let mut stray = Vec::new();
    while let Some(e) = bob.next_event(Duration::from_millis(100)).await {
        if is_left(ada_id)(&e) {
            stray.push(e);
        }
    }
    assert!(stray.is_empty(), "bob was told ada left again: {stray:?}");
}

#[actix_rt::test]
async fn a_token_whose_host_died_alone_joins_afresh_on_a_later_host_and_frees_its_seat() {
    let Some(nats) = nats_server() else { return };
    let (mut h1, u1) = cluster_host(&nats.url, "h1");
    let ada = seated_for_good(&u1, "ada", "chair1").await;
    let (ada_id, token) = (ada.id(), ada.welcome().resume_token.clone());
    // eve sits too, and never comes back.
    let eve = seated_for_good(&u1, "eve", "chair2").await;
    let eve_id = eve.id();
    // h1 dies with nobody to notice; h2 starts later on the same zone.
    h1.child.kill().unwrap();
    drop((ada, eve));
    let (_h2, u2) = cluster_host(&nats.url, "h2");
    // cy, at once, finds both chairs taken in h2's room.
    let cy = standing(&u2, "cy", Viewpoint::new(Vec3::ZERO, 0.0)).await;
    let seats = &cy.welcome().room;
    assert_eq!(
        (seats.seat_of(ada_id), seats.seat_of(eve_id)),
        (Some("chair1"), Some("chair2"))
    );
    let got = resume_at(&u2, &token).await;
    assert_eq!(got, Ok(false), "the token joins afresh, with no error");
    // Nobody holds ada: the chair she held is free again.
    let c = cy.acts();
    until("chair1 to be free", 10, || {
        c.room().seat_of(ada_id).is_none()
    })
    .await;
    // eve's record is one nobody holds: h2 forgets it and frees her chair
    // once it has heard the bus long enough to know no live host holds her.
    until("chair2 to be free", 15, || {
        c.room().seat_of(eve_id).is_none()
    })
    .await;
}

#[actix_rt::test]
async fn a_dead_hosts_orphan_keeps_its_name_on_a_late_host_and_is_stood_up_there_when_its_holder_dies_too()
 {
    let Some(nats) = nats_server() else { return };
    const WINDOW_S: f64 = 6.0;
    let with_window = |id: &str| windowed_host(&nats.url, id, WINDOW_S);
    let (mut h1, u1) = with_window("h1");
    let (mut h2, u2) = with_window("h2");
    let mut bob = standing(&u2, "bob", Viewpoint::new(Vec3::new(0.0, 0.0, 3.0), 0.0)).await;
    let ada = seated_for_good(&u1, "ada", "chair1").await;
    let ada_id = ada.id();
    let b = bob.acts();
    until("bob to see ada sit", 10, || {
        b.room().seat_of(ada_id) == Some("chair1")
    })
    .await;
    while bob.next_event(Duration::from_millis(50)).await.is_some() {}

    // h1 dies; h2 holds ada as its orphan for the window.
    let killed = Instant::now();
    h1.child.kill().unwrap();
    drop(ada);
    let left = bob
        .wait_for(Duration::from_secs_f64(TIMEOUT_S + 2.0), is_left(ada_id))
        .await;
    assert!(left.is_some(), "bob was not told that ada left");
    // h3 starts after h2 noticed: it never heard of ada, but her record
    // says she may come back, so her name is hers there too.
    let (_h3, u3) = with_window("h3");
    let clash = actors::join(JoinOptions::new(u3.clone(), "ADA")).await;
    assert!(
        matches!(&clash, Err(e) if e.to_string().contains("taken")),
        "a new 'ADA' on a host started after ada's died: {:?}",
        clash.as_ref().map(|c| c.id())
    );
    // Then h2, the only host that held her, dies too, within the window.
    drop(bob);
    h2.child.kill().unwrap();
    let h2_killed = killed.elapsed().as_secs_f64();
    assert!(h2_killed < WINDOW_S, "h2 died within the window");
    let cy = standing(&u3, "cy", Viewpoint::new(Vec3::new(0.0, 0.0, 2.0), 0.0)).await;
    assert_eq!(
        cy.welcome().room.seat_of(ada_id),
        Some("chair1"),
        "her seat is kept while she may come back"
    );
    // Past the window, h3 — the first host left, which never held her —
    // stands her up and gives her name back.
    let c = cy.acts();
    until("h3 to free ada's chair", 30, || {
        c.room().seat_of(ada_id).is_none()
    })
    .await;
    let freed = killed.elapsed().as_secs_f64();
    eprintln!(
        "ada's chair freed {freed:.2} s after h1's SIGKILL (h2 killed at {h2_killed:.2} s, window {WINDOW_S} s)"
    );
    assert!(
        freed >= TIMEOUT_S + WINDOW_S - 0.5,
        "freed at {freed:.2} s, before her window was over"
    );
    let again = actors::join(JoinOptions::new(u3.clone(), "Ada")).await;
    assert!(again.is_ok(), "the name is free again: {:?}", again.err());
}

/// Says a hello with `resume` at `url` and returns the welcome's `resumed`
/// or the rejection's message.
async fn resume_at(url: &str, resume: &str) -> Result<bool, String> {
    use futures_util::{SinkExt, StreamExt};
    use tokio_tungstenite::tungstenite::Message;
    let (mut ws, _) = tokio_tungstenite::connect_async(url).await.unwrap();
    let hello = net::Hello {
        protocol: net::PROTOCOL_VERSION,
        name: "eve".into(),
        token: None,
        encoding: net::Encoding::Binary,
        avatar: None,
        watch: false,
        resume: Some(resume.to_string()),
        password: None,
        moderator_token: None,
    };
    let frame = net::encode(&net::ClientMsg::Hello(hello), net::Encoding::Binary).unwrap();
    let net::OwnedFrame::Binary(bytes) = frame else {
        panic!("binary hello")
    };
    ws.send(Message::Binary(bytes.into())).await.unwrap();
    let limits = net::Limits {
        max_message_bytes: usize::MAX,
    };
    loop {
        let msg = tokio::time::timeout(Duration::from_secs(5), ws.next())
            .await
            .expect("an answer")
            .expect("the connection stays")
            .unwrap();
        let Message::Binary(b) = msg else { continue };
        match net::decode::<net::ServerMsg>(net::Frame::Binary(&b), None, &limits).unwrap() {
            net::ServerMsg::Welcome(w) => {
                // Keep the winner's connection open a moment: closing it
                // would make the member away, which is not the point.
                tokio::time::sleep(Duration::from_millis(300)).await;
                return Ok(w.resumed);
            }
            net::ServerMsg::Reject(r) => return Err(r.message),
            _ => {}
        }
    }
}

#[actix_rt::test]
async fn one_token_at_two_hosts_at_once_resumes_one_connection() {
    let Some(nats) = nats_server() else { return };
    let (_h1, u1) = cluster_host(&nats.url, "h1");
    let (_h2, u2) = cluster_host(&nats.url, "h2");
    let (_h3, u3) = cluster_host(&nats.url, "h3");
    let mut o = JoinOptions::new(u1.clone(), "eve");
    o.reconnect = false;
    let eve = actors::join(o).await.expect("join");
    let token = eve.welcome().resume_token.clone();
    let id = eve.id();
    // A member on each of the other hosts, who lists eve once their host
    // has heard of her.
    let w2 = standing(&u2, "w2", Viewpoint::new(Vec3::ZERO, 0.0)).await;
    let w3 = standing(&u3, "w3", Viewpoint::new(Vec3::X, 0.0)).await;
    let knows = |w: &ClientHandle| w.report().peers.iter().any(|p| p.id == id && p.present);
    until("h2 and h3 to know eve", 10, || knows(&w2) && knows(&w3)).await;
    let (a, b) = tokio::join!(resume_at(&u2, &token), resume_at(&u3, &token));
    eprintln!("h2: {a:?}; h3: {b:?}");
    let won: Vec<bool> = [&a, &b].iter().map(|r| matches!(r, Ok(true))).collect();
    assert_eq!(
        won.iter().filter(|w| **w).count(),
        1,
        "exactly one connection takes eve back: {a:?} {b:?}"
    );
    let lost = if won[0] { &b } else { &a };
    assert!(
        matches!(lost, Err(m) if m.contains("taken back on another connection")),
        "the other is refused, saying why: {lost:?}"
    );
    drop((eve, w2, w3));
}

/// Watches `url` as `name` (a hello with `watch`) until a pose frame shows
/// each of `ids` as `enough` wants them (or 15 s have passed); returns each
/// one's joints (relative to its root, as the frame has them), in mm, as
/// last seen.
async fn joints_seen(
    url: &str,
    name: &str,
    ids: &[u64],
    enough: impl Fn(&[Vec<[i32; 3]>]) -> bool,
) -> Vec<Vec<[i32; 3]>> {
    use futures_util::{SinkExt, StreamExt};
    use tokio_tungstenite::tungstenite::Message;
    let (mut ws, _) = tokio_tungstenite::connect_async(url).await.unwrap();
    let hello = net::Hello {
        protocol: net::PROTOCOL_VERSION,
        name: name.into(),
        token: None,
        encoding: net::Encoding::Binary,
        avatar: None,
        watch: true,
        resume: None,
        password: None,
        moderator_token: None,
    };
    let net::OwnedFrame::Binary(bytes) =
        net::encode(&net::ClientMsg::Hello(hello), net::Encoding::Binary).unwrap()
    else {
        panic!("binary hello")
    };
    ws.send(Message::Binary(bytes.into())).await.unwrap();
    let limits = net::Limits {
        max_message_bytes: usize::MAX,
    };
    let deadline = Instant::now() + Duration::from_secs(15);
    // The host may dress a remote member a moment after it first shows it
    // (the file comes from the cluster's store).
    let mut last = Vec::new();
    while Instant::now() < deadline {
        let Ok(Some(Ok(Message::Binary(b)))) =
            tokio::time::timeout(Duration::from_secs(5), ws.next()).await
        else {
            continue;
        };
        let Ok(net::ServerMsg::Poses(frame)) =
            net::decode::<net::ServerMsg>(net::Frame::Binary(&b), None, &limits)
        else {
            continue;
        };
        let found: Option<Vec<Vec<[i32; 3]>>> = ids
            .iter()
            .map(|id| {
                let a = frame.avatars.iter().find(|a| a.id == *id)?;
                Some(a.joints_mm.iter().map(|j| j.map(i32::from)).collect())
            })
            .collect();
        if let Some(f) = found {
            last = f;
            if enough(&last) {
                break;
            }
        }
    }
    assert!(!last.is_empty(), "{name} never saw {ids:?} posed");
    last
}

/// The largest difference between two bodies' joints, mm.
fn farthest(a: &[[i32; 3]], b: &[[i32; 3]]) -> i32 {
    assert_eq!(a.len(), b.len(), "the same joints");
    a.iter()
        .zip(b)
        .map(|(p, q)| (0..3).map(|k| (p[k] - q[k]).abs()).max().unwrap_or(0))
        .max()
        .unwrap_or(0)
}

#[actix_rt::test]
async fn a_member_wears_its_own_avatar_on_every_host() {
    let Some(nats) = nats_server() else { return };
    let Some(path) = world::testdata::require("hanim_x3d/BoxMan.x3d") else {
        return;
    };
    let file = std::fs::read(path).unwrap();
    let hash = actors::content_hash(&file);
    let (_h1, u1) = cluster_host(&nats.url, "h1");
    let (_h2, u2) = cluster_host(&nats.url, "h2");
    let mut o = placed(&u1, "ada", 1.0, 0.0, 0.0);
    o.avatar = Some(file.clone());
    let ada = actors::join(o).await.expect("ada joins h1 wearing BoxMan");
    let bob = actors::join(placed(&u2, "bob", -1.0, 0.0, 0.0))
        .await
        .unwrap();
    until("bob to hear what ada wears", 10, || {
        bob.report()
            .peers
            .iter()
            .any(|p| p.id == ada.id() && p.avatar.as_deref() == Some(hash.as_str()))
    })
    .await;

    // h2 serves ada's file, byte for byte, though she joined h1.
    let http = u2.replace("ws://", "http://").replace("/ws", "");
    let got = tokio::task::spawn_blocking({
        let url = format!("{http}/avatars/{hash}");
        move || fetch(&url)
    })
    .await
    .unwrap();
    assert_eq!(got.0, 200, "GET /avatars/HASH on h2");
    assert!(got.1 == file, "h2 serves ada's file as she sent it");

    // And h2's viewers see her body, not the default: her joints there are
    // h1's, and far from the default body bob wears.
    let on_h1 = joints_seen(&u1, "w1", &[ada.id()], |_| true).await;
    let on_h2 = joints_seen(&u2, "w2", &[ada.id(), bob.id()], |j| {
        farthest(&j[0], &on_h1[0]) <= 10
    })
    .await;
    let (ada_h1, ada_h2, bob_h2) = (&on_h1[0], &on_h2[0], &on_h2[1]);
    let same = farthest(ada_h1, ada_h2);
    let apart = farthest(ada_h2, bob_h2);
    println!("ada on h1 vs h2: {same} mm apart at most; ada vs the default body on h2: {apart} mm");
    assert!(same <= 10, "ada's body on h2 is h1's: {same} mm");
    assert!(
        apart >= 30,
        "ada does not wear the default on h2: {apart} mm"
    );
}

/// A plain HTTP GET: status and body.
fn fetch(url: &str) -> (u16, Vec<u8>) {
    let path = url.trim_start_matches("http://");
    let path = &path[path.find('/').unwrap_or(path.len())..];
    http("GET", url, path, None)
}

#[actix_rt::test]
async fn an_intent_whose_ack_is_lost_is_answered_by_the_log() {
    let Some(nats) = nats_server() else { return };
    // Acks are waited for 0.2 s, three times: the server stalled for a
    // second loses them all, and stores each entry once it goes on.
    let host = |id| {
        cluster_host_with(
            &nats.url,
            id,
            &["--cluster-timeout", "5", "--cluster-ack-timeout", "0.2"],
        )
    };
    let (h1, u1) = host("h1");
    let (_h2, u2) = host("h2");
    let ada = standing(&u1, "ada", Viewpoint::new(Vec3::new(0.0, 0.0, 1.0), 0.0)).await;
    let bob = standing(&u2, "bob", Viewpoint::new(Vec3::new(1.0, 0.0, 1.0), 0.0)).await;
    until("the hosts to see each other's members placed", 10, || {
        seen(&ada, bob.id()).1.is_some() && seen(&bob, ada.id()).1.is_some()
    })
    .await;
    let (a, b) = (ada.acts(), bob.acts());
    nats.stall();
    let acting = {
        let (a, b) = (a.clone(), b.clone());
        tokio::spawn(async move { tokio::join!(a.act(stroke(0.2)), b.act(stroke(0.6))) })
    };
    // Stalled for 1.2 s, and on until h1 has given its ack up: under load
    // the intent may reach h1 late in the stall, and an ack waited for
    // after it would not be lost.
    let stalled = Instant::now();
    while stalled.elapsed() < Duration::from_millis(1200)
        || !h1.stderr.lock().unwrap().contains("did not ack an intent")
    {
        assert!(
            stalled.elapsed() < Duration::from_secs(8),
            "h1 did not give up on an ack within 8 s of the stall: {}",
            h1.stderr.lock().unwrap()
        );
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    nats.go_on();
    let (x, y) = tokio::time::timeout(Duration::from_secs(15), acting)
        .await
        .expect("both answered")
        .unwrap();
    assert!(applied(&x), "applied, as the log has it: {x:?}");
    assert!(applied(&y), "applied, as the log has it: {y:?}");
    until("both members to be told of both strokes", 10, || {
        changes(&ada).len() >= 2 && changes(&bob).len() >= 2
    })
    .await;
    assert_eq!(changes(&ada), changes(&bob), "one order");
    assert_eq!(a.room(), b.room());
    assert_eq!(
        a.room().boards["board"]
            .strokes
            .iter()
            .map(Vec::len)
            .sum::<usize>(),
        2,
        "each stored once, though sent three times"
    );
    // The acks really were lost (the host says so).
    let log = h1.stderr.lock().unwrap().clone();
    assert!(
        log.contains("did not ack an intent"),
        "the acks were lost: {log}"
    );
}

/// Starts a host of the cluster at `nats` with `extra` flags that its zone
/// must refuse: it exits unsuccessfully, and this is what it said.
fn refused_to_start(nats: &str, id: &str, extra: &[&str]) -> String {
    let mut args = vec![
        "host",
        "--bind",
        "127.0.0.1:0",
        "--data",
        "memory",
        "--cluster",
        nats,
        "--host-id",
        id,
    ];
    args.extend_from_slice(extra);
    let (status, err) = Proc::spawn(&args).wait(20);
    assert!(!status.success(), "a host with {extra:?} started: {err}");
    err
}

#[actix_rt::test]
async fn a_host_with_another_world_file_or_resume_window_is_refused_naming_both() {
    let Some(nats) = nats_server() else { return };
    let (_h1, u1) = cluster_host(&nats.url, "h1");
    let dir = tempfile::tempdir().unwrap();
    // A copy of the built-in room elsewhere is the same world...
    let same = dir.path().join("same.toml");
    std::fs::write(&same, world::scene::CONFERENCE_ROOM).unwrap();
    let (_h2, u2) = cluster_host_with(
        &nats.url,
        "h2",
        &["--heartbeat", "0.2", "--world", same.to_str().unwrap()],
    );
    let ada = standing(&u1, "ada", Viewpoint::new(Vec3::ZERO, 0.0)).await;
    let bob = standing(&u2, "bob", Viewpoint::new(Vec3::X, 0.0)).await;
    until("the two hosts to serve one zone", 10, || {
        seen(&ada, bob.id()).1.is_some()
    })
    .await;
    // ...and one room renamed is not: that host does not start.
    let other = dir.path().join("other.toml");
    std::fs::write(
        &other,
        world::scene::CONFERENCE_ROOM
            .replace("name = \"Conference room\"", "name = \"Another room\""),
    )
    .unwrap();
    assert_ne!(
        std::fs::read_to_string(&other).unwrap(),
        world::scene::CONFERENCE_ROOM
    );
    let err = refused_to_start(&nats.url, "h3", &["--world", other.to_str().unwrap()]);
    assert!(
        err.contains("other.toml")
            && err.contains("the built-in conference room")
            && err.contains("same world file")
            && err.contains("--world"),
        "the refusal names both worlds and the fix: {err}"
    );
    // Nor does one that would hold dropped members for another time than
    // the zone's hosts do (30 s, the default).
    let err = refused_to_start(&nats.url, "h4", &["--resume-window", "10"]);
    assert!(
        err.contains("for 30 s") && err.contains("for 10 s") && err.contains("--resume-window 30"),
        "the refusal names both windows and the fix: {err}"
    );
    // The zone goes on as before.
    let n = seen(&ada, bob.id()).0;
    until("ada to keep seeing bob", 5, || seen(&ada, bob.id()).0 > n).await;
}

/// A stroke of the most points a stroke may have (16 KiB in the room).
fn long_stroke(i: usize) -> Intent {
    let n = world::objects::slideboard::MAX_STROKE_POINTS;
    let y = 0.05 + 0.9 * (i as f32 % 90.0) / 90.0;
    Intent::Stroke {
        board: "board".into(),
        points: (0..n)
            .map(|k| Vec2::new(0.05 + 0.9 * k as f32 / n as f32, y))
            .collect(),
        colour: [200, 0, 0],
        width: 0.005,
    }
}

#[actix_rt::test]
async fn a_room_over_a_mebibyte_is_snapshotted_and_the_log_trimmed_behind_it() {
    let Some(nats) = nats_server() else { return };
    let log_host = |id| {
        cluster_host_with(
            &nats.url,
            id,
            &[
                "--snapshot-every",
                "10",
                "--max-bytes-per-s",
                "100000000",
                "--max-strokes-per-min",
                "100000",
            ],
        )
    };
    let (h1, u1) = log_host("h1");
    let ada = standing(&u1, "ada", Viewpoint::new(Vec3::new(0.0, 0.0, 1.0), 0.0)).await;
    let a = ada.acts();
    // 80 strokes of 2,048 points: a room of about 1.3 MiB.
    for i in 0..80 {
        let got = a.act(long_stroke(i)).await;
        assert!(applied(&got), "stroke {i}: {got:?}");
    }
    // Each point is two f32s in the snapshot's encoding.
    let points: usize = a.room().boards["board"]
        .strokes
        .iter()
        .flatten()
        .map(|s| s.points.len())
        .sum();
    assert!(points * 8 > 1 << 20, "the room holds {points} points");
    until(
        "the log to be trimmed behind the snapshot at entry 80",
        10,
        || {
            h1.stderr.lock().unwrap().lines().any(|l| {
                l.contains("trimmed the zone's log")
                    && l.contains("snapshot=80")
                    && l.contains("below=71")
            })
        },
    )
    .await;
    // A host started now can only have the room from the snapshot (the
    // entries before 71 are gone), and has it all.
    let (h2, u2) = log_host("h2");
    let bob = standing(&u2, "bob", Viewpoint::new(Vec3::new(1.0, 0.0, 1.0), 0.0)).await;
    assert_eq!(bob.acts().room(), a.room(), "the late host's room is ada's");
    let caught = h2.stderr.lock().unwrap().clone();
    let line = caught
        .lines()
        .find(|l| l.contains("room caught up"))
        .unwrap_or_else(|| panic!("the late host says how it caught up: {caught}"));
    assert!(
        line.contains("from_snapshot=80") && line.contains("replayed=0"),
        "{line}"
    );
}

#[actix_rt::test]
async fn a_drained_hosts_members_move_to_the_others_at_once_and_nobody_sees_them_leave() {
    let Some(nats) = nats_server() else { return };
    let (h1, u1) = cluster_host(&nats.url, "h1");
    let (_h2, u2) = cluster_host(&nats.url, "h2");
    let (_h3, u3) = cluster_host(&nats.url, "h3");
    // cy, on h3, listens where the four of h1 sit and draw; one of them
    // talks (440 Hz).
    let (lo, tap) = listening(placed(&u3, "cy", 0.0, 1.0, 0.0));
    let mut cy = actors::join(lo).await.unwrap();
    let mut four = Vec::new();
    for (i, (name, chair, fallback)) in [
        ("ada", "chair1", &u2),
        ("bo", "chair2", &u3),
        ("cat", "chair3", &u2),
        ("dan", "chair4", &u3),
    ]
    .into_iter()
    .enumerate()
    {
        let c = if name == "ada" {
            let room = world::scene::conference_room();
            let mut o = talking(JoinOptions::new(u1.clone(), name), 440.0);
            o.fallback = vec![fallback.clone()];
            o.start = Viewpoint::new(room.chairs[chair].position + Vec3::Z * 0.6, 0.0);
            let c = actors::join(o).await.unwrap();
            let sat = c
                .acts()
                .act(Intent::Sit {
                    chair: Some(chair.into()),
                })
                .await;
            assert!(applied(&sat), "{sat:?}");
            assert!(applied(&c.acts().act(stroke(0.1)).await));
            c
        } else {
            sitter(&u1, fallback.clone(), name, chair, 0.2 + 0.15 * i as f32).await
        };
        four.push(c);
    }
    let ids: Vec<u64> = four.iter().map(ClientHandle::id).collect();
    let c = cy.acts();
    until("cy to see the four seated, each with a stroke", 10, || {
        let room = c.room();
        ids.iter()
            .all(|id| strokes_by(&room, *id) == 1 && room.seat_of(*id).is_some())
    })
    .await;
    until("cy to hear ada", 10, || {
        cy.report().voice.speakers.iter().any(|s| s.id == ids[0])
    })
    .await;
    while cy.next_event(Duration::from_millis(50)).await.is_some() {}

    // SIGTERM to h1: it drains.
    let drained = Instant::now();
    assert!(
        std::process::Command::new("kill")
            .args(["-TERM", &h1.child.id().to_string()])
            .status()
            .unwrap()
            .success()
    );
    for (c, (id, name)) in four
        .iter_mut()
        .zip(ids.iter().zip(["ada", "bo", "cat", "dan"]))
    {
        back_as(c, *id, Duration::from_secs(3), name).await;
        let after = drained.elapsed().as_secs_f64();
        println!(
            "{name} back on {} {after:.2} s after SIGTERM",
            c.report().host
        );
        assert!(after < 1.0, "{name} took {after:.2} s to move");
        assert_ne!(c.report().host, u1, "{name} left the drained host");
    }
    // Ada's voice is heard again within a second of the drain.
    let heard_again = loop {
        let got = record(&tap, Duration::from_millis(100)).await;
        let p = common::spectral::power(&got, 0, 440.0) + common::spectral::power(&got, 1, 440.0);
        if p > 1e-4 {
            break drained.elapsed().as_secs_f64();
        }
        assert!(
            drained.elapsed() < Duration::from_secs(3),
            "ada's voice never came back"
        );
    };
    println!("ada heard again {heard_again:.2} s after SIGTERM");
    assert!(
        heard_again < 1.0,
        "ada heard again only after {heard_again:.2} s"
    );
    let (status, _) = h1.wait(10);
    assert!(status.success(), "the drained host exits cleanly");

    // Nobody was seen to leave or come back; seats and strokes kept.
    let mut seen = Vec::new();
    while let Some(e) = cy.next_event(Duration::from_millis(300)).await {
        seen.push(e);
    }
    assert!(
        !seen.iter().any(|e| matches!(e,
            actors::ClientEvent::MemberLeft { id, .. } | actors::ClientEvent::MemberJoined { id, .. }
                if ids.contains(id))),
        "cy saw someone of h1 go or come: {seen:?}"
    );
    let late = standing(&u2, "late", Viewpoint::new(Vec3::new(0.0, 0.0, 2.0), 0.0)).await;
    for (who, room) in [("cy", c.room()), ("late (h2)", late.welcome().room.clone())] {
        for id in &ids {
            assert!(room.seat_of(*id).is_some(), "{who}: {id} lost its seat");
            assert_eq!(strokes_by(&room, *id), 1, "{who}: {id}'s stroke");
        }
    }
    // And a newcomer at the drained host's address finds nobody there.
    assert!(
        actors::join(JoinOptions::new(u1.clone(), "newcomer"))
            .await
            .is_err()
    );
}

#[actix_rt::test]
async fn a_nats_server_killed_and_started_again_loses_no_acknowledged_change() {
    let Some(mut nats) = nats_server() else {
        return;
    };
    let host = |id| {
        cluster_host_with(
            &nats.url,
            id,
            &["--cluster-timeout", "5", "--cluster-ack-timeout", "1"],
        )
    };
    let (_h1, u1) = host("h1");
    let (_h2, u2) = host("h2");
    let mut ada = standing(&u1, "ada", Viewpoint::new(Vec3::new(0.0, 0.0, 1.0), 0.0)).await;
    let mut bob = standing(&u2, "bob", Viewpoint::new(Vec3::new(1.0, 0.0, 1.0), 0.0)).await;
    until("the hosts to see each other's members placed", 10, || {
        seen(&ada, bob.id()).1.is_some() && seen(&bob, ada.id()).1.is_some()
    })
    .await;
    let (a, b) = (ada.acts(), bob.acts());
    let mut acked = 0;
    let mut refused = Vec::new();
    let mut i = 0;
    let mut draw = async |who: &actors::Acts, acked: &mut usize, refused: &mut Vec<String>| {
        i += 1;
        let got = tokio::time::timeout(
            Duration::from_secs(20),
            who.act(stroke((i % 40) as f32 / 40.0)),
        )
        .await
        .expect("every intent is answered");
        match got {
            Some(Outcome::Applied { .. }) => *acked += 1,
            Some(Outcome::Refused { message, .. }) => refused.push(message),
            None => panic!("no outcome"),
        }
    };
    for _ in 0..3 {
        draw(&a, &mut acked, &mut refused).await;
        draw(&b, &mut acked, &mut refused).await;
    }
    assert_eq!((acked, refused.len()), (6, 0), "{refused:?}");
    // The bus goes away for two seconds; members keep drawing meanwhile.
    nats.kill();
    let killed = Instant::now();
    while killed.elapsed() < Duration::from_secs(2) {
        draw(&a, &mut acked, &mut refused).await;
        draw(&b, &mut acked, &mut refused).await;
        tokio::time::sleep(Duration::from_millis(200)).await;
    }
    let during = refused.len();
    assert!(during > 0, "nothing was refused while the bus was down");
    // Not ready for load balancers meanwhile, saying why.
    let ready = |u: &str| {
        let url = u.replace("ws://", "http://").replace("/ws", "/readyz");
        let (status, body) = fetch(&url);
        (status, String::from_utf8_lossy(&body).into_owned())
    };
    let (status, body) = ready(&u1);
    assert_eq!(status, 503, "{body}");
    assert!(body.contains("NATS server is disconnected"), "{body}");
    nats.restart();
    // Once the hosts are back on the bus, strokes apply again.
    let restarted = Instant::now();
    let before = acked;
    while acked < before + 6 {
        assert!(
            restarted.elapsed() < Duration::from_secs(20),
            "strokes still refused 20 s after the restart: {:?}",
            refused.last()
        );
        draw(&a, &mut acked, &mut refused).await;
        draw(&b, &mut acked, &mut refused).await;
        tokio::time::sleep(Duration::from_millis(100)).await;
    }
    assert_eq!(ready(&u1).0, 200);
    assert_eq!(ready(&u2).0, 200);
    // Each host counted the log's entries it read, with their lag.
    let (_, metrics) = fetch(&u2.replace("ws://", "http://").replace("/ws", "/metrics"));
    let metrics = String::from_utf8_lossy(&metrics).into_owned();
    let read: f64 = metrics
        .lines()
        .find_map(|l| l.strip_prefix("livingspace_cluster_log_lag_seconds_count "))
        .and_then(|v| v.parse().ok())
        .unwrap_or(0.0);
    assert!(read >= 6.0, "{read} log entries' lag counted:\n{metrics}");
    println!(
        "strokes applied again {:.1} s after the restart",
        restarted.elapsed().as_secs_f64()
    );
    println!(
        "{acked} strokes acknowledged, {during} refused during the outage: {:?}",
        refused.first()
    );
    // Everyone stayed connected, and every acknowledged stroke is on both
    // hosts (and only those).
    let total = |r: &world::objects::Room| {
        r.boards["board"]
            .strokes
            .iter()
            .map(Vec::len)
            .sum::<usize>()
    };
    until("both hosts to hold every acknowledged stroke", 15, || {
        total(&a.room()) == acked && total(&b.room()) == acked
    })
    .await;
    let late1 = standing(&u1, "late1", Viewpoint::new(Vec3::new(0.0, 0.0, 2.0), 0.0)).await;
    let late2 = standing(&u2, "late2", Viewpoint::new(Vec3::new(0.0, 0.0, 2.0), 0.0)).await;
    assert_eq!(total(&late1.welcome().room), acked);
    assert_eq!(total(&late2.welcome().room), acked);
    for c in [&mut ada, &mut bob] {
        let lost = c
            .wait_for(Duration::from_millis(200), |e| {
                matches!(e, actors::ClientEvent::Reconnected { .. })
            })
            .await;
        assert!(lost.is_none(), "a member's connection was lost: {lost:?}");
        assert_eq!(c.report().reconnects, 0);
    }
}

/// The meeting across a cluster: a chat message of one host's member
/// reaches another host's; hands, the floor, the lock and who moderates
/// are seen on every host; a member muted by a moderator of another host
/// is dropped from its own host's mixes too; removed, it is closed with the
/// reason, its token and its name refused on every host.
#[actix_rt::test]
async fn another_hosts_moderator_mutes_and_removes_a_member_on_every_host() {
    let Some(nats) = nats_server() else { return };
    let (_h1, u1) = timed_host(&nats.url, "h1", &["--moderator-token", "sesame"]);
    let (_h2, u2) = timed_host(&nats.url, "h2", &["--moderator-token", "sesame"]);
    let mut mo = JoinOptions::new(u1.clone(), "mod");
    mo.moderator_token = Some("sesame".into());
    let m = actors::join(mo).await.unwrap();
    // Bob talks on h2, Cy listens beside him there.
    let mut bob = actors::join(talking(placed(&u2, "bob", 1.0, 0.0, 0.0), 440.0))
        .await
        .unwrap();
    let (co, tap) = listening(placed(&u2, "cy", -1.0, 0.0, 0.0));
    let _cy = actors::join(co).await.unwrap();
    let bob_id = bob.id();
    let token = bob.welcome().resume_token.clone();
    until("mod to know bob", 10, || m.acts().member("bob").is_some()).await;
    // Hands, the floor, the lock and who moderates, across the hosts.
    until("bob to see the moderator", 10, || {
        bob.report().meeting.moderators == [m.id()]
    })
    .await;
    let up = bob.acts().meet(net::MeetingAct::Hand { up: true }).await;
    assert!(
        matches!(up, Some(net::MeetingResult::Done { .. })),
        "{up:?}"
    );
    until("mod to see bob's hand", 10, || {
        m.report().meeting.hands == [bob_id]
    })
    .await;
    let next = m.acts().meet(net::MeetingAct::Next).await;
    assert!(
        matches!(next, Some(net::MeetingResult::Done { .. })),
        "{next:?}"
    );
    until("bob to have the floor", 10, || {
        let s = bob.report().meeting;
        s.floor == Some(bob_id) && s.hands.is_empty()
    })
    .await;
    let lock = m.acts().meet(net::MeetingAct::Lock).await;
    assert!(
        matches!(lock, Some(net::MeetingResult::Done { .. })),
        "{lock:?}"
    );
    until("bob to see the lock", 10, || bob.report().meeting.locked).await;
    let e = actors::join(JoinOptions::new(u2.clone(), "dan"))
        .await
        .err()
        .expect("h2 locked too");
    assert!(e.to_string().contains("locked"), "{e}");
    tokio::time::sleep(Duration::from_millis(800)).await;
    let tone = |heard: &[f32]| {
        let p = power(heard, 0, 440.0).max(power(heard, 1, 440.0));
        10.0 * (4.0 * p).max(1e-20).log10()
    };
    let before = tone(&record(&tap, Duration::from_millis(300)).await);
    // Muted by h1's moderator: h2's mixer drops him too.
    let r = m.acts().meet(net::MeetingAct::Mute { who: bob_id }).await;
    assert!(matches!(r, Some(net::MeetingResult::Done { .. })), "{r:?}");
    until("bob told he is muted", 10, || {
        bob.report().meeting.muted == [bob_id]
    })
    .await;
    tokio::time::sleep(Duration::from_millis(300)).await;
    let after = tone(&record(&tap, Duration::from_millis(300)).await);
    println!(
        "bob's tone for cy on his own host: {before:.1} dBFS, muted by h1's moderator {after:.1} dBFS"
    );
    assert!(
        before > -40.0 && after < -60.0,
        "{before:.1} → {after:.1} dBFS"
    );

    let said = m
        .acts()
        .meet(net::MeetingAct::Say {
            text: "hello, other host".into(),
        })
        .await;
    assert!(
        matches!(said, Some(net::MeetingResult::Done { .. })),
        "{said:?}"
    );
    until("bob to get mod's message", 10, || {
        bob.report()
            .chat_received
            .iter()
            .any(|c| c.text == "hello, other host" && c.name == "mod")
    })
    .await;

    let r = m
        .acts()
        .meet(net::MeetingAct::Remove {
            who: bob_id,
            reason: "off topic".into(),
        })
        .await;
    assert!(matches!(r, Some(net::MeetingResult::Done { .. })), "{r:?}");
    let ev = bob
        .wait_for(Duration::from_secs(10), |e| {
            matches!(e, actors::ClientEvent::Closed { .. })
        })
        .await;
    let Some(actors::ClientEvent::Closed { reason }) = ev else {
        panic!("bob not closed: {ev:?}")
    };
    assert!(reason.contains("removed by mod: off topic"), "{reason}");
    for url in [&u1, &u2] {
        let e = resume_at(url, &token).await.expect_err("the token refused");
        assert!(e.contains("removed"), "{url}: {e}");
        let e = actors::join(JoinOptions::new(url.clone(), "bob"))
            .await
            .err()
            .expect("the name refused");
        assert!(e.to_string().contains("removed"), "{url}: {e}");
    }
}

/// `POST path` to a host, with the bearer `token` if any: the status and
/// the body.
fn post(ws_url: &str, path: &str, token: Option<&str>) -> (u16, String) {
    let (status, body) = http("POST", ws_url, path, token);
    (status, String::from_utf8_lossy(&body).into_owned())
}

#[actix_rt::test]
async fn post_drain_with_the_admin_token_drains_a_clusters_host() {
    // Off without a token, and refused on a single host.
    let (_single, single) = start_host(&["--admin-token", "adm1n"]);
    let (status, body) = post(&single, "/drain", Some("adm1n"));
    assert_eq!(status, 409, "{body}");
    assert!(body.contains("SIGTERM"), "{body}");
    let (_plain, plain) = start_host(&[]);
    let (status, body) = post(&plain, "/drain", Some("adm1n"));
    assert_eq!(status, 404, "{body}");
    assert!(body.contains("--admin-token"), "{body}");
    let Some(nats) = nats_server() else { return };
    let (h1, u1) = cluster_host_with(&nats.url, "h1", &["--admin-token", "adm1n"]);
    let (_h2, u2) = cluster_host(&nats.url, "h2");
    let mut ada = sitter(&u1, u2.clone(), "ada", "chair1", 0.3).await;
    let id = ada.id();
    // Without the token, or with another, nothing happens.
    assert_eq!(post(&u1, "/drain", None).0, 401);
    assert_eq!(post(&u1, "/drain", Some("guess")).0, 401);
    let (status, body) = post(&u1, "/drain", Some("adm1n"));
    assert_eq!(status, 202, "{body}");
    back_as(&mut ada, id, Duration::from_secs(5), "ada on h2").await;
    assert_eq!(ada.report().host, u2);
    assert_eq!(ada.acts().room().seat_of(id), Some("chair1"));
    let (status, _) = h1.wait(10);
    assert!(status.success(), "the drained host exits cleanly");
}
