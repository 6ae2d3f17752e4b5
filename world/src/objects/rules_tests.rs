//! The room's rules, as the shared-objects issue states them, on the
//! built-in conference room.

use glam::{Vec2, Vec3};

use super::room::{Actor, Change, Gesture, Intent, Refusal, Room, SlideTo};
use super::slideboard::BoardAction;
use crate::scene::{conference_room, parse};

fn room() -> Room {
    conference_room()
}

/// An actor standing `d` metres in front of the board's next button.
fn in_front_of_next(room: &Room, id: u64, d: f32) -> Actor {
    let b = &room.boards["board"];
    let button = b.button_world(BoardAction::Next);
    let pos = Vec3::new(button.x, 0.0, button.z) + b.normal_world() * d;
    Actor::average(id, pos, std::f32::consts::PI)
}

fn touch_next(room: &Room) -> Intent {
    let b = &room.boards["board"];
    Intent::Touch {
        sensor: "board.next".into(),
        point: b.button_world(BoardAction::Next),
        normal: b.normal_world(),
    }
}

#[test]
fn within_reach_presses_in_range_points_beyond_is_refused() {
    let mut r = room();
    let a = in_front_of_next(&r, 1, 0.5);
    let done = r.apply(&a, &touch_next(&r)).unwrap();
    assert_eq!(
        done.change,
        Change::Slide {
            board: "board".into(),
            index: 1
        }
    );
    assert!(
        matches!(done.gesture, Some(Gesture::Press { .. })),
        "{done:?}"
    );
    assert_eq!((done.object.as_str(), done.version), ("board", 1));

    let b = in_front_of_next(&r, 2, 4.0);
    let done = r.apply(&b, &touch_next(&r)).unwrap();
    assert_eq!(
        done.change,
        Change::Slide {
            board: "board".into(),
            index: 2
        }
    );
    let button = r.boards["board"].button_world(BoardAction::Next);
    match done.gesture {
        Some(Gesture::Point { target }) => assert!((target - button).length() < 1e-6),
        g => panic!("expected a point, got {g:?}"),
    }

    let c = in_front_of_next(&r, 3, 10.0);
    let before = r.clone();
    match r.apply(&c, &touch_next(&r)) {
        Err(Refusal::OutOfRange {
            distance, range, ..
        }) => {
            assert!((distance - 10.0).abs() < 0.1 && (range - 6.0).abs() < 1e-6);
            let msg = Refusal::OutOfRange {
                sensor: "board.next".into(),
                distance,
                range,
            }
            .to_string();
            assert!(msg.contains("10.0 m") && msg.contains("6.0 m"), "{msg}");
        }
        other => panic!("{other:?}"),
    }
    assert_eq!(r, before, "a refusal changes nothing");
}

#[test]
fn two_sitters_one_chair_exactly_one_sits() {
    let mut r = room();
    let at = r.chairs["chair2"].position + Vec3::Z * 0.5;
    let a = Actor::average(1, at, 0.0);
    let b = Actor::average(2, at, 0.0);
    let sit = Intent::Sit {
        chair: Some("chair2".into()),
    };
    assert!(r.apply(&a, &sit).is_ok());
    assert_eq!(
        r.apply(&b, &sit),
        Err(Refusal::Taken {
            chair: "chair2".into(),
            by: 1
        })
    );
    assert_eq!(
        r.apply(&a, &sit),
        Err(Refusal::AlreadySitting {
            chair: "chair2".into()
        })
    );
    // "sit" alone finds the nearest free chair.
    let done = r.apply(&b, &Intent::Sit { chair: None }).unwrap();
    assert_ne!(done.object, "chair2");
    assert!(matches!(done.gesture, Some(Gesture::Sit { .. })));
    assert!(r.apply(&a, &Intent::Stand).is_ok());
    assert_eq!(r.apply(&a, &Intent::Stand), Err(Refusal::NotSitting));
    let far = Actor::average(3, Vec3::new(5.5, 0.0, 5.5), 0.0);
    assert!(matches!(
        r.apply(&far, &Intent::Sit { chair: None }),
        Err(Refusal::NoFreeChair { .. })
    ));
}

