//! The room's invariants under any sequence of intents from many actors,
//! valid or not: nothing panics, one sitter per chair and one chair per
//! sitter, versions only rise (by one per applied change), a refusal
//! changes nothing, and replaying the applied changes (what the host does
//! from its store at start) rebuilds the very same room. Under either rule
//! for clearing strokes: by default nobody's strokes are ever removed but
//! by their author, and a zone that says `everyone` clears whole slides.

use std::collections::BTreeSet;

use glam::{Vec2, Vec3};
use proptest::prelude::*;

use super::room::{Actor, Change, ClearRule, Expression, Intent, Room, SlideTo};
use super::slideboard::BoardAction;
use crate::scene::conference_room;

/// One step: who acts, where they stand, what they ask.
#[derive(Debug, Clone)]
struct Step {
    actor: u64,
    pos: Vec2,
    heading: f32,
    intent: Intent,
}

fn chair_name() -> impl Strategy<Value = Option<String>> {
    prop_oneof![
        Just(None),
        (1..=8u32).prop_map(|i| Some(format!("chair{i}"))),
        Just(Some("no-such-chair".to_string())),
    ]
}

fn board_name() -> impl Strategy<Value = String> {
    prop_oneof![4 => Just("board".to_string()), 1 => Just("nope".to_string())]
}

fn action() -> impl Strategy<Value = BoardAction> {
    prop_oneof![
        Just(BoardAction::Next),
        Just(BoardAction::Prev),
        Just(BoardAction::Clear)
    ]
}

fn sensor_id(a: BoardAction) -> &'static str {
    match a {
        BoardAction::Next => "board.next",
        BoardAction::Prev => "board.prev",
        BoardAction::Clear => "board.clear",
    }
}

fn intent() -> impl Strategy<Value = Intent> {
    let room = conference_room();
    let board = room.boards["board"].clone();
    prop_oneof![
        2 => (
            board_name(),
            prop_oneof![
                Just(SlideTo::Next),
                Just(SlideTo::Prev),
                (0..6u32).prop_map(SlideTo::Index)
            ]
        )
            .prop_map(|(board, to)| Intent::Slide { board, to }),
        2 => (
            board_name(),
            prop::collection::vec((-0.1f32..1.1, -0.1f32..1.1), 0..8),
            0.0f32..0.05
        )
            .prop_map(|(board, pts, width)| Intent::Stroke {
                board,
                points: pts.into_iter().map(|(x, y)| Vec2::new(x, y)).collect(),
                colour: [200, 30, 30],
                width,
            }),
        1 => board_name().prop_map(|board| Intent::ClearStrokes { board }),
        3 => chair_name().prop_map(|chair| Intent::Sit { chair }),
        2 => Just(Intent::Stand),
        3 => (action(), -0.3f32..0.3, -0.3f32..0.3).prop_map(move |(a, dx, dy)| Intent::Touch {
            sensor: sensor_id(a).to_string(),
            point: board.button_world(a) + Vec3::new(dx, dy, 0.0),
            normal: board.normal_world(),
        }),
        1 => prop_oneof![
            Just(Expression::Wave),
            Just(Expression::Nod),
            (-120.0f32..120.0, -200.0f32..200.0)
                .prop_map(|(pitch_deg, yaw_deg)| Expression::Look { pitch_deg, yaw_deg }),
        ]
        .prop_map(|gesture| Intent::Express { gesture }),
    ]
}

fn step() -> impl Strategy<Value = Step> {
    (
        1..=5u64,
        (-6.0f32..6.0, -6.0f32..6.0),
        -3.2f32..3.2,
        intent(),
    )
        .prop_map(|(actor, (x, z), heading, intent)| Step {
            actor,
            pos: Vec2::new(x, z),
            heading,
            intent,
        })
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(256))]

    #[test]
    fn any_intents_from_many_actors_keep_the_room_consistent(
        steps in prop::collection::vec(step(), 1..80),
        everyone in any::<bool>(),
    ) {
        let mut fresh = conference_room();
        fresh.clear = if everyone { ClearRule::Everyone } else { ClearRule::Author };
        let mut room = fresh.clone();
        let mut log = Vec::new();
        for s in &steps {
            let actor = Actor::average(s.actor, Vec3::new(s.pos.x, 0.0, s.pos.y), s.heading);
            let before = room.clone();
            match room.apply(&actor, &s.intent) {
                Ok(applied) => {
                    prop_assert_eq!(applied.actor, s.actor, "the change is the actor's own");
                    if applied.version > 0 {
                        let was = before.versions.get(&applied.object).copied().unwrap_or(0);
                        prop_assert_eq!(applied.version, was + 1, "{} rose by one", applied.object);
                        prop_assert_eq!(room.versions.get(&applied.object), Some(&applied.version));
                    }
                    for (object, v) in &before.versions {
                        if *object != applied.object {
                            prop_assert_eq!(room.versions.get(object), Some(v), "{} untouched", object);
                        }
                    }
                    match (&applied.change, fresh.clear) {
                        (Change::Cleared { .. }, ClearRule::Author) => {
                            prop_assert!(false, "a whole slide cleared under the author rule");
                        }
                        (Change::ClearedOwn { author, .. }, rule) => {
                            prop_assert_eq!(rule, ClearRule::Author);
                            prop_assert_eq!(*author, s.actor, "one clears only one's own");
                        }
                        _ => {}
                    }
                    if fresh.clear == ClearRule::Author {
                        prop_assert_eq!(
                            others_strokes(&before, s.actor),
                            others_strokes(&room, s.actor),
                            "only an author removes its strokes"
                        );
                    }
                    log.push(applied);
                }
                Err(_) => prop_assert_eq!(&room, &before, "a refusal changes nothing"),
            }
            let sitters: BTreeSet<_> = room.seated.values().collect();
            prop_assert_eq!(sitters.len(), room.seated.len(), "one chair per sitter: {:?}", room.seated);
            for chair in room.seated.keys() {
                prop_assert!(room.chairs.contains_key(chair), "a sitter on a chair that exists");
            }
        }
        let mut replayed = fresh;
        for applied in &log {
            prop_assert!(replayed.redo(applied), "the log replays: {:?}", applied);
        }
        prop_assert_eq!(replayed, room, "replaying the applied log rebuilds the room");
    }
}

/// Every slide's strokes but `who`'s.
fn others_strokes(room: &Room, who: u64) -> Vec<Vec<super::slideboard::Stroke>> {
    room.boards
        .values()
        .flat_map(|b| &b.strokes)
        .map(|slide| slide.iter().filter(|k| k.author != who).cloned().collect())
        .collect()
}
