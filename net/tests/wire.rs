//! Every message round-trips through both encodings; every decoder refuses
//! hostile input with the error a session must send back.

use glam::{Quat, Vec3};
use net::codec::{FRAME_CONTROL, hello_version, is_foreign_hello};
use net::*;
use proptest::prelude::*;
use world::objects::{Applied, Change, Expression, Gesture, Intent, Refusal, SlideTo};
use world::{AvatarState, Gait, MotionState};

fn finite() -> impl Strategy<Value = f32> {
    -1000.0f32..1000.0
}

fn vec3() -> impl Strategy<Value = Vec3> {
    (finite(), finite(), finite()).prop_map(|(x, y, z)| Vec3::new(x, y, z))
}

fn small_vec3() -> impl Strategy<Value = Vec3> {
    (-50.0f32..50.0, -50.0f32..50.0, -50.0f32..50.0).prop_map(|(x, y, z)| Vec3::new(x, y, z))
}

fn four() -> impl Strategy<Value = [f32; 4]> {
    [-0.5f32..0.5, -0.5f32..0.5, -0.5f32..0.5, -0.5f32..0.5]
}

fn gait() -> impl Strategy<Value = Gait> {
    (any::<u64>(), 0.3f32..3.0, four(), [four(), four(), four()])
        .prop_map(|(t_ref_us, period_s, yaw, sway)| Gait::new(t_ref_us, period_s, yaw, sway))
}

fn state() -> impl Strategy<Value = AvatarState> {
    (
        (any::<u64>(), vec3(), (-3.2f32..3.2, -1.5f32..1.5)),
        (small_vec3(), small_vec3(), small_vec3(), -50.0f32..50.0),
        prop_oneof![
            Just(MotionState::Still),
            Just(MotionState::Walking),
            Just(MotionState::Turning)
        ],
        (proptest::option::of(gait()), any::<bool>()),
    )
        .prop_map(
            |(
                (time_us, pos_world, (yaw, pitch)),
                (v, a, w, curvature),
                motion,
                (gait, gait_cleared),
            )| {
                AvatarState {
                    time_us,
                    pos_world,
                    orientation: Quat::from_rotation_y(yaw) * Quat::from_rotation_x(pitch),
                    velocity_world: v,
                    acceleration_world: a,
                    angular_velocity_world: w,
                    curvature,
                    motion,
                    gait,
                    gait_cleared,
                }
            },
        )
}

fn text() -> impl Strategy<Value = String> {
    "\\PC{0,40}"
}

fn encoding() -> impl Strategy<Value = Encoding> {
    prop_oneof![Just(Encoding::Binary), Just(Encoding::Json)]
}

fn member() -> impl Strategy<Value = Member> {
    (
        any::<u64>(),
        text(),
        proptest::option::of(state()),
        proptest::option::of("[0-9a-f]{64}"),
    )
        .prop_map(|(id, name, state, avatar)| Member {
            id,
            name,
            state,
            avatar,
        })
}

fn reject_reason() -> impl Strategy<Value = RejectReason> {
    prop_oneof![
        (any::<u16>(), any::<u16>())
            .prop_map(|(ours, theirs)| RejectReason::ProtocolMismatch { ours, theirs }),
        Just(RejectReason::BadToken),
        Just(RejectReason::BadPassword),
        any::<u32>().prop_map(|capacity| RejectReason::ZoneFull { capacity }),
        Just(RejectReason::BadName(NameProblem::Empty)),
        (any::<u32>(), any::<u32>())
            .prop_map(|(chars, max)| RejectReason::BadName(NameProblem::TooLong { chars, max })),
        Just(RejectReason::BadName(NameProblem::ControlCharacters)),
        text().prop_map(|n| RejectReason::BadName(NameProblem::Taken(n))),
        Just(RejectReason::ShuttingDown),
        text().prop_map(RejectReason::HostFailure),
        text().prop_map(RejectReason::BadAvatar),
        Just(RejectReason::TakenBack),
    ]
}

