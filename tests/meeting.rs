//! The meeting through a real host: raised hands in one queue for all and
//! the floor given by a moderator, the raised arm in the host's animation
//! walking and seated; moderators muting, removing, locking and ending;
//! each listener's own volumes and ignores, measured in recorded mixes.

mod common;

use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use actors::{ClientHandle, Host};
use common::spectral::{power, talking};
use common::*;
use glam::Vec3;
use net::{ClientMsg, Encoding, MeetingAct, MeetingRefusal, MeetingResult, ServerMsg};
use world::body::Part;
use world::objects::Intent;
use world::{Driver, Viewpoint};

const MODERATOR: &str = "sesame";

async fn meeting_host() -> Host {
    host_with(|c| c.meeting.moderator_token = Some(MODERATOR.into())).await
}

async fn moderator(host: &Host, name: &str) -> ClientHandle {
    let mut o = opts(host, name);
    o.moderator_token = Some(MODERATOR.into());
    actors::join(o).await.expect("a moderator joins")
}

async fn meet(c: &ClientHandle, act: MeetingAct) -> MeetingResult {
    c.acts().meet(act).await.expect("an outcome")
}

fn done(r: &MeetingResult) -> bool {
    matches!(r, MeetingResult::Done { .. })
}

/// Waits until `pred` holds of every member's view of the meeting.
async fn all_see(cs: &[&ClientHandle], what: &str, pred: impl Fn(&net::MeetingState) -> bool) {
    for c in cs {
        until(c, what, |r| pred(&r.meeting)).await;
    }
}

async fn animation(host: &Host, id: u64) -> Option<actors::Animation> {
    host.zone().send(actors::GetAnimation { id }).await.unwrap()
}

/// Waits until the host's animation of `id` has the right wrist above the
/// head (by 10 cm), and says by how much.
async fn hand_above_head(host: &Host, id: u64, what: &str, seated: bool) -> f32 {
    let deadline = tokio::time::Instant::now() + SOON;
    loop {
        if let Some(a) = animation(host, id).await {
            let (wrist, head) = (a.world.pos(Part::RWrist), a.world.pos(Part::Head));
            if wrist.y > head.y + 0.1 && a.sitting == seated {
                return wrist.y - head.y;
            }
            assert!(
                tokio::time::Instant::now() < deadline,
                "{what}: wrist at {:.2} m, head at {:.2} m, sitting {}",
                wrist.y,
                head.y,
                a.sitting
            );
        }
        tokio::time::sleep(Duration::from_millis(30)).await;
    }
}

