//! Slides from files, end to end with the built binary: a world file's
//! PNGs served at /slides/HASH and shown on the board in Chromium (their
//! colours found in the rendered board), `slide next` reaching them; a
//! deck dropped on the page uploaded and shown; bad images (corrupt, 10,000
//! × 10,000, 9 MiB, HTML named .png) refused with their reasons, at start
//! and on upload, while the host keeps serving; who may upload; and an
//! uploaded deck that survives SIGKILL of the host after its ack.

mod common;

use std::io::{Cursor, Read, Write};
use std::path::{Path, PathBuf};
use std::time::Duration;

use common::cdp::{Chrome, chromium, screenshot_dir};
use common::process::{Proc, start_host};

const RED: [u8; 3] = [220, 30, 30];
const BLUE: [u8; 3] = [30, 60, 220];

/// A solid `w` × `h` PNG.
fn png(w: u32, h: u32, rgb: [u8; 3]) -> Vec<u8> {
    let mut out = Cursor::new(Vec::new());
    image::RgbImage::from_pixel(w, h, image::Rgb(rgb))
        .write_to(&mut out, image::ImageFormat::Png)
        .unwrap();
    out.into_inner()
}

/// A real, whole 10,000 × 10,000 PNG (one bit a pixel, all black: 12 KB
/// on disk, 100 MB as the 8-bit pixels a decoder would make).
fn huge_png() -> Vec<u8> {
    let (w, h) = (10_000u32, 10_000u32);
    let chunk = |out: &mut Vec<u8>, kind: &[u8], data: &[u8]| {
        out.extend_from_slice(&u32::try_from(data.len()).unwrap().to_be_bytes());
        let mut crc = flate2::Crc::new();
        crc.update(kind);
        crc.update(data);
        out.extend_from_slice(kind);
        out.extend_from_slice(data);
        out.extend_from_slice(&crc.sum().to_be_bytes());
    };
    let mut ihdr = Vec::new();
    ihdr.extend_from_slice(&w.to_be_bytes());
    ihdr.extend_from_slice(&h.to_be_bytes());
    ihdr.extend_from_slice(&[1, 0, 0, 0, 0]);
    let row = vec![0u8; 1 + (w as usize).div_ceil(8)];
    let mut z = flate2::write::ZlibEncoder::new(Vec::new(), flate2::Compression::fast());
    for _ in 0..h {
        z.write_all(&row).unwrap();
    }
    let idat = z.finish().unwrap();
    let mut out = b"\x89PNG\r\n\x1a\n".to_vec();
    chunk(&mut out, b"IHDR", &ihdr);
    chunk(&mut out, b"IDAT", &idat);
    chunk(&mut out, b"IEND", &[]);
    out
}

/// The four files every host must refuse, with what each refusal says.
fn bad_files() -> Vec<(&'static str, Vec<u8>, &'static str)> {
    let mut corrupt = png(64, 36, RED);
    let n = corrupt.len();
    corrupt.truncate(n * 2 / 3);
    let mut nine = png(16, 9, RED);
    nine.resize(9 * 1024 * 1024, 0);
    vec![
        ("corrupt.png", corrupt, "damaged PNG"),
        ("huge.png", huge_png(), "10000 × 10000 pixels"),
        ("nine.png", nine, "over the limit of 8388608 bytes (8 MiB)"),
        (
            "page.png",
            b"<!DOCTYPE html>\n<html><body>Not Found</body></html>\n".to_vec(),
            "not a PNG or a JPEG image (it is an HTML page)",
        ),
    ]
}

/// A world file in `dir` with one board whose slides are `slides`.
fn world(dir: &Path, slides: &[&str]) -> PathBuf {
    let list: Vec<String> = slides.iter().map(|s| format!("{s:?}")).collect();
    let text = format!(
        "name = \"Deck room\"\n[[slideboard]]\nid = \"board\"\nposition = [0, 0, -3]\nsize = [3.2, 1.8]\nslides = [{}]\n",
        list.join(", ")
    );
    let path = dir.join("world.toml");
    std::fs::write(&path, text).unwrap();
    path
}

