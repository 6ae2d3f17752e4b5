//! Choosing one's avatar (the paper's §3): a participant sends its H-Anim
//! file in the hello; the host checks it after the token, keeps it under its
//! content hash, serves it at `/avatars/HASH`, tells the others which avatar
//! each member wears, keeps each member's body, and refuses a bad file at
//! join with the loader's reason before anyone sees the member.

mod common;

use std::time::Duration;

use actors::GetBody;
use actors::JoinError;
use common::*;
use net::{ClientMsg, Encoding, RejectReason, ServerMsg};
use tokio::io::{AsyncReadExt, AsyncWriteExt};

/// A real avatar file: BoxMan when the shared data is here, else ours.
fn real_avatar() -> Vec<u8> {
    world::testdata::require("hanim_x3d/BoxMan.x3d").map_or_else(
        || world::hanim::DEFAULT_AVATAR_X3D.to_vec(),
        |p| std::fs::read(p).unwrap(),
    )
}

/// A plain HTTP GET against the host: status line, headers, body.
async fn get(host: &actors::Host, path: &str) -> (String, String, Vec<u8>) {
    let mut s = tokio::net::TcpStream::connect(host.addr()).await.unwrap();
    s.write_all(format!("GET {path} HTTP/1.1\r\nHost: x\r\nConnection: close\r\n\r\n").as_bytes())
        .await
        .unwrap();
    let mut all = Vec::new();
    tokio::time::timeout(SOON, s.read_to_end(&mut all))
        .await
        .expect("answered in time")
        .unwrap();
    let split = all
        .windows(4)
        .position(|w| w == b"\r\n\r\n")
        .expect("headers end");
    let head = String::from_utf8_lossy(&all[..split]).into_owned();
    let status = head.lines().next().unwrap_or_default().to_string();
    (status, head, all[split + 4..].to_vec())
}

#[actix_rt::test]
async fn a_chosen_avatar_is_checked_kept_served_and_announced() {
    let host = host().await;
    let file = real_avatar();
    let hash = actors::content_hash(&file);

    let mut o = opts(&host, "ada");
    o.avatar = Some(file.clone());
    let ada = actors::join(o).await.expect("ada joins wearing her avatar");
    let bob = client(&host, "bob").await;

    // Bob's welcome says what ada wears; ada hears bob wears the default.
    let seen = bob
        .report()
        .peers
        .into_iter()
        .find(|p| p.name == "ada")
        .unwrap();
    assert_eq!(seen.avatar.as_deref(), Some(hash.as_str()));
    until(&ada, "bob, with the default avatar", |r| {
        r.peers
            .iter()
            .any(|p| p.name == "bob" && p.avatar.is_none())
    })
    .await;

    // Served by content hash, byte for byte.
    let (status, head, body) = get(&host, &format!("/avatars/{hash}")).await;
    assert!(status.contains("200"), "{status}");
    assert!(
        head.to_ascii_lowercase()
            .contains("content-type: model/x3d+xml"),
        "{head}"
    );
    assert_eq!(body, file);
    let (status, _, _) = get(&host, &format!("/avatars/{}", "0".repeat(64))).await;
    assert!(status.contains("404"), "{status}");
    let (status, _, _) = get(&host, "/avatars/..%2Fetc%2Fpasswd").await;
    assert!(status.contains("400"), "{status}");
    // Its body as glTF, and the default's, each the converter's output.
    let (status, head, glb) = get(&host, &format!("/avatars/{hash}/body.glb")).await;
    assert!(status.contains("200"), "{status}");
    assert!(
        head.to_ascii_lowercase()
            .contains("content-type: model/gltf-binary"),
        "{head}"
    );
    let want = world::hanim::glb::write(&world::hanim::parse(&file, "x").unwrap()).unwrap();
    assert_eq!(glb, want.bytes);
    let (_, _, again) = get(&host, &format!("/avatars/{hash}/body.glb")).await;
    assert_eq!(again, glb, "the kept copy is the same");
    let (status, _, default_glb) = get(&host, "/avatars/default/body.glb").await;
    assert!(status.contains("200"), "{status}");
    let (doc, _) = world::hanim::glb::unpack(&default_glb).expect("a GLB");
    assert_eq!(doc["skins"][0]["joints"].as_array().unwrap().len(), 21);
    let (status, _, body) = get(&host, &format!("/avatars/{}/body.glb", "0".repeat(64))).await;
    assert!(status.contains("404"), "{status}");
    assert!(String::from_utf8_lossy(&body).contains("no avatar"));
    let (status, _, body) = get(&host, "/avatars/nancy/body.glb").await;
    assert!(status.contains("400"), "{status}");
    assert!(String::from_utf8_lossy(&body).contains("default"));
    // The host's page links each member's avatar.
    let (_, _, page) = get(&host, "/").await;
    let page = String::from_utf8_lossy(&page);
    assert!(page.contains(&format!("/avatars/{hash}")), "{page}");
    assert!(page.contains("(default avatar)"), "{page}");

    // The host keeps each member's body: ada's own, bob the default.
    let ada_body = host
        .zone()
        .send(GetBody { id: ada.id() })
        .await
        .unwrap()
        .unwrap();
    let bob_body = host
        .zone()
        .send(GetBody { id: bob.id() })
        .await
        .unwrap()
        .unwrap();
    let want = world::hanim::parse(&file, "x").unwrap().body;
    assert_eq!(*ada_body, want);
    assert_eq!(*bob_body, world::hanim::default_avatar().body);
}