fn leave_reason() -> impl Strategy<Value = LeaveReason> {
    prop_oneof![
        Just(LeaveReason::Left),
        Just(LeaveReason::Disconnected),
        Just(LeaveReason::TimedOut),
        Just(LeaveReason::Expelled),
        Just(LeaveReason::Behind),
    ]
}

fn error_code() -> impl Strategy<Value = ErrorCode> {
    prop_oneof![
        Just(ErrorCode::Malformed),
        Just(ErrorCode::UnknownKind),
        Just(ErrorCode::WrongFrameType),
        Just(ErrorCode::TooLarge),
        Just(ErrorCode::NonFinite),
        Just(ErrorCode::BadValue),
        Just(ErrorCode::DuplicateHello),
        Just(ErrorCode::NotJoined),
        Just(ErrorCode::TooManyErrors),
        Just(ErrorCode::RateLimited),
        Just(ErrorCode::Behind),
    ]
}

fn intent() -> impl Strategy<Value = Intent> {
    prop_oneof![
        (
            text(),
            prop_oneof![
                Just(SlideTo::Next),
                Just(SlideTo::Prev),
                any::<u32>().prop_map(SlideTo::Index)
            ]
        )
            .prop_map(|(board, to)| Intent::Slide { board, to }),
        (
            text(),
            proptest::collection::vec((0.0f32..1.0, 0.0f32..1.0), 0..20),
            any::<[u8; 3]>(),
            0.001f32..0.05
        )
            .prop_map(|(board, pts, colour, width)| Intent::Stroke {
                board,
                points: pts
                    .into_iter()
                    .map(|(x, y)| glam::Vec2::new(x, y))
                    .collect(),
                colour,
                width,
            }),
        text().prop_map(|board| Intent::ClearStrokes { board }),
        proptest::option::of(text()).prop_map(|chair| Intent::Sit { chair }),
        Just(Intent::Stand),
        (text(), vec3(), vec3()).prop_map(|(sensor, point, normal)| Intent::Touch {
            sensor,
            point,
            normal
        }),
        (-90.0f32..90.0, -180.0f32..180.0).prop_map(|(pitch_deg, yaw_deg)| Intent::Express {
            gesture: Expression::Look { pitch_deg, yaw_deg }
        }),
    ]
}

fn meeting_act() -> impl Strategy<Value = net::MeetingAct> {
    use net::MeetingAct as A;
    prop_oneof![
        text().prop_map(|text| A::Say { text }),
        (any::<u64>(), text()).prop_map(|(to, text)| A::Tell { to, text }),
        any::<bool>().prop_map(|up| A::Hand { up }),
        Just(A::Next),
        any::<u64>().prop_map(|who| A::Mute { who }),
        any::<u64>().prop_map(|who| A::Unmute { who }),
        (any::<u64>(), "[a-z ]{0,40}").prop_map(|(who, reason)| A::Remove { who, reason }),
        Just(A::Lock),
        Just(A::Unlock),
        Just(A::End),
        (any::<u64>(), 0.0f32..=200.0).prop_map(|(who, percent)| A::Volume { who, percent }),
        any::<u64>().prop_map(|who| A::Ignore { who }),
        any::<u64>().prop_map(|who| A::Unignore { who }),
        any::<bool>().prop_map(|muted| A::SelfMute { muted }),
    ]
}