/// One HTTP request: the status, the content type and the body. A host
/// that answers before reading all of `body` may close early: its answer
/// is read all the same.
fn request(
    method: &str,
    url: &str,
    path: &str,
    token: Option<&str>,
    body: &[u8],
) -> (u16, String, Vec<u8>) {
    let addr = url.trim_start_matches("ws://").split('/').next().unwrap();
    let mut s = std::net::TcpStream::connect(addr).unwrap();
    s.set_read_timeout(Some(Duration::from_secs(20))).unwrap();
    let auth = token.map_or_else(String::new, |t| format!("Authorization: Bearer {t}\r\n"));
    let head = format!(
        "{method} {path} HTTP/1.1\r\nHost: {addr}\r\n{auth}Content-Length: {}\r\nConnection: close\r\n\r\n",
        body.len()
    );
    // Read beside the sending, so that an early answer is had before the
    // host's close cuts the connection.
    let mut w = s.try_clone().unwrap();
    let body = body.to_vec();
    let sender = std::thread::spawn(move || {
        let _ = w
            .write_all(head.as_bytes())
            .and_then(|()| w.write_all(&body));
    });
    let mut all = Vec::new();
    let _ = s.read_to_end(&mut all);
    let _ = sender.join();
    let split = all
        .windows(4)
        .position(|w| w == b"\r\n\r\n")
        .expect("an HTTP answer");
    let head = String::from_utf8_lossy(&all[..split]).into_owned();
    let status = head.split_whitespace().nth(1).unwrap().parse().unwrap();
    let kind = head
        .lines()
        .find_map(|l| {
            l.to_ascii_lowercase()
                .strip_prefix("content-type:")
                .map(|v| v.trim().to_string())
        })
        .unwrap_or_default();
    (status, kind, all[split + 4..].to_vec())
}

fn hash(bytes: &[u8]) -> String {
    world::objects::picture::content_hash(bytes)
}

/// The rendered board's pixels between board (u, v) 0.1 and 0.9: how many,
/// and how many are clearly red and clearly blue.
const BOARD_COLOURS: &str = r#"(() => {
  const ls = window.livingspace, b = ls.room().boards.board, c = document.getElementById('view');
  const px = ls.pixels(), s = c.width / c.clientWidth;
  const p = ls.project(ls.onBoardAt(b, [0.1, 0.9])), q = ls.project(ls.onBoardAt(b, [0.9, 0.1]));
  const out = { n: 0, red: 0, blue: 0, green: 0 };
  for (let y = Math.ceil(p[1] * s); y < q[1] * s; y++) for (let x = Math.ceil(p[0] * s); x < q[0] * s; x++) {
    const i = 4 * (y * c.width + x), [r, g, bl] = [px[i], px[i + 1], px[i + 2]];
    out.n++;
    if (r > g + 80 && r > bl + 80) out.red++;
    if (bl > r + 80 && bl > g + 50) out.blue++;
    if (g > r + 80 && g > bl + 80) out.green++;
  }
  return out;
})()"#;

/// Six metres in front of the board, looking at its middle (orbit camera).
const AIM: &str = "(() => { const ls = window.livingspace, b = ls.room().boards.board, q = b.orientation;
  const n = [2 * (q[0] * q[2] + q[3] * q[1]), 2 * (q[1] * q[2] - q[3] * q[0]), 1 - 2 * (q[0] * q[0] + q[1] * q[1])];
  ls.cam.follow = false;
  Object.assign(ls.cam, { target: [b.position[0], b.bottom + b.size[1] / 2, b.position[2]], yaw: Math.atan2(n[0], n[2]), pitch: 0, dist: 6 }); })()";

fn fraction(v: &serde_json::Value, key: &str) -> f64 {
    v[key].as_f64().unwrap() / v["n"].as_f64().unwrap().max(1.0)
}