#[actix_rt::test]
async fn a_bad_avatar_is_refused_at_join_with_the_loaders_reason() {
    let host = host().await;
    let ada = client(&host, "ada").await;
    let file = real_avatar();
    let mut o = opts(&host, "cy");
    o.avatar = Some(file[..file.len() / 2].to_vec());
    match actors::join(o).await {
        Err(JoinError::Rejected(r)) => {
            let RejectReason::BadAvatar(why) = &r.reason else {
                panic!("wrong reason: {r:?}")
            };
            assert!(why.contains("truncated"), "{why}");
            assert!(r.message.contains("avatar inspect"), "{}", r.message);
        }
        other => panic!("expected a rejection, got {:?}", other.map(|h| h.id())),
    }
    // Not an H-Anim file at all.
    let mut o = opts(&host, "dee");
    o.avatar = Some(b"#VRML V2.0 utf8\nShape { geometry Box {} }\n".to_vec());
    let Err(JoinError::Rejected(r)) = actors::join(o).await else {
        panic!("a file without a humanoid was accepted")
    };
    assert!(r.message.contains("no H-Anim humanoid"), "{}", r.message);
    // Nobody saw them, and the host still serves.
    tokio::time::sleep(Duration::from_millis(200)).await;
    assert!(ada.report().peers.is_empty(), "{:?}", ada.report().peers);
    let _eve = client(&host, "eve").await;
    until(&ada, "eve", |r| r.peers.iter().any(|p| p.name == "eve")).await;
}

#[actix_rt::test]
async fn the_token_is_checked_before_the_avatar_is_read() {
    let host = host_with(|c| c.token = Some("s3cret".into())).await;
    let mut o = opts(&host, "mallory");
    o.avatar = Some(b"\x00garbage".to_vec());
    let Err(JoinError::Rejected(r)) = actors::join(o).await else {
        panic!("joined without the token")
    };
    assert_eq!(r.reason, RejectReason::BadToken);
}

#[actix_rt::test]
async fn a_json_hello_carries_a_real_sized_avatar_past_the_control_limit() {
    let host = host().await;
    let file = world::testdata::require("hanim_vrml/NancyPrototypes.wrl").map_or_else(
        || world::hanim::DEFAULT_AVATAR_X3D.to_vec(),
        |p| std::fs::read(p).unwrap(),
    );
    let mut raw = Raw::connect(&host, Encoding::Json).await;
    let mut h = hello("nan", Encoding::Json);
    h.avatar = Some(file.clone());
    let frame = net::encode(&ClientMsg::Hello(h), Encoding::Json).unwrap();
    if file.len() > 100_000 {
        assert!(frame.len() > net::codec::DEFAULT_MAX_MESSAGE_BYTES);
    }
    raw.send_frame(frame).await;
    match raw.recv_skipping_pings().await {
        Recv::Msg(ServerMsg::Welcome(_)) => {}
        Recv::Msg(m) => panic!("expected a welcome, got {m:?}"),
        Recv::Closed(r) => panic!("closed: {r:?}"),
    }
    // Over the avatar cap: refused with the reason, not cut off.
    let mut raw = Raw::connect(&host, Encoding::Binary).await;
    let mut h = hello("big", Encoding::Binary);
    h.avatar = Some(vec![b' '; net::MAX_AVATAR_BYTES + 1]);
    raw.send(&ClientMsg::Hello(h)).await;
    match raw.recv_skipping_pings().await {
        Recv::Msg(ServerMsg::Reject(r)) => {
            assert!(r.message.contains("over the host's limit"), "{}", r.message);
        }
        _ => panic!("expected a reject"),
    }
}