fn client_msg() -> impl Strategy<Value = ClientMsg> {
    prop_oneof![
        (
            any::<u16>(),
            text(),
            proptest::option::of(text()),
            encoding(),
            proptest::option::of(proptest::collection::vec(any::<u8>(), 0..64)),
            proptest::option::of(text()),
            proptest::option::of(text()),
        )
            .prop_map(
                |(protocol, name, token, encoding, avatar, resume, password)| {
                    ClientMsg::Hello(Hello {
                        protocol,
                        name,
                        token,
                        encoding,
                        avatar,
                        watch: false,
                        resume,
                        password,
                        moderator_token: None,
                    })
                }
            ),
        state().prop_map(ClientMsg::State),
        any::<u64>().prop_map(|nonce| ClientMsg::Ping(Ping { nonce })),
        any::<u64>().prop_map(|nonce| ClientMsg::Pong(Pong { nonce })),
        text().prop_map(|reason| ClientMsg::Leave(Leave { reason })),
        (any::<u32>(), intent())
            .prop_map(|(seq, intent)| ClientMsg::Intent(IntentMsg { seq, intent })),
        (any::<[bool; 7]>(), -360.0f32..360.0, -360.0f32..360.0).prop_map(|(k, yaw, pitch)| {
            ClientMsg::Input(InputMsg {
                keys: world::steer::Keys {
                    forward: k[0],
                    back: k[1],
                    turn_left: k[2],
                    turn_right: k[3],
                    step_left: k[4],
                    step_right: k[5],
                    run: k[6],
                },
                look_yaw_deg: yaw,
                look_pitch_deg: pitch,
            })
        }),
        (any::<u32>(), meeting_act())
            .prop_map(|(seq, act)| ClientMsg::Meeting(net::MeetingMsg { seq, act })),
    ]
}

fn server_msg() -> impl Strategy<Value = ServerMsg> {
    prop_oneof![
        (
            any::<u16>(),
            any::<u64>(),
            text(),
            proptest::collection::vec(member(), 0..5),
            any::<u32>(),
            any::<u32>(),
            any::<u32>(),
            (text(), any::<bool>(), any::<u32>()),
        )
            .prop_map(|(protocol, you, name, members, hb, to, max, resume)| {
                ServerMsg::Welcome(Welcome {
                    protocol,
                    you,
                    name,
                    members,
                    heartbeat_ms: hb,
                    timeout_ms: to,
                    max_message_bytes: max,
                    reckoning: world::reckon::Policy::default(),
                    room: world::scene::conference_room(),
                    resume_token: resume.0,
                    resumed: resume.1,
                    resume_window_ms: resume.2,
                })
            }),
        reject_reason().prop_map(|r| ServerMsg::Reject(Reject::new(r))),
        member().prop_map(ServerMsg::MemberJoined),
        (any::<u64>(), leave_reason())
            .prop_map(|(id, reason)| ServerMsg::MemberLeft(MemberLeft { id, reason })),
        (any::<u64>(), state()).prop_map(|(id, state)| ServerMsg::State(PeerState { id, state })),
        any::<u64>().prop_map(|nonce| ServerMsg::Ping(Ping { nonce })),
        (any::<u64>(), 0u32..20_000).prop_map(|(nonce, mixer_tick_in_us)| {
            ServerMsg::Pong(HostPong {
                nonce,
                mixer_tick_in_us,
            })
        }),
        (error_code(), text())
            .prop_map(|(code, message)| ServerMsg::Error(ErrorMsg { code, message })),
        text().prop_map(|reason| ServerMsg::Closing(Closing { reason })),
        (any::<u32>(), text(), any::<u64>()).prop_map(|(seq, object, version)| ServerMsg::Outcome(
            IntentOutcome {
                seq,
                outcome: Outcome::Applied { object, version },
            }
        )),
        (any::<u32>(), text()).prop_map(|(seq, id)| {
            let reason = Refusal::Unknown {
                kind: "chair".into(),
                id,
            };
            ServerMsg::Outcome(IntentOutcome {
                seq,
                outcome: Outcome::Refused {
                    message: reason.to_string(),
                    reason,
                },
            })
        }),
        (any::<u64>(), text(), any::<u64>(), vec3()).prop_map(
            |(actor, object, version, target)| ServerMsg::Changed(Applied {
                actor,
                object: object.clone(),
                version,
                change: Change::Slide {
                    board: object,
                    index: 1
                },
                gesture: Some(Gesture::Point { target }),
            })
        ),
        (any::<u64>(), vec3(), -10.0f32..10.0).prop_map(|(time_us, pos_world, heading)| {
            ServerMsg::DroneEcho(DroneEcho {
                time_us,
                pos_world,
                heading,
            })
        }),
        (
            any::<u64>(),
            any::<u64>(),
            proptest::option::of(any::<u64>()),
            text()
        )
            .prop_map(|(seq, from, to, text)| ServerMsg::Chat(net::ChatMessage {
                seq,
                time_ms: seq / 2,
                from,
                name: "ada".into(),
                to,
                text,
            })),
        (
            proptest::collection::vec(any::<u64>(), 0..5),
            any::<bool>(),
            proptest::option::of(text())
        )
            .prop_map(
                |(hands, locked, notice)| ServerMsg::Meeting(net::MeetingState {
                    floor: hands.first().copied(),
                    moderators: hands.clone(),
                    muted: hands.clone(),
                    self_muted: Vec::new(),
                    hands,
                    locked,
                    notice,
                })
            ),
        (any::<u32>(), text()).prop_map(|(seq, why)| ServerMsg::MeetingOutcome(
            net::MeetingOutcome {
                seq,
                result: net::MeetingResult::refused(net::MeetingRefusal::BadValue(why)),
            }
        )),
        (any::<u64>(), 0.0f32..=200.0).prop_map(|(id, p)| ServerMsg::Mix(net::MixSettings {
            volumes: vec![(id, p)],
            ignored: vec![id],
        })),
    ]
}