#[actix_rt::test]
async fn a_world_files_two_pngs_are_served_shown_on_the_board_and_reached_by_slide_next() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::create_dir(dir.path().join("deck")).unwrap();
    let (red, blue) = (png(320, 180, RED), png(320, 180, BLUE));
    std::fs::write(dir.path().join("deck/01.png"), &red).unwrap();
    std::fs::write(dir.path().join("deck/02.png"), &blue).unwrap();
    let file = world(dir.path(), &["deck/01.png", "deck/02.png"]);
    let (_host, url) = start_host(&["--heartbeat", "1", "--world", file.to_str().unwrap()]);

    for bytes in [&red, &blue] {
        let (status, kind, body) =
            request("GET", &url, &format!("/slides/{}", hash(bytes)), None, b"");
        assert_eq!((status, kind.as_str()), (200, "image/png"));
        assert_eq!(&body, bytes, "served as it was named");
    }
    let (status, _, _) = request(
        "GET",
        &url,
        &format!("/slides/{}", hash(b"other")),
        None,
        b"",
    );
    assert_eq!(status, 404);
    let (status, _, _) = request("GET", &url, "/slides/..%2Fworld.toml", None, b"");
    assert_eq!(status, 400);

    let Some(chrome) = chromium() else { return };
    let _alone = common::cdp::ONE_BROWSER.lock().await;
    let http = url.replace("ws://", "http://").replace("/ws", "/");
    let mut page = Chrome::open(chrome, &format!("{http}?name=Viewer")).await;
    page.wait_for(
        "window.livingspace.joined && window.livingspace.board('board') && window.livingspace.board('board').imageShown",
        "the first image on the board",
        30,
    )
    .await;
    page.eval(AIM).await;
    let first = page.eval(BOARD_COLOURS).await;
    println!("slide 1 on the rendered board: {first}");
    assert!(
        fraction(&first, "red") > 0.6,
        "the red PNG is not on the board: {first}"
    );
    assert!(fraction(&first, "blue") < 0.02, "{first}");
    page.screenshot(&screenshot_dir().join("board_image_1.png"))
        .await;

    // `slide next` from a native member's script.
    let script = dir.path().join("next.txt");
    std::fs::write(&script, "0.3 slide next\n").unwrap();
    let report = dir.path().join("turner.json");
    let (status, err) = Proc::spawn(&[
        "join",
        &url,
        "--name",
        "Turner",
        "--script",
        script.to_str().unwrap(),
        "--duration",
        "1.5",
        "--report",
        report.to_str().unwrap(),
    ])
    .wait(30);
    assert!(status.success(), "{err}");
    let r: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&report).unwrap()).unwrap();
    assert_eq!(r["actions"][0]["result"], "applied", "{r}");
    page.wait_for(
        "(d => d && d.slide === 1 && d.imageShown)(window.livingspace.board('board'))",
        "the second image on the board",
        20,
    )
    .await;
    let second = page.eval(BOARD_COLOURS).await;
    println!("slide 2 on the rendered board: {second}");
    assert!(
        fraction(&second, "blue") > 0.6,
        "the blue PNG is not on the board: {second}"
    );
    assert!(fraction(&second, "red") < 0.02, "{second}");
    page.screenshot(&screenshot_dir().join("board_image_2.png"))
        .await;
    let errors = page.console_errors().to_vec();
    assert!(errors.is_empty(), "the console showed errors: {errors:#?}");
}