#[actix_rt::test]
async fn three_hands_queue_in_order_for_everyone_and_next_gives_the_first_the_floor() {
    let host = meeting_host().await;
    let m = moderator(&host, "mod").await;
    // A walks a circle; B stands by a chair; C stands.
    let mut ao = opts(&host, "ada");
    ao.driver = Driver::Circle {
        radius: 1.5,
        speed: 1.0,
    };
    ao.start = Viewpoint::new(Vec3::new(2.0, 0.0, 2.0), 0.0);
    let a = actors::join(ao).await.unwrap();
    let chair = world::scene::conference_room().chairs["chair2"].position;
    let mut bo = opts(&host, "bob");
    bo.start = Viewpoint::new(chair + Vec3::Z * 0.6, std::f32::consts::PI);
    let b = actors::join(bo).await.unwrap();
    let c = client(&host, "cy").await;
    let everyone = [&m, &a, &b, &c];
    all_see(&everyone, "the moderator", |s| s.moderators == [m.id()]).await;

    let sat = b
        .acts()
        .act(Intent::Sit {
            chair: Some("chair2".into()),
        })
        .await;
    assert!(matches!(sat, Some(net::Outcome::Applied { .. })), "{sat:?}");
    for who in [&a, &b, &c] {
        assert!(done(&meet(who, MeetingAct::Hand { up: true }).await));
    }
    let queue = [a.id(), b.id(), c.id()];
    all_see(&everyone, "three hands in order", |s| s.hands == queue).await;

    // The raised arm, in the host's animation: walking, and seated.
    let walking = hand_above_head(&host, a.id(), "ada walking", false).await;
    let p0 = animation(&host, a.id())
        .await
        .unwrap()
        .world
        .pos(Part::Pelvis);
    tokio::time::sleep(Duration::from_millis(300)).await;
    let again = hand_above_head(&host, a.id(), "ada still walking", false).await;
    let p1 = animation(&host, a.id())
        .await
        .unwrap()
        .world
        .pos(Part::Pelvis);
    assert!((p1 - p0).length() > 0.1, "ada walks: {p0} to {p1}");
    let seated = hand_above_head(&host, b.id(), "bob seated", true).await;
    println!("wrist above the head: walking {walking:.2} m and {again:.2} m, seated {seated:.2} m");

    // Only a moderator gives the floor.
    let r = meet(&c, MeetingAct::Next).await;
    assert!(
        matches!(
            &r,
            MeetingResult::Refused {
                reason: MeetingRefusal::NotModerator { .. },
                ..
            }
        ),
        "{r:?}"
    );
    assert!(done(&meet(&m, MeetingAct::Next).await));
    all_see(&everyone, "ada has the floor", |s| {
        s.floor == Some(a.id()) && s.hands == [b.id(), c.id()]
    })
    .await;
    for who in [&m, &b] {
        let notice = who.report().meeting.notice.unwrap_or_default();
        assert!(notice.contains("gave the floor to ada"), "{notice}");
    }
    // Her hand came down in the host's animation.
    let deadline = tokio::time::Instant::now() + SOON;
    loop {
        let an = animation(&host, a.id()).await.unwrap();
        if an.world.pos(Part::RWrist).y < an.world.pos(Part::RShoulder).y {
            break;
        }
        assert!(
            tokio::time::Instant::now() < deadline,
            "ada's hand stays up"
        );
        tokio::time::sleep(Duration::from_millis(30)).await;
    }
    // C lowers its own; B's stays.
    assert!(done(&meet(&c, MeetingAct::Hand { up: false }).await));
    all_see(&everyone, "one hand left", |s| s.hands == [b.id()]).await;
    hand_above_head(&host, b.id(), "bob still seated", true).await;
}

/// Mixes as they arrived, decoded (48 kHz stereo, one frame each).
type Frames = Arc<Mutex<Vec<(Instant, Vec<f32>)>>>;
/// Meeting outcomes as they arrived.
type Outcomes = Arc<Mutex<Vec<(Instant, net::MeetingOutcome)>>>;

/// A listener on a raw connection: it stands where it is told, decodes
/// every mix the host sends it as it arrives (stamped with the arrival
/// time), and sends meeting acts, keeping their outcomes with when they
/// came. What the host's mix for it holds, with no playout buffer of a
/// client's in between.
struct Ear {
    id: u64,
    frames: Frames,
    outcomes: Outcomes,
    closed: Arc<Mutex<Option<String>>>,
    out: tokio::sync::mpsc::UnboundedSender<ClientMsg>,
    seq: std::sync::atomic::AtomicU32,
}