#[test]
fn strokes_keep_the_order_they_were_applied_in() {
    let mut r = room();
    for (i, who) in [1u64, 2, 3, 1, 2, 3].iter().enumerate() {
        let a = Actor::average(*who, Vec3::ZERO, 0.0);
        let y = i as f32 / 10.0;
        let s = Intent::Stroke {
            board: "board".into(),
            points: vec![Vec2::new(0.1, y), Vec2::new(0.9, y)],
            colour: [255, 0, 0],
            width: 0.01,
        };
        assert_eq!(r.apply(&a, &s).unwrap().version, i as u64 + 1);
    }
    let authors: Vec<u64> = r.boards["board"].strokes[0]
        .iter()
        .map(|s| s.author)
        .collect();
    assert_eq!(authors, [1, 2, 3, 1, 2, 3]);
}

fn drawn_by(who: &[u64]) -> Room {
    let mut r = room();
    for (i, who) in who.iter().enumerate() {
        let y = i as f32 / 10.0;
        r.apply(
            &Actor::average(*who, Vec3::ZERO, 0.0),
            &Intent::Stroke {
                board: "board".into(),
                points: vec![Vec2::new(0.1, y), Vec2::new(0.9, y)],
                colour: [255, 0, 0],
                width: 0.01,
            },
        )
        .unwrap();
    }
    r
}

fn authors(r: &Room) -> Vec<u64> {
    r.boards["board"].strokes[0]
        .iter()
        .map(|s| s.author)
        .collect()
}

#[test]
fn by_default_a_clear_takes_only_the_clearers_own_strokes() {
    use crate::objects::room::ClearRule;
    let mut r = drawn_by(&[1, 2, 3, 1, 2]);
    assert_eq!(r.clear, ClearRule::Author);
    let clear = Intent::ClearStrokes {
        board: "board".into(),
    };
    let done = r
        .apply(&Actor::average(1, Vec3::ZERO, 0.0), &clear)
        .unwrap();
    assert_eq!(
        done.change,
        Change::ClearedOwn {
            board: "board".into(),
            slide: 0,
            author: 1
        }
    );
    assert_eq!(authors(&r), [2, 3, 2], "the others' strokes stay, in order");
    // One with no strokes there may not clear the others': refused, with
    // the rule named, and nothing changes.
    let before = r.clone();
    let e = r
        .apply(&Actor::average(4, Vec3::ZERO, 0.0), &clear)
        .unwrap_err();
    assert_eq!(
        e,
        Refusal::NotYourStrokes {
            board: "board".into()
        }
    );
    assert!(e.to_string().contains("clear = \"everyone\""), "{e}");
    assert_eq!(r, before);
    // The board's clear button follows the same rule.
    let sensor = r.sensor("board.clear").unwrap();
    let mut at = Actor::average(3, sensor.position + sensor.normal, 0.0);
    at.pos_world.y = 0.0;
    let touch = Intent::Touch {
        sensor: "board.clear".into(),
        point: sensor.position,
        normal: sensor.normal,
    };
    r.apply(&at, &touch).unwrap();
    assert_eq!(authors(&r), [2, 2]);
    at.id = 4;
    assert!(matches!(
        r.apply(&at, &touch),
        Err(Refusal::NotYourStrokes { .. })
    ));
}

#[test]
fn a_zone_that_says_everyone_lets_anyone_clear_the_slide() {
    use crate::objects::room::ClearRule;
    let mut r = drawn_by(&[1, 2, 3]);
    r.clear = ClearRule::Everyone;
    let done = r
        .apply(
            &Actor::average(4, Vec3::ZERO, 0.0),
            &Intent::ClearStrokes {
                board: "board".into(),
            },
        )
        .unwrap();
    assert!(matches!(done.change, Change::Cleared { slide: 0, .. }));
    assert!(authors(&r).is_empty());
}