#[actix_rt::test]
async fn a_deck_dropped_on_the_page_is_uploaded_and_shown() {
    let Some(chrome) = chromium() else { return };
    let _alone = common::cdp::ONE_BROWSER.lock().await;
    let (_host, url) = start_host(&["--heartbeat", "1"]);
    let http = url.replace("ws://", "http://").replace("/ws", "/");
    let mut page = Chrome::open(chrome, &format!("{http}?name=Presenter")).await;
    page.wait_for(
        "window.livingspace.joined && window.livingspace.board('board')",
        "the board drawn",
        30,
    )
    .await;
    // Two files dropped on the board (given in the wrong order: the page
    // sorts them by name): a green and a blue PNG, made by the page's own
    // canvas, in a drop event at the board's middle on screen.
    page.eval(AIM).await;
    page.eval(
        "(async () => {
           const ls = window.livingspace, b = ls.room().boards.board;
           const file = (name, colour) => new Promise(ok => {
             const c = document.createElement('canvas'); c.width = 320; c.height = 180;
             const g = c.getContext('2d'); g.fillStyle = colour; g.fillRect(0, 0, 320, 180);
             c.toBlob(b => ok(new File([b], name, { type: 'image/png' })), 'image/png');
           });
           const dt = new DataTransfer();
           dt.items.add(await file('02.png', '#2040e0'));
           dt.items.add(await file('01.png', '#20d020'));
           dt.items.add(new File(['notes'], 'notes.txt', { type: 'text/plain' }));
           ls.render();
           const [x, y] = ls.project(ls.onBoardAt(b, [0.5, 0.5]));
           const view = document.getElementById('view');
           view.dispatchEvent(new DragEvent('dragover', { dataTransfer: dt, clientX: x, clientY: y, bubbles: true, cancelable: true }));
           view.dispatchEvent(new DragEvent('drop', { dataTransfer: dt, clientX: x, clientY: y, bubbles: true, cancelable: true }));
         })()",
    )
    .await;
    page.wait_for(
        "window.livingspace.outcomes.some(o => o.kind === 'applied' && o.what.startsWith('the deck'))",
        "the deck applied",
        30,
    )
    .await;
    let uploads = page.eval("window.livingspace.uploads").await;
    assert_eq!(uploads.as_array().unwrap().len(), 2, "{uploads}");
    assert_eq!(
        (uploads[0]["file"].as_str(), uploads[1]["file"].as_str()),
        (Some("01.png"), Some("02.png"))
    );
    for u in uploads.as_array().unwrap() {
        assert_eq!(u["status"], 200, "{uploads}");
        let (status, kind, _) = request(
            "GET",
            &url,
            &format!("/slides/{}", u["hash"].as_str().unwrap()),
            None,
            b"",
        );
        assert_eq!((status, kind.as_str()), (200, "image/png"));
    }
    page.wait_for(
        "(d => d && d.slide === 0 && d.imageShown && d.image === window.livingspace.uploads[0].hash)(window.livingspace.board('board'))",
        "the uploaded image on the board",
        20,
    )
    .await;
    page.eval(AIM).await;
    let shown = page.eval(BOARD_COLOURS).await;
    println!("the dropped deck's first slide on the rendered board: {shown}");
    assert!(fraction(&shown, "green") > 0.6, "{shown}");
    let errors = page.console_errors().to_vec();
    assert!(errors.is_empty(), "the console showed errors: {errors:#?}");
}

/// The host's peak resident memory so far, KiB.
fn peak_kib(pid: u32) -> u64 {
    let status = std::fs::read_to_string(format!("/proc/{pid}/status")).unwrap();
    status
        .lines()
        .find_map(|l| l.strip_prefix("VmHWM:"))
        .and_then(|v| v.split_whitespace().next())
        .and_then(|v| v.parse().ok())
        .unwrap()
}

#[test]
fn a_world_file_naming_a_bad_image_is_refused_at_start_naming_it() {
    for (name, bytes, says) in bad_files() {
        let dir = tempfile::tempdir().unwrap();
        std::fs::write(dir.path().join(name), &bytes).unwrap();
        let file = world(dir.path(), &[name]);
        let p = Proc::spawn(&[
            "host",
            "--bind",
            "127.0.0.1:0",
            "--data",
            "memory",
            "--world",
            file.to_str().unwrap(),
        ]);
        let (status, err) = p.wait(30);
        assert!(!status.success(), "{name}: the host started");
        assert!(
            err.contains(&format!("slide image '{name}'")) && err.contains(says),
            "{name}: {err}"
        );
        println!("{name}: {}", err.lines().next().unwrap_or_default());
    }
}