fn round_trip<T: WireMessage + PartialEq + std::fmt::Debug>(msg: &T) {
    for enc in [Encoding::Binary, Encoding::Json] {
        let frame = encode(msg, enc).unwrap();
        let back: T = decode(frame.as_frame(), Some(enc), &Limits::default()).unwrap();
        assert_eq!(&back, msg, "{enc}");
    }
}

proptest! {
    #[test]
    fn client_messages_round_trip_both_encodings(msg in client_msg()) {
        round_trip(&msg);
    }

    #[test]
    fn server_messages_round_trip_both_encodings(msg in server_msg()) {
        round_trip(&msg);
    }

    #[test]
    fn arbitrary_bytes_never_panic(bytes in proptest::collection::vec(any::<u8>(), 0..200)) {
        let _ = decode::<ClientMsg>(Frame::Binary(&bytes), None, &Limits::default());
        let mut framed = vec![FRAME_CONTROL];
        framed.extend_from_slice(&bytes);
        let _ = decode::<ClientMsg>(Frame::Binary(&framed), None, &Limits::default());
        let _ = hello_version(Frame::Binary(&framed));
    }

    #[test]
    fn arbitrary_text_never_panics(s in "\\PC{0,200}") {
        let _ = decode::<ClientMsg>(Frame::Text(&s), None, &Limits::default());
        let _ = hello_version(Frame::Text(&s));
    }
}

#[test]
fn kinds_match_variant_order_in_both_encodings() {
    let samples = [
        ClientMsg::Hello(Hello {
            protocol: 1,
            name: "a".into(),
            token: None,
            encoding: Encoding::Json,
            avatar: None,
            watch: false,
            resume: None,
            password: None,
            moderator_token: None,
        }),
        ClientMsg::State(AvatarState::default()),
        ClientMsg::Ping(Ping { nonce: 1 }),
        ClientMsg::Pong(Pong { nonce: 1 }),
        ClientMsg::Leave(Leave { reason: "x".into() }),
        ClientMsg::Intent(IntentMsg {
            seq: 1,
            intent: Intent::Stand,
        }),
        ClientMsg::Input(InputMsg {
            keys: world::steer::Keys::default(),
            look_yaw_deg: 0.0,
            look_pitch_deg: 0.0,
        }),
        ClientMsg::Meeting(net::MeetingMsg {
            seq: 1,
            act: net::MeetingAct::Next,
        }),
    ];
    assert_eq!(samples.len(), ClientMsg::KINDS.len());
    for (i, msg) in samples.iter().enumerate() {
        let OwnedFrame::Text(json) = encode(msg, Encoding::Json).unwrap() else {
            panic!()
        };
        let v: serde_json::Value = serde_json::from_str(&json).unwrap();
        assert!(v.get(ClientMsg::KINDS[i]).is_some(), "{json}");
        let OwnedFrame::Binary(bin) = encode(msg, Encoding::Binary).unwrap() else {
            panic!()
        };
        assert_eq!(bin[0], FRAME_CONTROL);
        assert_eq!(bin[1] as usize, i);
    }
}