impl Ear {
    async fn join(host: &Host, name: &str, at: Vec3, moderator: bool) -> Ear {
        let mut raw = Raw::connect(host, Encoding::Binary).await;
        let mut h = hello(name, Encoding::Binary);
        if moderator {
            h.moderator_token = Some(MODERATOR.into());
        }
        raw.send(&ClientMsg::Hello(h)).await;
        let id = match raw.recv_skipping_pings().await {
            Recv::Msg(ServerMsg::Welcome(w)) => w.you,
            _ => panic!("no welcome for {name}"),
        };
        let frames: Frames = Arc::default();
        let outcomes: Outcomes = Arc::default();
        let closed: Arc<Mutex<Option<String>>> = Arc::default();
        let (out, mut rx) = tokio::sync::mpsc::unbounded_channel::<ClientMsg>();
        let (f, o, c) = (frames.clone(), outcomes.clone(), closed.clone());
        let mut ws = raw.ws;
        tokio::spawn(async move {
            use futures_util::{SinkExt, StreamExt};
            use tokio_tungstenite::tungstenite::Message;
            let mut dec = audio::codec::Decoder::new(
                audio::codec::Channels::Stereo,
                audio::codec::FrameMs::Twenty,
            )
            .unwrap();
            let mut every = tokio::time::interval(Duration::from_millis(200));
            let t0 = Instant::now();
            let send = |m: &ClientMsg| {
                let net::OwnedFrame::Binary(b) = net::encode(m, Encoding::Binary).unwrap() else {
                    unreachable!()
                };
                Message::Binary(b.into())
            };
            loop {
                tokio::select! {
                    _ = every.tick() => {
                        let state = world::AvatarState {
                            time_us: t0.elapsed().as_micros() as u64,
                            pos_world: at,
                            ..world::AvatarState::default()
                        };
                        if ws.send(send(&ClientMsg::State(state))).await.is_err() {
                            return;
                        }
                    }
                    m = rx.recv() => {
                        let Some(m) = m else { return };
                        if ws.send(send(&m)).await.is_err() {
                            return;
                        }
                    }
                    next = ws.next() => {
                        let now = Instant::now();
                        match next {
                            Some(Ok(Message::Binary(b))) if net::is_voice(&b) => {
                                let v = net::VoiceFrame::parse(&b).unwrap();
                                let mut pcm = vec![0.0f32; 1920];
                                dec.decode(&v.packet, &mut pcm).unwrap();
                                f.lock().unwrap().push((now, pcm));
                            }
                            Some(Ok(Message::Binary(b))) => {
                                let limits = net::Limits { max_message_bytes: usize::MAX };
                                match net::decode::<ServerMsg>(net::Frame::Binary(&b), None, &limits) {
                                    Ok(ServerMsg::MeetingOutcome(x)) => o.lock().unwrap().push((now, x)),
                                    Ok(ServerMsg::Closing(x)) => *c.lock().unwrap() = Some(x.reason),
                                    _ => {}
                                }
                            }
                            Some(Ok(Message::Close(r))) => {
                                let mut c = c.lock().unwrap();
                                if c.is_none() {
                                    *c = Some(r.map(|r| r.reason.to_string()).unwrap_or_default());
                                }
                                return;
                            }
                            Some(Ok(_)) => {}
                            _ => return,
                        }
                    }
                }
            }
        });
        Ear {
            id,
            frames,
            outcomes,
            closed,
            out,
            seq: std::sync::atomic::AtomicU32::new(1),
        }
    }

    /// Sends an act; its result and when it came.
    async fn meet(&self, act: MeetingAct) -> (Instant, MeetingResult) {
        let seq = self.seq.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
        self.out
            .send(ClientMsg::Meeting(net::MeetingMsg { seq, act }))
            .unwrap();
        let deadline = Instant::now() + SOON;
        loop {
            if let Some((at, o)) = self
                .outcomes
                .lock()
                .unwrap()
                .iter()
                .find(|(_, o)| o.seq == seq)
            {
                return (*at, o.result.clone());
            }
            assert!(Instant::now() < deadline, "no outcome for act {seq}");
            tokio::time::sleep(Duration::from_millis(2)).await;
        }
    }

    /// The frames that arrived from `from` to `to`.
    fn between(&self, from: Instant, to: Instant) -> Vec<Vec<f32>> {
        self.frames
            .lock()
            .unwrap()
            .iter()
            .filter(|(at, _)| *at >= from && *at < to)
            .map(|(_, f)| f.clone())
            .collect()
    }
}

/// A tone's level in one stereo frame, dBFS (its louder channel; Hann
/// window, so that another tone 300 Hz off leaks nothing into it).
fn tone_dbfs(frame: &[f32], hz: f64) -> f64 {
    let n = frame.len() / 2;
    let windowed: Vec<f32> = frame
        .iter()
        .enumerate()
        .map(|(i, x)| {
            let k = (i / 2) as f64 / n as f64;
            x * (0.5 - 0.5 * (std::f64::consts::TAU * k).cos()) as f32
        })
        .collect();
    let p = power(&windowed, 0, hz).max(power(&windowed, 1, hz));
    // A sine of amplitude A has power A²/4, halved in amplitude by the
    // window.
    10.0 * (16.0 * p).max(1e-20).log10()
}