#[actix_rt::test]
async fn bad_uploads_are_refused_with_reasons_and_only_a_moderator_or_the_presenter_may_upload() {
    let (host, url) = start_host(&["--heartbeat", "1", "--moderator-token", "chair-secret"]);
    let mut mo = actors::JoinOptions::new(url.clone(), "Chair");
    mo.moderator_token = Some("chair-secret".into());
    let chair = actors::join(mo).await.expect("the moderator joins");
    let guest = actors::join(actors::JoinOptions::new(url.clone(), "Guest"))
        .await
        .expect("joins");
    let good = png(32, 18, BLUE);

    let (status, _, body) = request("POST", &url, "/slides", None, &good);
    assert_eq!(status, 401, "{}", String::from_utf8_lossy(&body));
    let (status, _, body) = request("POST", &url, "/slides", Some("not-a-token"), &good);
    assert_eq!(status, 401, "{}", String::from_utf8_lossy(&body));
    let (status, _, body) = request(
        "POST",
        &url,
        "/slides",
        Some(&guest.welcome().resume_token),
        &good,
    );
    let text = String::from_utf8_lossy(&body);
    assert_eq!(status, 403, "{text}");
    assert!(text.contains("only a moderator or the presenter"), "{text}");

    let token = chair.welcome().resume_token.clone();
    let pid = host.child.id();
    for (name, bytes, says) in bad_files() {
        let before = peak_kib(pid);
        let (status, _, body) = request("POST", &url, "/slides", Some(&token), &bytes);
        let text = String::from_utf8_lossy(&body);
        let grew = peak_kib(pid).saturating_sub(before);
        println!("{name}: {status} {} (peak memory +{grew} KiB)", text.trim());
        assert!(status == 413 || status == 422, "{name}: {status} {text}");
        assert!(text.contains(says), "{name}: {text}");
        if name == "huge.png" {
            // Decoded, its pixels alone would be 100 MB.
            assert!(
                grew < 30 * 1024,
                "the 10,000 × 10,000 image grew the host by {grew} KiB"
            );
        }
        let (status, _, _) = request("GET", &url, &format!("/slides/{}", hash(&bytes)), None, b"");
        assert_eq!(status, 404, "{name} was kept");
    }
    // The host goes on: it serves, its members are still here, and a good
    // image passes.
    let (status, _, _) = request("GET", &url, "/healthz", None, b"");
    assert_eq!(status, 200);
    let (status, _, body) = request("POST", &url, "/slides", Some(&token), &good);
    let answer: serde_json::Value = serde_json::from_slice(&body).unwrap();
    assert_eq!(status, 200, "{answer}");
    assert_eq!(answer["hash"], hash(&good));
    assert_eq!(
        (answer["width"].as_u64(), answer["height"].as_u64()),
        (Some(32), Some(18))
    );
    let slide = |image: String| world::objects::Slide {
        title: "one".into(),
        bullets: Vec::new(),
        image: Some(image),
    };
    let deck = |image: String| world::objects::Intent::Deck {
        board: "board".into(),
        slides: vec![slide(image)],
    };
    // The guest may not make it the deck; nor may anyone name an image
    // never uploaded.
    match guest.acts().act(deck(hash(&good))).await {
        Some(net::Outcome::Refused { message, .. }) => {
            assert!(
                message.contains("only a moderator or the presenter"),
                "{message}"
            );
        }
        other => panic!("the guest's deck: {other:?}"),
    }
    match chair.acts().act(deck(hash(b"never sent"))).await {
        Some(net::Outcome::Refused { message, .. }) => {
            assert!(message.contains("never uploaded"), "{message}");
        }
        other => panic!("a deck of an unknown image: {other:?}"),
    }
    match chair.acts().act(deck(hash(&good))).await {
        Some(net::Outcome::Applied { object, .. }) => assert_eq!(object, "board"),
        other => panic!("the moderator's deck: {other:?}"),
    }
    tokio::time::sleep(Duration::from_millis(300)).await;
    let seen = guest.acts().room();
    assert_eq!(
        seen.boards["board"].slides,
        vec![slide(hash(&good))],
        "the guest sees the new deck"
    );
}

