//! The viewer's stream: a watcher gets everyone's pose as the host animates
//! it, and the page is served.

mod common;

use std::time::Duration;

use common::*;
use net::{ClientMsg, Encoding, ServerMsg};

/// A JSON session that asked for pose frames, as the page does.
async fn watcher(host: &actors::Host) -> Raw {
    let mut raw = Raw::connect(host, Encoding::Json).await;
    let mut hello = hello("viewer", Encoding::Json);
    hello.watch = true;
    raw.send(&ClientMsg::Hello(hello)).await;
    raw
}

/// The first pose frame of which `pick` makes something, within [`SOON`].
async fn first_frame<T>(
    raw: &mut Raw,
    what: &str,
    pick: impl Fn(net::PoseFrame) -> Option<T>,
) -> T {
    let deadline = tokio::time::Instant::now() + SOON;
    loop {
        assert!(
            tokio::time::Instant::now() < deadline,
            "no pose frame with {what}"
        );
        if let Recv::Msg(ServerMsg::Poses(f)) = raw.recv().await
            && let Some(t) = pick(f)
        {
            return t;
        }
    }
}

#[actix_rt::test]
async fn a_watcher_gets_poses_of_everyone_standing_on_the_floor() {
    let host = host().await;
    let walker = walker(&host, "walker", 0.0).await;
    let mut raw = watcher(&host).await;
    let pose = first_frame(&mut raw, "the walker", |f| {
        f.avatars.into_iter().find(|a| a.id == walker.id())
    })
    .await;
    assert_eq!(pose.joints_mm.len(), world::body::Part::ALL.len());
    // Joints are relative to the pelvis: the feet (ankles) near the floor,
    // the head well above the pelvis.
    let y = |i: usize| pose.root.y + f32::from(pose.joints_mm[i][1]) / 1000.0;
    let ankle = world::body::Part::ALL
        .iter()
        .position(|p| *p == world::body::Part::LAnkle)
        .unwrap();
    let head = world::body::Part::ALL
        .iter()
        .position(|p| *p == world::body::Part::Head)
        .unwrap();
    assert!(y(ankle) < 0.2, "ankle at {}", y(ankle));
    assert!(y(head) > 1.3, "head at {}", y(head));
    // What one avatar costs a frame, as the page gets it (JSON): the
    // joints' positions alone, and with the rotations the body is skinned
    // by.
    let json = |p: &net::AvatarPose| serde_json::to_string(p).unwrap().len();
    let mut positions_only = pose.clone();
    positions_only.rot.clear();
    let mut rotations_only = pose.clone();
    rotations_only.joints_mm.clear();
    println!(
        "one avatar in a pose frame (JSON): {} bytes with positions and rotations; {} with positions alone; {} with rotations alone",
        json(&pose),
        json(&positions_only),
        json(&rotations_only)
    );
    // The rotations pose the wearer's skeleton (the default avatar's) onto
    // the same joints: what the page's skinned body shows is what the host
    // animates.
    let rig = world::anim::Rig::new(world::hanim::default_avatar().body).unwrap();
    let posed = rig.world(&world::anim::quant::from_wire(pose.root, &pose.rot));
    for (i, part) in world::body::Part::ALL.iter().enumerate() {
        let from_rot = (posed.pos(*part) - pose.root) * 1000.0;
        let sent = glam::Vec3::from_array(pose.joints_mm[i].map(f32::from));
        assert!(
            (from_rot - sent).length() < 3.0,
            "{part:?}: {from_rot} from the rotations, {sent} sent"
        );
    }
    // Frames keep coming, about 20 a second.
    let t0 = tokio::time::Instant::now();
    let mut n = 0;
    while t0.elapsed() < Duration::from_secs(1) {
        if let Recv::Msg(ServerMsg::Poses(_)) = raw.recv().await {
            n += 1;
        }
    }
    assert!((10..=30).contains(&n), "{n} frames in a second");
}

#[actix_rt::test]
async fn members_that_do_not_watch_get_no_poses() {
    let host = host().await;
    let _walker = walker(&host, "walker", 0.0).await;
    let mut raw = Raw::joined(&host, Encoding::Json, "plain").await;
    let t0 = tokio::time::Instant::now();
    while t0.elapsed() < Duration::from_millis(500) {
        if let Recv::Msg(ServerMsg::Poses(_)) = raw.recv().await {
            panic!("poses sent to a member that did not ask");
        }
    }
}

#[actix_rt::test]
async fn pose_frames_say_who_is_talking_and_how_loud() {
    let host = host().await;
    let mut o = opts(&host, "talker");
    o.mic = Some(audio::SourceSpec::Sine(440.0));
    o.start = world::Viewpoint::new(glam::Vec3::new(1.0, 0.0, 0.0), 0.0);
    let talker = actors::join(o).await.expect("join");
    let quiet = walker(&host, "quiet", -1.0).await;
    let mut raw = watcher(&host).await;
    let speaking = first_frame(&mut raw, "the talker speaking", |f| {
        (!f.speaking.is_empty()).then_some(f.speaking)
    })
    .await;
    let t = speaking
        .iter()
        .find(|s| s.id == talker.id())
        .unwrap_or_else(|| panic!("the talker is not among {speaking:?}"));
    // A simulated sine at its level is well above the floor, and the
    // silent walker is not talking.
    assert!(t.level > 100, "{t:?}");
    assert!(speaking.iter().all(|s| s.id != quiet.id()), "{speaking:?}");
    // Once the talker has gone, nobody is shown talking.
    talker.leave("done").await;
    first_frame(&mut raw, "nobody speaking", |f| {
        f.speaking.is_empty().then_some(())
    })
    .await;
}
