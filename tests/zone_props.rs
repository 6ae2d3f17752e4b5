//! The zone under random valid traffic from many members: states, every
//! kind of intent (many refused), pings, members leaving and new ones
//! joining, in both encodings. Whatever the sequence, the host never stops
//! serving, and what every member sees keeps the zone's invariants:
//!
//! - one pilot per avatar: a relayed state carries the id of the member
//!   that sent it, never the receiver's own, and only positions that member
//!   sent;
//! - one sitter per chair and one chair per sitter, in every member's
//!   replay of the changes it was sent;
//! - versions only rise, by one per change, and every member present
//!   throughout sees the same changes in the same order;
//! - every intent gets exactly one outcome, and an applied one is the
//!   change everyone saw;
//! - a member who joins afterwards is welcomed with the room every member
//!   rebuilt from its welcome and the changes since;
//! - strokes are cleared as the zone's rule says: by default a change
//!   never removes a stroke but its author's, and a zone that says
//!   `everyone` clears whole slides.

mod common;

use std::collections::{BTreeMap, HashMap};
use std::time::Duration;

use actors::Host;
use common::*;
use futures_util::StreamExt;
use glam::{Vec2, Vec3};
use net::{ClientMsg, Encoding, Frame, IntentMsg, Limits, Outcome, ServerMsg};
use proptest::prelude::*;
use tokio_tungstenite::tungstenite::Message;
use world::objects::slideboard::BoardAction;
use world::objects::{Applied, Change, ClearRule, Expression, Intent, Room, SlideTo};
use world::{AvatarId, AvatarState, yaw_quat};

#[derive(Debug, Clone)]
enum Op {
    State {
        pos: Vec2,
        heading: f32,
    },
    Intent(Intent),
    Ping,
    /// The member leaves; a new one joins in its place.
    Rejoin,
}

fn sensor(a: BoardAction) -> &'static str {
    match a {
        BoardAction::Next => "board.next",
        BoardAction::Prev => "board.prev",
        BoardAction::Clear => "board.clear",
    }
}

fn intent() -> impl Strategy<Value = Intent> {
    let board = world::scene::conference_room().boards["board"].clone();
    prop_oneof![
        prop_oneof![
            Just(SlideTo::Next),
            Just(SlideTo::Prev),
            (0..5u32).prop_map(SlideTo::Index)
        ]
        .prop_map(|to| Intent::Slide {
            board: "board".into(),
            to
        }),
        prop::collection::vec((0.0f32..1.0, 0.0f32..1.0), 1..6).prop_map(|pts| Intent::Stroke {
            board: "board".into(),
            points: pts.into_iter().map(|(x, y)| Vec2::new(x, y)).collect(),
            colour: [20, 20, 200],
            width: 0.01,
        }),
        Just(Intent::ClearStrokes {
            board: "board".into()
        }),
        prop_oneof![
            Just(None),
            (1..=8u32).prop_map(|i| Some(format!("chair{i}"))),
        ]
        .prop_map(|chair| Intent::Sit { chair }),
        Just(Intent::Stand),
        prop_oneof![
            Just(BoardAction::Next),
            Just(BoardAction::Prev),
            Just(BoardAction::Clear)
        ]
        .prop_map(move |a| Intent::Touch {
            sensor: sensor(a).into(),
            point: board.button_world(a),
            normal: board.normal_world(),
        }),
        prop_oneof![Just(Expression::Wave), Just(Expression::Nod)]
            .prop_map(|gesture| Intent::Express { gesture }),
    ]
}

fn op() -> impl Strategy<Value = Op> {
    prop_oneof![
        4 => ((-5.5f32..5.5, -5.5f32..5.5), -3.1f32..3.1)
            .prop_map(|((x, z), heading)| Op::State { pos: Vec2::new(x, z), heading }),
        6 => intent().prop_map(Op::Intent),
        1 => Just(Op::Ping),
        1 => Just(Op::Rejoin),
    ]
}

/// One connection, and everything it sent and was sent.
struct Member {
    raw: Raw,
    id: AvatarId,
    /// Present from the first step to the last.
    throughout: bool,
    /// The room as this member knows it: its welcome, then every change.
    room: Room,
    changes: Vec<Applied>,
    intents: HashMap<u32, Intent>,
    outcomes: HashMap<u32, Vec<Outcome>>,
    next_seq: u32,
    pongs: u64,
}

async fn join(host: &Host, name: &str, encoding: Encoding, throughout: bool) -> Member {
    let mut raw = Raw::connect(host, encoding).await;
    raw.send(&ClientMsg::Hello(hello(name, encoding))).await;
    loop {
        match raw.recv().await {
            Recv::Msg(ServerMsg::Welcome(w)) => {
                return Member {
                    raw,
                    id: w.you,
                    throughout,
                    room: w.room,
                    changes: Vec::new(),
                    intents: HashMap::new(),
                    outcomes: HashMap::new(),
                    next_seq: 1,
                    pongs: 0,
                };
            }
            Recv::Msg(_) => {}
            Recv::Closed(r) => panic!("{name} refused: {r:?}"),
        }
    }
}