/// The loudest level of `hz` over some frames, dBFS.
fn loudest(frames: &[Vec<f32>], hz: f64) -> f64 {
    frames
        .iter()
        .map(|f| tone_dbfs(f, hz))
        .fold(-200.0, f64::max)
}

/// The mean power level of `hz` over some frames, dBFS.
fn mean_dbfs(frames: &[Vec<f32>], hz: f64) -> f64 {
    let p: f64 = frames
        .iter()
        .map(|f| 10f64.powf(tone_dbfs(f, hz) / 10.0))
        .sum::<f64>()
        / frames.len().max(1) as f64;
    10.0 * p.max(1e-20).log10()
}

fn talker(host: &Host, name: &str, x: f32, z: f32, hz: f32) -> actors::JoinOptions {
    let mut o = talking(opts(host, name), hz);
    o.start = Viewpoint::new(Vec3::new(x, 0.0, z), 0.0);
    o
}

const A_HZ: f64 = 400.0;
const B_HZ: f64 = 1600.0;

#[actix_rt::test]
async fn a_moderators_mute_silences_a_talker_in_every_mix_within_60_ms_and_only_a_moderator_lifts_it()
 {
    let host = meeting_host().await;
    let m = Ear::join(&host, "mod", Vec3::new(0.0, 0.0, -1.5), true).await;
    let e1 = Ear::join(&host, "ear1", Vec3::ZERO, false).await;
    let e2 = Ear::join(&host, "ear2", Vec3::new(0.0, 0.0, 1.5), false).await;
    // Bob first, farther off: what the codec leaves at ada's pitch when
    // she says nothing is the floor her muted tone is measured against.
    let _b = actors::join(talker(&host, "bob", -4.0, 0.0, B_HZ as f32))
        .await
        .unwrap();
    tokio::time::sleep(Duration::from_millis(1000)).await;
    let now = Instant::now();
    let floor = loudest(&e1.between(now - Duration::from_millis(500), now), A_HZ);
    println!("ada's pitch in a mix of bob alone: at most {floor:.1} dBFS");
    let a = actors::join(talker(&host, "ada", 1.5, 0.0, A_HZ as f32))
        .await
        .unwrap();
    tokio::time::sleep(Duration::from_millis(1000)).await;
    let now = Instant::now();
    let before: Vec<f64> = [&e1, &e2]
        .iter()
        .map(|e| mean_dbfs(&e.between(now - Duration::from_millis(500), now), A_HZ))
        .collect();
    println!("ada's tone before the mute: {before:.1?} dBFS");
    assert!(before.iter().all(|l| *l > -40.0), "{before:?}");

    // A member who is not a moderator: refused, and nothing changes.
    let (at, r) = e1.meet(MeetingAct::Mute { who: a.id() }).await;
    assert!(
        matches!(
            r,
            MeetingResult::Refused {
                reason: MeetingRefusal::NotModerator { .. },
                ..
            }
        ),
        "{r:?}"
    );
    tokio::time::sleep(Duration::from_millis(300)).await;
    let still = mean_dbfs(
        &e2.between(at + Duration::from_millis(60), Instant::now()),
        A_HZ,
    );
    assert!(
        still > -40.0,
        "a refused mute silenced ada: {still:.1} dBFS"
    );

    let (muted_at, r) = m.meet(MeetingAct::Mute { who: a.id() }).await;
    assert!(done(&r), "{r:?}");
    tokio::time::sleep(Duration::from_millis(500)).await;
    for e in [&e1, &e2] {
        let after = e.between(muted_at + Duration::from_millis(60), Instant::now());
        assert!(
            after.len() >= 15,
            "the mixes go on (bob talks): {} frames",
            after.len()
        );
        let (ada, bob) = (loudest(&after, A_HZ), mean_dbfs(&after, B_HZ));
        println!("after the mute (from 60 ms on): ada at most {ada:.1} dBFS, bob {bob:.1} dBFS");
        assert!(
            ada < -60.0,
            "ada still at {ada:.1} dBFS 60 ms after the mute"
        );
        assert!(bob > -40.0, "bob went too: {bob:.1} dBFS");
    }
    until(&a, "ada told she is muted", |r| r.meeting.muted == [a.id()]).await;
    // Ada cannot lift it herself.
    let r = a
        .acts()
        .meet(MeetingAct::Unmute { who: a.id() })
        .await
        .unwrap();
    assert!(matches!(r, MeetingResult::Refused { .. }), "{r:?}");

    let (lifted_at, r) = m.meet(MeetingAct::Unmute { who: a.id() }).await;
    assert!(done(&r), "{r:?}");
    tokio::time::sleep(Duration::from_millis(400)).await;
    for e in [&e1, &e2] {
        let back = e.between(lifted_at + Duration::from_millis(60), Instant::now());
        let quietest = back.iter().map(|f| tone_dbfs(f, A_HZ)).fold(0.0, f64::min);
        println!("after the lift (from 60 ms on): ada at least {quietest:.1} dBFS");
        assert!(
            quietest > -40.0,
            "ada not back 60 ms after the lift: {quietest:.1} dBFS"
        );
    }
    // Every act is in /stats: who, what, to whom.
    let stats = host.host_stats().await.unwrap();
    let acts: Vec<(&str, u64, Option<u64>)> = stats
        .moderation
        .iter()
        .map(|x| (x.act.as_str(), x.by, x.who))
        .collect();
    assert_eq!(
        acts,
        [("mute", m.id, Some(a.id())), ("unmute", m.id, Some(a.id()))]
    );
}