#[actix_rt::test]
async fn an_uploaded_deck_survives_sigkill_of_the_host_after_its_ack() {
    let data = tempfile::tempdir().unwrap();
    let data_arg = data.path().to_str().unwrap().to_string();
    let dir = tempfile::tempdir().unwrap();
    let files: Vec<(PathBuf, Vec<u8>)> = [("one.png", RED), ("two.png", BLUE)]
        .iter()
        .map(|(n, c)| {
            let p = dir.path().join(n);
            let bytes = png(160, 90, *c);
            std::fs::write(&p, &bytes).unwrap();
            (p, bytes)
        })
        .collect();
    let (mut host, url) = start_host(&["--data", &data_arg]);
    let presenter = Proc::spawn(&[
        "join",
        &url,
        "--name",
        "Presenter",
        "--slides",
        files[0].0.to_str().unwrap(),
        files[1].0.to_str().unwrap(),
        "--duration",
        "30",
    ]);
    let acked = presenter.line_with("slides:", 30);
    assert!(acked.contains("2 image(s) on board 'board'"), "{acked}");
    // Killed outright straight after the acknowledgement: no shutdown.
    host.child.kill().unwrap();
    host.child.wait().unwrap();
    drop(presenter);

    let (_host2, url2) = start_host(&["--data", &data_arg]);
    for (_, bytes) in &files {
        let (status, kind, body) =
            request("GET", &url2, &format!("/slides/{}", hash(bytes)), None, b"");
        assert_eq!((status, kind.as_str()), (200, "image/png"));
        assert_eq!(&body, bytes);
    }
    let c = actors::join(actors::JoinOptions::new(url2, "Later"))
        .await
        .expect("joins");
    let b = &c.welcome().room.boards["board"];
    let images: Vec<Option<String>> = b.slides.iter().map(|s| s.image.clone()).collect();
    assert_eq!(
        images,
        files.iter().map(|(_, b)| Some(hash(b))).collect::<Vec<_>>()
    );
    let titles: Vec<&str> = b.slides.iter().map(|s| s.title.as_str()).collect();
    assert_eq!(titles, ["one", "two"]);
}

#[actix_rt::test]
async fn a_deck_uploaded_to_one_host_of_a_cluster_is_shown_and_served_by_another() {
    let Some(nats) = common::nats::nats_server() else {
        return;
    };
    let host = |id: &str| {
        start_host(&[
            "--cluster",
            &nats.url,
            "--host-id",
            id,
            "--cluster-timeout",
            "2",
            "--heartbeat",
            "0.2",
        ])
    };
    let (_a, url_a) = host("a");
    let (_b, url_b) = host("b");
    let up = actors::join(actors::JoinOptions::new(url_a.clone(), "Uploader"))
        .await
        .expect("joins a");
    let seer = actors::join(actors::JoinOptions::new(url_b.clone(), "Seer"))
        .await
        .expect("joins b");
    let image = png(64, 36, BLUE);
    let h = actors::upload_slide(&url_a, &up.welcome().resume_token, &image)
        .await
        .expect("uploaded");
    assert_eq!(h, hash(&image));
    let deck = world::objects::Intent::Deck {
        board: "board".into(),
        slides: vec![world::objects::Slide {
            title: "from a".into(),
            bullets: Vec::new(),
            image: Some(h.clone()),
        }],
    };
    match up.acts().act(deck).await {
        Some(net::Outcome::Applied { .. }) => {}
        other => panic!("the deck: {other:?}"),
    }
    let deadline = std::time::Instant::now() + Duration::from_secs(10);
    while seer.acts().room().boards["board"].slides[0]
        .image
        .as_deref()
        != Some(h.as_str())
    {
        assert!(
            std::time::Instant::now() < deadline,
            "host b's member never saw the deck"
        );
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
    // Host b never got the upload: it serves the image from the zone's
    // object store.
    let (status, kind, body) = request("GET", &url_b, &format!("/slides/{h}"), None, b"");
    assert_eq!((status, kind.as_str()), (200, "image/png"));
    assert_eq!(body, image);
}