/// Everything the member's socket holds, until it is quiet for `quiet`.
async fn drain(m: &mut Member, quiet: Duration, sent: &HashMap<AvatarId, Vec<Vec3>>) {
    let limits = Limits {
        max_message_bytes: usize::MAX,
    };
    while let Ok(next) = tokio::time::timeout(quiet, m.raw.ws.next()).await {
        let frame = match &next {
            Some(Ok(Message::Text(t))) => Frame::Text(t.as_str()),
            Some(Ok(Message::Binary(b))) if net::is_voice(b) => continue,
            Some(Ok(Message::Binary(b))) => Frame::Binary(b),
            Some(Ok(_)) => continue,
            other => panic!("member {} lost its connection: {other:?}", m.id),
        };
        let msg: ServerMsg =
            net::decode(frame, None, &limits).expect("the host sends valid messages");
        match msg {
            ServerMsg::State(s) => {
                assert_ne!(s.id, m.id, "member {} was sent its own state", m.id);
                let theirs = sent
                    .get(&s.id)
                    .unwrap_or_else(|| panic!("a state for {}, who sent none", s.id));
                assert!(
                    theirs.contains(&s.state.pos_world),
                    "member {} was sent a position {} never sent: {:?}",
                    s.id,
                    s.state.pos_world,
                    theirs
                );
            }
            ServerMsg::Changed(applied) => {
                if applied.version > 0 {
                    let was = m.room.versions.get(&applied.object).copied().unwrap_or(0);
                    assert_eq!(
                        applied.version,
                        was + 1,
                        "member {} saw {} go from version {was} to {}",
                        m.id,
                        applied.object,
                        applied.version
                    );
                }
                match &applied.change {
                    Change::Sat { chair, who } => {
                        assert!(
                            !m.room.seated.contains_key(chair),
                            "member {} saw {who} sit on {chair}, taken by {:?}",
                            m.id,
                            m.room.seated.get(chair)
                        );
                        assert_eq!(
                            m.room.seat_of(*who),
                            None,
                            "member {} saw {who} sit on two chairs",
                            m.id
                        );
                    }
                    Change::Stood { chair, who } => assert_eq!(
                        m.room.seated.get(chair),
                        Some(who),
                        "member {} saw {who} stand from {chair} without sitting there",
                        m.id
                    ),
                    _ => {}
                }
                match (&applied.change, m.room.clear) {
                    (Change::Cleared { .. }, ClearRule::Author) => {
                        panic!(
                            "member {} saw a whole slide cleared under the author rule",
                            m.id
                        )
                    }
                    (Change::ClearedOwn { author, .. }, rule) => {
                        assert_eq!(rule, ClearRule::Author, "{applied:?}");
                        assert_eq!(*author, applied.actor, "one clears only one's own");
                    }
                    _ => {}
                }
                let others_before = others_strokes(&m.room, applied.actor);
                assert!(m.room.redo(&applied), "a change to a known object");
                if m.room.clear == ClearRule::Author {
                    assert_eq!(
                        others_before,
                        others_strokes(&m.room, applied.actor),
                        "member {} saw {} remove strokes not its own",
                        m.id,
                        applied.actor
                    );
                }
                m.changes.push(applied);
            }
            ServerMsg::Outcome(o) => m.outcomes.entry(o.seq).or_default().push(o.outcome),
            ServerMsg::Pong(_) => m.pongs += 1,
            ServerMsg::Error(e) => panic!("member {} sent something wrong: {e:?}", m.id),
            ServerMsg::Closing(c) => panic!("the host closed: {c:?}"),
            _ => {}
        }
    }
}

/// Every slide's strokes but `who`'s.
fn others_strokes(room: &Room, who: AvatarId) -> Vec<Vec<world::objects::Stroke>> {
    room.boards
        .values()
        .flat_map(|b| &b.strokes)
        .map(|slide| slide.iter().filter(|k| k.author != who).cloned().collect())
        .collect()
}