#[actix_rt::test]
async fn a_listeners_own_volume_and_ignore_change_its_mix_alone() {
    let host = meeting_host().await;
    let e1 = Ear::join(&host, "ear1", Vec3::ZERO, false).await;
    let e2 = Ear::join(&host, "ear2", Vec3::new(0.0, 0.0, 1.5), false).await;
    let a = actors::join(talker(&host, "ada", 1.5, 0.0, A_HZ as f32))
        .await
        .unwrap();
    let _b = actors::join(talker(&host, "bob", -4.0, 0.0, B_HZ as f32))
        .await
        .unwrap();
    tokio::time::sleep(Duration::from_millis(1500)).await;
    let window = |e: &Ear, from: Instant| e.between(from, from + Duration::from_millis(800));
    let t = Instant::now() - Duration::from_millis(800);
    let (full1, full2) = (
        mean_dbfs(&window(&e1, t), A_HZ),
        mean_dbfs(&window(&e2, t), A_HZ),
    );

    let (at, r) = e1
        .meet(MeetingAct::Volume {
            who: a.id(),
            percent: 50.0,
        })
        .await;
    assert!(done(&r), "{r:?}");
    tokio::time::sleep(Duration::from_millis(1000)).await;
    let from = at + Duration::from_millis(100);
    let (half1, same2) = (
        mean_dbfs(&window(&e1, from), A_HZ),
        mean_dbfs(&window(&e2, from), A_HZ),
    );
    let bob1 = (
        mean_dbfs(&window(&e1, t), B_HZ),
        mean_dbfs(&window(&e1, from), B_HZ),
    );
    println!(
        "ada at 50% for ear1: {full1:.1} → {half1:.1} dBFS ({:+.2} dB); ear2 {full2:.1} → {same2:.1} dBFS; bob for ear1 {:.1} → {:.1}",
        half1 - full1,
        bob1.0,
        bob1.1
    );
    assert!(
        (half1 - full1 + 6.0).abs() <= 1.0,
        "50% is {:+.2} dB",
        half1 - full1
    );
    assert!(
        (same2 - full2).abs() <= 1.0,
        "ear2's mix changed by {:+.2} dB",
        same2 - full2
    );
    assert!((bob1.1 - bob1.0).abs() <= 1.0, "bob changed for ear1");

    let (at, r) = e1.meet(MeetingAct::Ignore { who: a.id() }).await;
    assert!(done(&r), "{r:?}");
    tokio::time::sleep(Duration::from_millis(600)).await;
    let from = at + Duration::from_millis(60);
    let ignored = loudest(&e1.between(from, Instant::now()), A_HZ);
    let other = mean_dbfs(&e2.between(from, Instant::now()), A_HZ);
    println!("ada ignored by ear1: at most {ignored:.1} dBFS for it, {other:.1} dBFS for ear2");
    assert!(ignored < -60.0, "ignored ada at {ignored:.1} dBFS");
    assert!(other > -40.0, "ear2 lost ada too: {other:.1} dBFS");

    // Hostile values: errors, and the ear is served on.
    for bad in [1e9f32, -1.0, f32::NAN, f32::INFINITY] {
        e1.out
            .send(ClientMsg::Meeting(net::MeetingMsg {
                seq: 999,
                act: MeetingAct::Volume {
                    who: a.id(),
                    percent: bad,
                },
            }))
            .unwrap();
    }
    let (_, r) = e1.meet(MeetingAct::Ignore { who: 123_456 }).await;
    assert!(
        matches!(
            r,
            MeetingResult::Refused {
                reason: MeetingRefusal::UnknownMember { id: 123_456 },
                ..
            }
        ),
        "{r:?}"
    );
    let (_, r) = e1
        .meet(MeetingAct::Volume {
            who: e1.id,
            percent: 50.0,
        })
        .await;
    assert!(matches!(r, MeetingResult::Refused { .. }), "{r:?}");
    assert!(
        e1.outcomes
            .lock()
            .unwrap()
            .iter()
            .all(|(_, o)| o.seq != 999),
        "bad values got outcomes"
    );
    let (_, r) = e1.meet(MeetingAct::Unignore { who: a.id() }).await;
    assert!(done(&r));
    assert!(e1.closed.lock().unwrap().is_none());
}