fn client_err(frame: Frame<'_>, expected: Option<Encoding>) -> DecodeError {
    decode::<ClientMsg>(frame, expected, &Limits::default()).unwrap_err()
}

#[test]
fn over_size_frames_are_refused_before_decoding() {
    let big = "x".repeat(70_000);
    let e = client_err(Frame::Text(&big), None);
    assert_eq!(e.code(), ErrorCode::TooLarge);
    assert!(
        e.to_string()
            .contains("70000 bytes exceeds the limit of 65536")
    );
    let limits = Limits {
        max_message_bytes: 10,
    };
    let ping = encode(&ClientMsg::Ping(Ping { nonce: u64::MAX }), Encoding::Json).unwrap();
    assert!(matches!(
        decode::<ClientMsg>(ping.as_frame(), None, &limits),
        Err(DecodeError::TooLarge { limit: 10, .. })
    ));
}

#[test]
fn meeting_values_out_of_range_are_refused_naming_the_field() {
    for (json, code, says) in [
        (
            r#"{"meeting":{"seq":1,"act":{"volume":{"who":2,"percent":1e9}}}}"#,
            ErrorCode::BadValue,
            "0 to 200",
        ),
        (
            r#"{"meeting":{"seq":1,"act":{"volume":{"who":2,"percent":-5}}}}"#,
            ErrorCode::BadValue,
            "'percent'",
        ),
        (
            r#"{"meeting":{"seq":1,"act":{"volume":{"who":2,"percent":NaN}}}}"#,
            ErrorCode::Malformed,
            "not JSON",
        ),
        (
            r#"{"meeting":{"seq":1,"act":{"dance":{}}}}"#,
            ErrorCode::Malformed,
            "dance",
        ),
    ] {
        let e = client_err(Frame::Text(json), None);
        assert_eq!(e.code(), code, "{json}: {e}");
        assert!(e.to_string().contains(says), "{json}: {e}");
    }
    // NaN in binary, where it can be written.
    let nan = ClientMsg::Meeting(net::MeetingMsg {
        seq: 1,
        act: net::MeetingAct::Volume {
            who: 2,
            percent: f32::NAN,
        },
    });
    let frame = encode(&nan, Encoding::Binary).unwrap();
    let e = decode::<ClientMsg>(frame.as_frame(), None, &Limits::default()).unwrap_err();
    assert_eq!(e.code(), ErrorCode::NonFinite, "{e}");
    let ok = r#"{"meeting":{"seq":1,"act":{"volume":{"who":2,"percent":50}}}}"#;
    assert!(decode::<ClientMsg>(Frame::Text(ok), None, &Limits::default()).is_ok());
}