async fn run(ops: Vec<(usize, Op)>, encodings: Vec<bool>, clear: ClearRule) {
    let host = host_with(|c| {
        c.room.clear = clear;
        // Raw members answer no pings: keep them from timing out mid-case.
        c.session.heartbeat = Duration::from_secs(5);
        c.session.timeout = Duration::from_secs(30);
    })
    .await;
    let enc = |b: bool| if b { Encoding::Json } else { Encoding::Binary };
    let mut members = Vec::new();
    for (i, json) in encodings.iter().enumerate() {
        members.push(join(&host, &format!("m{i}"), enc(*json), true).await);
    }
    let mut sent: HashMap<AvatarId, Vec<Vec3>> = HashMap::new();
    let mut joined = members.len();
    let mut pings: HashMap<AvatarId, u64> = HashMap::new();
    for (who, op) in ops {
        let k = who % members.len();
        match op {
            Op::State { pos, heading } => {
                let m = &mut members[k];
                let pos_world = Vec3::new(pos.x, 0.0, pos.y);
                sent.entry(m.id).or_default().push(pos_world);
                let state = AvatarState {
                    time_us: 1_000 * sent[&m.id].len() as u64,
                    pos_world,
                    orientation: yaw_quat(heading),
                    ..AvatarState::default()
                };
                m.raw.send(&ClientMsg::State(state)).await;
            }
            Op::Intent(intent) => {
                let m = &mut members[k];
                let seq = m.next_seq;
                m.next_seq += 1;
                m.intents.insert(seq, intent.clone());
                m.raw
                    .send(&ClientMsg::Intent(IntentMsg { seq, intent }))
                    .await;
            }
            Op::Ping => {
                let m = &mut members[k];
                *pings.entry(m.id).or_default() += 1;
                m.raw.send(&ClientMsg::Ping(net::Ping { nonce: 5 })).await;
            }
            Op::Rejoin => {
                let json = members[k].raw.encoding == Encoding::Json;
                members[k]
                    .raw
                    .send(&ClientMsg::Leave(net::Leave {
                        reason: "property test".into(),
                    }))
                    .await;
                joined += 1;
                let mut fresh = join(&host, &format!("m{joined}"), enc(!json), false).await;
                // Whatever the leaver was sent is no longer checked; its
                // replacement starts from its own welcome.
                std::mem::swap(&mut members[k], &mut fresh);
            }
        }
        // Keep the sockets moving, so no buffer fills while others talk.
        for m in &mut members {
            drain(m, Duration::from_millis(1), &sent).await;
        }
    }
    for m in &mut members {
        drain(m, Duration::from_millis(400), &sent).await;
    }

    // Every intent got one outcome; an applied one is the change all saw.
    for m in &members {
        for (seq, intent) in &m.intents {
            let outcomes = m.outcomes.get(seq).map_or(&[][..], Vec::as_slice);
            assert_eq!(
                outcomes.len(),
                1,
                "member {} intent {seq} {intent:?}: {outcomes:?}",
                m.id
            );
            if let Outcome::Applied { object, version } = &outcomes[0] {
                assert!(
                    m.changes
                        .iter()
                        .any(|c| c.actor == m.id && &c.object == object && c.version == *version),
                    "member {}: applied {object} v{version} but no such change was broadcast",
                    m.id
                );
            }
        }
        assert_eq!(
            m.pongs,
            pings.get(&m.id).copied().unwrap_or(0),
            "member {} pongs",
            m.id
        );
    }
    // Those present throughout saw one history.
    let throughout: Vec<&Member> = members.iter().filter(|m| m.throughout).collect();
    for pair in throughout.windows(2) {
        assert_eq!(
            pair[0].changes, pair[1].changes,
            "members see changes in one order"
        );
    }
    // A newcomer is welcomed with the room everyone rebuilt, and with the
    // members that are there, each once.
    let mut late = Raw::connect(&host, Encoding::Binary).await;
    late.send(&ClientMsg::Hello(hello("late", Encoding::Binary)))
        .await;
    let welcome = loop {
        match late.recv().await {
            Recv::Msg(ServerMsg::Welcome(w)) => break w,
            Recv::Msg(_) => {}
            Recv::Closed(r) => panic!("the newcomer was refused: {r:?}"),
        }
    };
    for m in &members {
        assert_eq!(
            shared(&m.room),
            shared(&welcome.room),
            "member {}'s room and the host's",
            m.id
        );
    }
    let mut ids: Vec<AvatarId> = welcome.members.iter().map(|m| m.id).collect();
    ids.sort_unstable();
    let mut expected: Vec<AvatarId> = members.iter().map(|m| m.id).collect();
    expected.sort_unstable();
    assert_eq!(ids, expected, "the roster holds each present member once");
    host.shutdown("the case is over").await;
}

/// The room's shared state: who sits where, each board's slide and
/// strokes, every version.
fn shared(
    room: &Room,
) -> (
    BTreeMap<String, AvatarId>,
    Vec<String>,
    BTreeMap<String, u64>,
) {
    let boards = room
        .boards
        .iter()
        .map(|(id, b)| format!("{id}: slide {} strokes {:?}", b.current, b.strokes))
        .collect();
    (room.seated.clone(), boards, room.versions.clone())
}

proptest! {
    #![proptest_config(ProptestConfig {
        cases: 12,
        // Each case starts a host: shrinking a failure is worth a few more.
        max_shrink_iters: 64,
        ..ProptestConfig::default()
    })]

    #[test]
    fn random_traffic_from_many_members_keeps_the_zone_consistent(
        encodings in prop::collection::vec(any::<bool>(), 2..5),
        ops in prop::collection::vec((0..5usize, op()), 1..50),
        everyone in any::<bool>(),
    ) {
        let clear = if everyone { ClearRule::Everyone } else { ClearRule::Author };
        actix_rt::System::new().block_on(run(ops, encodings, clear));
    }
}