#[actix_rt::test]
async fn a_removed_member_is_closed_with_the_reason_and_stays_out() {
    let host = meeting_host().await;
    let m = moderator(&host, "mod").await;
    let mut bob = client(&host, "bob").await;
    let mut cy = client(&host, "cy").await;
    let bob_id = bob.id();
    let token = bob.welcome().resume_token.clone();
    // Not for a member who is not a moderator.
    let r = meet(
        &cy,
        MeetingAct::Remove {
            who: bob_id,
            reason: "no".into(),
        },
    )
    .await;
    assert!(matches!(r, MeetingResult::Refused { .. }), "{r:?}");
    let r = meet(
        &m,
        MeetingAct::Remove {
            who: bob_id,
            reason: "shouting over everyone".into(),
        },
    )
    .await;
    assert!(done(&r), "{r:?}");
    let ev = bob
        .wait_for(SOON, |e| matches!(e, actors::ClientEvent::Closed { .. }))
        .await;
    let Some(actors::ClientEvent::Closed { reason }) = ev else {
        panic!("bob not closed: {ev:?}")
    };
    assert!(
        reason.contains("removed by mod: shouting over everyone"),
        "{reason}"
    );
    let left = cy.wait_for(SOON, is_left(bob_id)).await;
    assert!(
        matches!(
            left,
            Some(actors::ClientEvent::MemberLeft {
                reason: net::LeaveReason::Removed,
                ..
            })
        ),
        "{left:?}"
    );
    // Its resume token, and its name, are refused from now on.
    let mut raw = Raw::connect(&host, Encoding::Json).await;
    let mut h = hello("bobby", Encoding::Json);
    h.resume = Some(token);
    raw.send(&ClientMsg::Hello(h)).await;
    match raw.recv_skipping_pings().await {
        Recv::Msg(ServerMsg::Reject(r)) => {
            assert!(matches!(r.reason, net::RejectReason::Removed(_)), "{r:?}")
        }
        _ => panic!("the removed member's token was taken"),
    }
    let e = actors::join(opts(&host, "bob"))
        .await
        .err()
        .expect("refused");
    assert!(e.to_string().contains("removed"), "{e}");
    assert!(
        m.report()
            .meeting
            .notice
            .unwrap_or_default()
            .contains("removed bob")
    );
}