#[test]
fn unknown_kinds_are_told_from_malformed() {
    let e = client_err(Frame::Text(r#"{"teleport":{"to":[0,0,0]}}"#), None);
    assert_eq!(e.code(), ErrorCode::UnknownKind);
    assert!(e.to_string().contains("'teleport'"));
    assert!(e.to_string().contains("hello, state"));

    let e = client_err(Frame::Binary(&[FRAME_CONTROL, 42]), None);
    assert_eq!(e.code(), ErrorCode::UnknownKind);

    for bad in [
        "{",
        "[1,2]",
        "null",
        r#"{"ping":{}}"#,
        r#"{"ping":{"nonce":1},"pong":{}}"#,
    ] {
        assert_eq!(
            client_err(Frame::Text(bad), None).code(),
            ErrorCode::Malformed,
            "{bad}"
        );
    }
    assert_eq!(
        client_err(Frame::Binary(&[FRAME_CONTROL, 2]), None).code(),
        ErrorCode::Malformed
    );
    assert_eq!(
        client_err(Frame::Binary(&[]), None).code(),
        ErrorCode::Malformed
    );
    let e = client_err(Frame::Binary(&[0x99, 0]), None);
    assert!(e.to_string().contains("0x99"), "{e}");
    // Trailing bytes after a complete message are not ignored.
    let OwnedFrame::Binary(mut b) =
        encode(&ClientMsg::Ping(Ping { nonce: 3 }), Encoding::Binary).unwrap()
    else {
        panic!()
    };
    b.push(0);
    assert_eq!(
        client_err(Frame::Binary(&b), None).code(),
        ErrorCode::Malformed
    );
}

#[test]
fn frame_type_must_match_the_session() {
    let ping = encode(&ClientMsg::Ping(Ping { nonce: 1 }), Encoding::Binary).unwrap();
    let e = client_err(ping.as_frame(), Some(Encoding::Json));
    assert_eq!(e.code(), ErrorCode::WrongFrameType);
    assert!(
        e.to_string().contains("binary frame on a json session"),
        "{e}"
    );
    let e = client_err(
        Frame::Text(r#"{"ping":{"nonce":1}}"#),
        Some(Encoding::Binary),
    );
    assert!(e.to_string().contains("send binary frames"), "{e}");
}

fn state_with(f: impl FnOnce(&mut AvatarState)) -> ClientMsg {
    let mut s = AvatarState::default();
    f(&mut s);
    ClientMsg::State(s)
}

#[test]
fn non_finite_numbers_are_refused_in_both_encodings() {
    // Binary can carry a NaN directly.
    let nan = state_with(|s| s.velocity_world.x = f32::NAN);
    let f = encode(&nan, Encoding::Binary).unwrap();
    let e = client_err(f.as_frame(), None);
    assert_eq!(
        e,
        DecodeError::NonFinite {
            field: "velocity_world"
        }
    );
    // JSON has no NaN, but an f32 overflows to infinity.
    let json = r#"{"state":{"time_us":0,"pos_world":[1e39,0,0],"orientation":[0,0,0,1],"velocity_world":[0,0,0],"acceleration_world":[0,0,0],"angular_velocity_world":[0,0,0],"curvature":0,"motion":"still","gait":null,"gait_cleared":false}}"#;
    let e = client_err(Frame::Text(json), None);
    assert_eq!(e, DecodeError::NonFinite { field: "pos_world" });
}

#[test]
fn out_of_range_values_are_refused() {
    for (msg, field) in [
        (state_with(|s| s.pos_world.z = 2e5), "pos_world"),
        (
            state_with(|s| s.orientation = Quat::from_xyzw(0.0, 0.0, 0.0, 2.0)),
            "orientation",
        ),
        (state_with(|s| s.velocity_world.x = 500.0), "velocity_world"),
        (
            state_with(|s| s.angular_velocity_world.y = 500.0),
            "angular_velocity_world",
        ),
        (state_with(|s| s.curvature = 1e6), "curvature"),
        (
            state_with(|s| s.acceleration_world.y = 1e4),
            "acceleration_world",
        ),
        (
            state_with(|s| s.gait = Some(Gait::new(0, 0.0, [0.0; 4], [[0.0; 4]; 3]))),
            "gait",
        ),
        (
            state_with(|s| s.gait = Some(Gait::new(0, 1.0, [2.0, 0.0, 0.0, 0.0], [[0.0; 4]; 3]))),
            "gait",
        ),
    ] {
        let f = encode(&msg, Encoding::Json).unwrap();
        match client_err(f.as_frame(), None) {
            DecodeError::BadValue { field: got, .. } => assert_eq!(got, field),
            e => panic!("{field}: {e:?}"),
        }
    }
}

#[test]
fn hello_version_is_read_from_any_hello() {
    let hello = ClientMsg::Hello(Hello {
        protocol: 99,
        name: "x".into(),
        token: None,
        encoding: Encoding::Binary,
        avatar: None,
        watch: false,
        resume: None,
        password: None,
        moderator_token: None,
    });
    for enc in [Encoding::Binary, Encoding::Json] {
        let f = encode(&hello, enc).unwrap();
        assert_eq!(hello_version(f.as_frame()), Some(99));
        assert_eq!(is_foreign_hello(f.as_frame()), Some(99));
    }
    // A future hello with other fields still names its version.
    let next = PROTOCOL_VERSION + 1;
    let future = format!(r#"{{"hello":{{"protocol":{next},"nickname":"x","avatar":"..."}}}}"#);
    assert_eq!(is_foreign_hello(Frame::Text(&future)), Some(next));
    let ping = encode(&ClientMsg::Ping(Ping { nonce: 0 }), Encoding::Binary).unwrap();
    assert_eq!(hello_version(ping.as_frame()), None);
}

#[test]
fn a_json_hello_may_leave_the_avatar_out() {
    let text = format!(
        r#"{{"hello":{{"protocol":{PROTOCOL_VERSION},"name":"a","token":null,"encoding":"json"}}}}"#
    );
    let msg: ClientMsg = decode(Frame::Text(&text), None, &Limits::default()).unwrap();
    let ClientMsg::Hello(h) = msg else {
        panic!("not a hello")
    };
    assert_eq!(h.avatar, None);
}

#[test]
fn input_reads_from_the_pages_json_and_refuses_wild_angles() {
    let lim = Limits::default();
    let msg = decode::<ClientMsg>(
        Frame::Text(r#"{"input":{"keys":{"forward":true,"turn_left":true},"look_yaw_deg":12.5}}"#),
        Some(Encoding::Json),
        &lim,
    )
    .unwrap();
    let ClientMsg::Input(i) = msg else {
        panic!("{msg:?}")
    };
    assert!(i.keys.forward && i.keys.turn_left && !i.keys.back);
    assert_eq!((i.look_yaw_deg, i.look_pitch_deg), (12.5, 0.0));
    let err = decode::<ClientMsg>(
        Frame::Text(r#"{"input":{"look_pitch_deg":1e9}}"#),
        Some(Encoding::Json),
        &lim,
    )
    .unwrap_err();
    assert_eq!(err.code(), ErrorCode::BadValue);
    assert!(err.to_string().contains("look_pitch_deg"), "{err}");
    let nan = ClientMsg::Input(InputMsg {
        keys: world::steer::Keys::default(),
        look_yaw_deg: f32::NAN,
        look_pitch_deg: 0.0,
    });
    let frame = encode(&nan, Encoding::Binary).unwrap();
    let err = decode::<ClientMsg>(frame.as_frame(), None, &lim).unwrap_err();
    assert_eq!(err.code(), ErrorCode::NonFinite);
}

/// The meeting's seeds of the decoders' fuzz targets are messages the
/// decoders take (the others are edge cases on purpose).
#[test]
fn the_fuzzers_meeting_seeds_decode() {
    let seeds = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../fuzz/seeds");
    let mut n = 0;
    for (dir, client) in [("decode_client", true), ("decode_server", false)] {
        for entry in std::fs::read_dir(seeds.join(dir)).unwrap() {
            let path = entry.unwrap().path();
            let name = path.file_name().unwrap().to_string_lossy().to_string();
            if !["meeting", "chat", "mix"]
                .iter()
                .any(|p| name.starts_with(p))
            {
                continue;
            }
            let text = std::fs::read_to_string(&path).unwrap();
            let limits = Limits::default();
            let ok = if client {
                decode::<ClientMsg>(Frame::Text(&text), None, &limits).map(|_| ())
            } else {
                decode::<ServerMsg>(Frame::Text(&text), None, &limits).map(|_| ())
            };
            assert!(ok.is_ok(), "{}: {ok:?}", path.display());
            n += 1;
        }
    }
    assert!(n >= 7, "{n} seeds");
}