#[test]
fn world_files_say_who_may_clear_strokes() {
    use crate::objects::room::ClearRule;
    use crate::scene::parse_world;
    let w = |t: &str| parse_world(&format!("name = \"x\"\n{t}"), "x.toml");
    assert_eq!(w("").unwrap().room.clear, ClearRule::Author);
    assert_eq!(
        w("[strokes]\nclear = \"everyone\"\n").unwrap().room.clear,
        ClearRule::Everyone
    );
    assert_eq!(
        w("[strokes]\nclear = \"author\"\n").unwrap().room.clear,
        ClearRule::Author
    );
    let e = w("[strokes]\nclear = \"owner\"\n").unwrap_err();
    assert!(
        e.to_string().contains("x.toml:3")
            && e.to_string().contains("expected `author` or `everyone`"),
        "{e}"
    );
}

#[test]
fn malformed_intents_are_refused_and_change_nothing() {
    let mut r = room();
    let a = in_front_of_next(&r, 1, 0.5);
    let before = r.clone();
    let long = vec![Vec2::splat(0.5); 100_000];
    for (intent, want) in [
        (
            Intent::Slide {
                board: "nope".into(),
                to: SlideTo::Next,
            },
            "no slideboard called 'nope'",
        ),
        (
            Intent::Stroke {
                board: "board".into(),
                points: long,
                colour: [0; 3],
                width: 0.01,
            },
            "100000 points is over the limit",
        ),
        (
            Intent::Stroke {
                board: "board".into(),
                points: vec![Vec2::new(f32::NAN, 0.0), Vec2::ZERO],
                colour: [0; 3],
                width: 0.01,
            },
            "not a finite number",
        ),
        (
            Intent::Touch {
                sensor: "board.next".into(),
                point: Vec3::splat(f32::NAN),
                normal: Vec3::Z,
            },
            "not a finite number",
        ),
        (
            Intent::Slide {
                board: "board".into(),
                to: SlideTo::Index(9),
            },
            "slide 9 does not exist",
        ),
        (
            Intent::Touch {
                sensor: "board.next".into(),
                point: Vec3::ZERO,
                normal: Vec3::Z,
            },
            "touch the sensor itself",
        ),
        (
            Intent::Sit {
                chair: Some("throne".into()),
            },
            "no chair called 'throne'",
        ),
    ] {
        let e = r.apply(&a, &intent).unwrap_err().to_string();
        assert!(e.contains(want), "'{e}' should say '{want}'");
        assert_eq!(r, before);
    }
}

#[test]
fn reach_finds_the_buttons_by_the_board() {
    let r = room();
    let a = in_front_of_next(&r, 1, 0.4);
    let near: Vec<String> = r
        .sensors_within_reach(&a)
        .into_iter()
        .map(|s| s.id)
        .collect();
    assert!(near.contains(&"board.next".to_string()), "{near:?}");
    assert!(!near.contains(&"board.prev".to_string()));
}

#[test]
fn the_conference_room_is_as_promised() {
    let r = room();
    assert_eq!(r.chairs.len(), 8);
    assert_eq!(r.tables.len(), 1);
    assert!(r.boards["board"].slide_count() >= 3);
}

#[test]
fn bad_world_files_name_the_line_and_the_problem() {
    let cases = [
        (
            "name = \"x\"\n[[chair]]\nid = \"c\"\nposition = [0, 0]\n",
            4,
            "expected an array of length 3",
        ),
        (
            "name = \"x\"\n[[chair]]\nid = \"c\"\nposition = [0, 0, 0]\n[[chair]]\nid = \"c\"\nposition = [1, 0, 0]\n",
            6,
            "used twice (first on line 3)",
        ),
        (
            "name = \"x\"\n[[table]]\nid = \"t\"\nposition = [50, 0, 0]\nsize = [1, 1, 1]\n",
            3,
            "outside the room's bounds",
        ),
        (
            "name = \"x\"\n[[slideboard]]\nid = \"b\"\nposition = [0, 0, 0]\nsize = [2, 1]\n",
            3,
            "has no slides",
        ),
        (
            "name = \"x\"\ncolour = \"red\"\n",
            2,
            "unknown field `colour`",
        ),
        (
            "name = \"x\"\n[[button]]\nid = \"b\"\nposition = [0, 1, 0]\nnormal = [0, 0, 0]\nrange = 2\n",
            3,
            "non-zero vector",
        ),
    ];
    for (text, line, says) in cases {
        let e = parse(text, "room.toml").unwrap_err();
        assert_eq!(e.line, Some(line), "{e}");
        assert!(e.to_string().contains(says), "'{e}' should say '{says}'");
        assert!(
            e.to_string().starts_with(&format!("room.toml:{line}:")),
            "{e}"
        );
    }
}