#[actix_rt::test]
async fn a_locked_room_refuses_newcomers_with_the_reason_and_takes_back_a_member_resuming() {
    let host = meeting_host().await;
    let m = moderator(&host, "mod").await;
    let proxy = Cutter::start(host.addr()).await;
    let mut eve = actors::join(actors::JoinOptions::new(proxy.url(), "eve"))
        .await
        .unwrap();
    let r = meet(&eve, MeetingAct::Lock).await;
    assert!(matches!(r, MeetingResult::Refused { .. }), "{r:?}");
    assert!(done(&meet(&m, MeetingAct::Lock).await));
    until(&eve, "the lock shown", |r| r.meeting.locked).await;
    let e = actors::join(opts(&host, "dan"))
        .await
        .err()
        .expect("locked out");
    let msg = e.to_string();
    assert!(msg.contains("locked") && msg.contains("unlock"), "{msg}");
    // Eve's connection drops; she comes back within her window.
    let id = eve.id();
    proxy.cut();
    let back = eve
        .wait_for(SOON, |e| {
            matches!(e, actors::ClientEvent::Reconnected { .. })
        })
        .await;
    assert_eq!(
        back,
        Some(actors::ClientEvent::Reconnected { id, resumed: true })
    );
    assert!(done(&meet(&m, MeetingAct::Unlock).await));
    let dan = actors::join(opts(&host, "dan")).await.expect("unlocked");
    until(&dan, "the unlocked state", |r| {
        !r.meeting.locked && r.meeting.moderators == [m.id()]
    })
    .await;
}

#[actix_rt::test]
async fn ones_own_mute_is_shown_and_ones_mix_is_kept_across_a_resume() {
    let host = meeting_host().await;
    let proxy = Cutter::start(host.addr()).await;
    let mut eo = talking(actors::JoinOptions::new(proxy.url(), "eve"), A_HZ as f32);
    eo.start = Viewpoint::new(Vec3::new(1.0, 0.0, 0.0), 0.0);
    let mut eve = actors::join(eo).await.unwrap();
    let bob = client(&host, "bob").await;
    until(&eve, "bob", |r| r.peers.len() == 1).await;
    assert!(done(
        &meet(
            &eve,
            MeetingAct::Volume {
                who: bob.id(),
                percent: 150.0
            }
        )
        .await
    ));
    assert!(done(
        &meet(&eve, MeetingAct::SelfMute { muted: true }).await
    ));
    until(&bob, "eve shown muted", |r| {
        r.meeting.self_muted == [eve.id()]
    })
    .await;
    // Muted, eve sends no voice: the host's mixer gets none of hers.
    tokio::time::sleep(Duration::from_millis(100)).await;
    let heard = |s: &actors::AudioStats| s.streams.get(&eve.id()).map_or(0, |s| s.received);
    let before = heard(&host.audio_stats().await.unwrap());
    tokio::time::sleep(Duration::from_millis(300)).await;
    let after = heard(&host.audio_stats().await.unwrap());
    assert!(before > 0, "eve talked before");
    assert_eq!(after, before, "a muted mic sends");
    proxy.cut();
    let back = eve
        .wait_for(SOON, |e| {
            matches!(e, actors::ClientEvent::Reconnected { .. })
        })
        .await;
    assert!(
        matches!(
            back,
            Some(actors::ClientEvent::Reconnected { resumed: true, .. })
        ),
        "{back:?}"
    );
    until(&eve, "the mix given back", |r| {
        r.mix.volumes == [(bob.id(), 150.0)]
    })
    .await;
    assert!(done(
        &meet(&eve, MeetingAct::SelfMute { muted: false }).await
    ));
    until(&bob, "eve shown unmuted", |r| {
        r.meeting.self_muted.is_empty()
    })
    .await;
}