#[test]
fn world_files_give_chairs_their_boxes_and_buttons_their_ranges() {
    let text = r#"
name = "Small"
[[chair]]
id = "stool"
position = [1, 0, 1]
seat = { centre = [0, 0.6, 0], half_size = [0.2, 0.02, 0.2] }
[[slideboard]]
id = "b"
position = [0, 0, -3]
size = [2, 1]
ranges = { clear = 1.5 }
[[slideboard.slide]]
title = "Hello"
"#;
    let r = parse(text, "small.toml").unwrap();
    assert!((r.chairs["stool"].seat.top().y - 0.62).abs() < 1e-6);
    let ranges: Vec<(String, f32)> = r.sensors().into_iter().map(|s| (s.id, s.range_m)).collect();
    assert!(ranges.contains(&("b.clear".to_string(), 1.5)), "{ranges:?}");
    assert!(ranges.contains(&("b.next".to_string(), 6.0)), "{ranges:?}");
    let e = parse(&text.replace("clear = 1.5", "shout = 1.5"), "small.toml").unwrap_err();
    assert!(e.to_string().contains("not 'shout'"), "{e}");
}

#[test]
fn world_files_set_the_zones_interest() {
    use crate::interest::Interest;
    use crate::scene::parse_world;
    let w = parse_world("name = \"x\"\n", "x.toml").unwrap();
    assert_eq!(w.interest, Interest::default());
    let w = parse_world(
        "name = \"x\"\n[interest]\nnear_m = 5\nradius_m = 25\n",
        "x.toml",
    )
    .unwrap();
    assert_eq!((w.interest.near_m, w.interest.radius_m), (5.0, 25.0));
    assert_eq!(
        w.interest.far_interval_s,
        Interest::default().far_interval_s
    );
    // A near band wider than the default radius widens the radius with it.
    let w = parse_world("name = \"x\"\n[interest]\nnear_m = 60\n", "x.toml").unwrap();
    assert_eq!(w.interest.radius_m, 60.0);
    let e = parse_world(
        "name = \"x\"\n[interest]\nnear_m = 10\nradius_m = 5\n",
        "x.toml",
    )
    .unwrap_err();
    assert!(e.to_string().contains("[interest]: radius_m"), "{e}");
    let e = parse_world("name = \"x\"\n[interest]\nfar = 1\n", "x.toml").unwrap_err();
    assert!(e.to_string().contains("unknown field `far`"), "{e}");
}

#[test]
fn a_world_file_may_give_the_meeting_a_moderator_token() {
    use crate::scene::parse_world;
    let w = parse_world("moderators = \"sesame\"\nname = \"x\"\n", "x.toml").unwrap();
    assert_eq!(w.moderators.as_deref(), Some("sesame"));
    assert!(!format!("{:?}", w.room).contains("sesame"));
    let e = parse_world("name = \"x\"\nmoderators = \"\"\n", "x.toml").unwrap_err();
    assert!(e.to_string().contains("x.toml:2: moderators"), "{e}");
}

#[test]
fn a_world_file_may_give_the_zone_a_password_kept_out_of_the_room() {
    use crate::scene::parse_world;
    assert_eq!(
        parse_world("name = \"x\"\n", "x.toml").unwrap().password,
        None
    );
    let w = parse_world("password = \"blue door\"\nname = \"x\"\n", "x.toml").unwrap();
    assert_eq!(w.password.as_deref(), Some("blue door"));
    // The room is what every member is sent: the password is not in it.
    let room = format!("{:?}", w.room);
    assert!(!room.contains("blue door"), "{room}");
    let e = parse_world("name = \"x\"\npassword = \"\"\n", "x.toml").unwrap_err();
    assert!(e.to_string().contains("x.toml:2: password is empty"), "{e}");
}
