//! The page in real Chromium (headless, driven over the DevTools protocol):
//! with a host, a walking bot and a native observer running, the page
//! joins, draws the avatars, walks with the keys, clicks a board button
//! and draws on the board, talks through the fake microphone and hears the
//! host's mix; the native observer's report shows each.

mod common;

use std::path::Path;
use std::time::Duration;

use common::Cutter;
use common::cdp::{Chrome, base64_decode, chromium, screenshot_dir};
use common::process::{Proc, start_host};
use serde_json::Value;

/// For each avatar in view: its name and how many pixels differ between
/// the room drawn with it and the room drawn without avatars (the WebGL
/// canvas read back in the task that drew it).
const AVATAR_PIXELS: &str = r#"(() => {
  const ls = window.livingspace, c = document.getElementById('view');
  const grab = () => ls.pixels();
  ls.hideAvatars = false;
  const shown = grab(), s = c.width / c.clientWidth;
  const boxes = ls.avatars().map(a => {
    const pts = a.joints_mm.map(j => ls.project([a.root[0] + j[0] / 1000, a.root[1] + j[1] / 1000, a.root[2] + j[2] / 1000])).filter(Boolean);
    const xs = pts.map(p => p[0] * s), ys = pts.map(p => p[1] * s);
    return { id: a.id, name: ls.names().get(a.id), box: [Math.min(...xs) - 3, Math.min(...ys) - 3, Math.max(...xs) + 3, Math.max(...ys) + 3] };
  }).filter(a => a.box[0] >= 0 && a.box[1] >= 0 && a.box[2] < c.width && a.box[3] < c.height);
  ls.hideAvatars = true;
  const empty = grab();
  ls.hideAvatars = false;
  return boxes.map(a => {
    let n = 0;
    for (let y = Math.floor(a.box[1]); y <= a.box[3]; y++) for (let x = Math.floor(a.box[0]); x <= a.box[2]; x++) {
      const i = 4 * (y * c.width + x);
      if (Math.abs(shown[i] - empty[i]) + Math.abs(shown[i + 1] - empty[i + 1]) + Math.abs(shown[i + 2] - empty[i + 2]) > 30) n++;
    }
    return { name: a.name, differing: n };
  });
})()"#;

/// The page's own avatar: pelvis position (from the host's poses).
const OWN_POSITION: &str = "(() => { const a = window.livingspace.avatars().find(a => a.id === window.livingspace.me()); return a ? a.root : null; })()";

/// The outcome of the page's intent named `what` (as the page names them:
/// the sensor touched, `drawing`, `sit`…), once it has come.
async fn outcome(page: &mut Chrome, what: &str) -> Value {
    page.wait_for(
        &format!("window.livingspace.outcomes.find(o => o.what === '{what}')"),
        &format!("the outcome of '{what}'"),
        10,
    )
    .await
}

/// A click where the page's expression `at` says ([x, y], CSS pixels).
async fn click_at(page: &mut Chrome, at: &str) {
    let p = page.eval(at).await;
    page.click(p[0].as_f64().unwrap(), p[1].as_f64().unwrap())
        .await;
}

/// The page's status line once it starts with `prefix`.
async fn status_once(page: &mut Chrome, prefix: &str) -> Value {
    page.wait_for(
        &format!(
            "(t => t.startsWith('{prefix}') && t)(document.getElementById('status').textContent)"
        ),
        &format!("a status line starting '{prefix}'"),
        20,
    )
    .await
}

fn read_json(path: &Path) -> Value {
    serde_json::from_str(&std::fs::read_to_string(path).expect("the report was written"))
        .expect("the report is JSON")
}

fn flat_distance(a: &Value, b: &Value) -> f64 {
    let f = |v: &Value, i: usize| v[i].as_f64().unwrap();
    (f(a, 0) - f(b, 0)).hypot(f(a, 2) - f(b, 2))
}

#[actix_rt::test]
async fn the_page_takes_part_and_native_members_see_it() {
    let _alone = common::cdp::ONE_BROWSER.lock().await;
    let Some(chrome) = chromium() else { return };
    let (_host, ws_url) = start_host(&["--heartbeat", "1"]);
    let http = ws_url.replace("ws://", "http://").replace("/ws", "/");
    let _bot = Proc::spawn(&[
        "join",
        &ws_url,
        "--name",
        "Ada",
        "--drive",
        "circle:1.5:0.6",
        "--start",
        "2,1",
        "--duration",
        "120",
        "--mic",
        "sine:330",
    ]);
    let dir = tempfile::tempdir().unwrap();
    let report = dir.path().join("observer.json");
    let observer = Proc::spawn(&[
        "join",
        &ws_url,
        "--name",
        "Observer",
        "--start=-4,3",
        "--duration",
        "120",
        "--report",
        report.to_str().unwrap(),
    ]);
    observer.line_with("joined", 20);
    let shots = screenshot_dir();

    // Without a name the page watches: it lists who is here and shows the
    // slide.
    let mut page = Chrome::open(chrome, &http).await;
    status_once(&mut page, "watching as viewer-").await;
    let listed = page
        .wait_for(
            "(t => t.includes('Ada') && t.includes('Observer') && t)(document.getElementById('people').textContent)",
            "the members listed",
            20,
        )
        .await;
    assert!(!listed.as_str().unwrap().contains("viewer-"), "{listed}");
    let slide = page
        .eval("document.getElementById('slide').textContent")
        .await;
    assert!(
        slide.as_str().unwrap().contains("Welcome to livingspace"),
        "{slide}"
    );
    assert!(page.eval("document.getElementById('acts').hidden").await == Value::Bool(true));

    // With a name it takes part.
    page.navigate(&format!("{http}?name=Browser")).await;
    page.wait_for(
        "window.livingspace && window.livingspace.joined && window.livingspace.avatars().length >= 3",
        "the page to join and draw the members' avatars",
        30,
    )
    .await;
    let me = page.eval("window.livingspace.me()").await;
    // Ada hums: the mixer's levels mark her talking, and never the silent
    // observer (the page's own microphone may have started by now).
    let talking = page
        .wait_for(
            "[...window.livingspace.talking.keys()].map(id => window.livingspace.names().get(id)).filter(n => n === 'Ada')",
            "Ada shown talking",
            10,
        )
        .await;
    assert_eq!(talking, serde_json::json!(["Ada"]));
    let all = page
        .eval(
            "[...window.livingspace.talking.keys()].map(id => window.livingspace.names().get(id))",
        )
        .await;
    assert!(!all.to_string().contains("Observer"), "{all}");

    // Avatars appear: from the orbit camera, each avatar in view changes
    // the pixels where it stands.
    page.eval("document.getElementById('camera').click()").await;
    assert_eq!(
        page.eval("window.livingspace.cam.follow").await,
        Value::Bool(false)
    );
    tokio::time::sleep(Duration::from_millis(300)).await;
    let seen = page.eval(AVATAR_PIXELS).await;
    let seen = seen.as_array().expect("a list of avatars in view");
    assert!(seen.len() >= 2, "fewer than two avatars in view: {seen:?}");
    for a in seen {
        assert!(
            a["differing"].as_u64().unwrap() > 40,
            "an avatar draws nothing: {seen:?}"
        );
    }
    page.screenshot(&shots.join("room.png")).await;

    // Keys walk the avatar (the host runs its pilot): towards the board,
    // from the follow camera.
    page.eval("document.getElementById('camera').click()").await;
    let before = page
        .wait_for(OWN_POSITION, "the page's own avatar", 10)
        .await;
    page.key("KeyW", true).await;
    tokio::time::sleep(Duration::from_millis(1500)).await;
    page.key("KeyW", false).await;
    tokio::time::sleep(Duration::from_millis(600)).await;
    let after = page.eval(OWN_POSITION).await;
    let walked = flat_distance(&before, &after);
    assert!(
        (1.5..3.0).contains(&walked),
        "walked {walked} m in 1.5 s: {before} → {after}"
    );

    // A click on "next": out of reach, so the avatar points at it, and
    // the slide moves on for everyone.
    click_at(
        &mut page,
        "(() => { const b = Object.values(window.livingspace.room().boards)[0]; return window.livingspace.project(window.livingspace.buttons(b).next); })()",
    )
    .await;
    let next = outcome(&mut page, "board.next").await;
    assert_eq!(next["kind"], "applied", "{next}");
    page.wait_for(
        "window.livingspace.avatars().some(a => a.id === window.livingspace.me() && a.beam)",
        "the pointing beam",
        10,
    )
    .await;
    // (The beam shows in this screenshot.)
    page.screenshot(&shots.join("pointing.png")).await;

    // Drawing on the board: a drag across its face is a stroke.
    let path = page
        .eval("(() => { const ls = window.livingspace, b = Object.values(ls.room().boards)[0]; \
               return [0.25, 0.35, 0.45, 0.55, 0.65, 0.75].map((u, i) => ls.project(ls.onBoardAt(b, [u, 0.4 + 0.15 * Math.sin(i)]))); })()")
        .await;
    let points: Vec<(f64, f64)> = path
        .as_array()
        .unwrap()
        .iter()
        .map(|p| (p[0].as_f64().unwrap(), p[1].as_f64().unwrap()))
        .collect();
    page.drag(&points).await;
    let drawn = outcome(&mut page, "drawing").await;
    assert_eq!(drawn["kind"], "applied", "{drawn}");
    page.wait_for(
        "Object.values(window.livingspace.room().boards)[0].strokes[1].length",
        "the stroke on the board",
        10,
    )
    .await;
    tokio::time::sleep(Duration::from_millis(300)).await;
    page.screenshot(&shots.join("board.png")).await;

    // Voice: the fake microphone goes out through WebCodecs' Opus encoder,
    // and the host's mix (Ada's hum) comes back, decoded and played.
    let v = page
        .wait_for(
            "(() => { const v = window.livingspace.voice; return v.error || (v.sent > 50 && v.decoded > 50 && window.livingspace.heardLevel() > 0.001 ? v : null); })()",
            "voice both ways",
            20,
        )
        .await;
    assert!(v.is_object(), "voice failed: {v}");
    println!("the page's voice: {}", v["clock"]);
    // Its frames are timed to the mixer, as `join`'s are: the host's pongs
    // give the page the mixer's phase. Set half a frame off, the page's send
    // clock comes back to it at the next pong, and the host sees the page's
    // frames land in the window before its ticks, where Ada's (a `join`)
    // land.
    page.wait_for(
        "window.livingspace.voice.clock.phase !== null",
        "the page's send clock timed to the mixer",
        10,
    )
    .await;
    let realigned = page
        .eval(
            "(c => { c.phase = (c.phase + 10000) % 20000; return c.realigned; })(window.livingspace.voice.clock)",
        )
        .await
        .as_u64()
        .unwrap();
    page.wait_for(
        &format!("window.livingspace.voice.clock.realigned > {realigned}"),
        "the page's send clock back on the mixer's phase",
        10,
    )
    .await;
    // The host's leads are over its latest 250 frames (5 s).
    tokio::time::sleep(Duration::from_millis(5500)).await;
    let stats = page.eval("fetch('/stats').then(r => r.json())").await;
    let clock = page.eval("window.livingspace.voice.clock").await;
    let ada = page
        .eval("[...window.livingspace.names()].find(([, n]) => n === 'Ada')[0]")
        .await;
    let streams = &stats["voice"]["streams"];
    let lead = |id: &Value, q: &str| {
        streams[id.to_string()][format!("lead_{q}_us")]
            .as_u64()
            .unwrap_or_else(|| panic!("no stream {id} at the host: {streams}"))
    };
    println!(
        "the page's send clock {clock}; its frames land before the tick (p10, p50, p90) {} / {} / {} µs, Ada's {} / {} / {} µs",
        lead(&me, "p10"),
        lead(&me, "p50"),
        lead(&me, "p90"),
        lead(&ada, "p10"),
        lead(&ada, "p50"),
        lead(&ada, "p90"),
    );
    // A frame that lands within the early tick's window (audio::clock::
    // EARLY_US before the tick is due) is mixed the moment it lands; one
    // that lands just after a tick waits a whole frame. The page's median
    // is `join`'s, within what the page's busier thread adds to its sends
    // (at a free phase it would stand anywhere in the frame).
    let early = i64::try_from(audio::clock::EARLY_US).unwrap();
    let (page_lead, join_lead) = (lead(&me, "p50") as i64, lead(&ada, "p50") as i64);
    assert!(
        page_lead > 0 && page_lead <= early && (page_lead - join_lead).abs() <= 4_000,
        "the page's frames land {page_lead} µs before the tick (median), Ada's {join_lead}: {streams}"
    );
    // Muted, nothing goes; holding T talks anyway.
    page.eval("document.getElementById('mute').click()").await;
    tokio::time::sleep(Duration::from_millis(300)).await;
    let muted_at = page
        .eval("window.livingspace.voice.sent")
        .await
        .as_u64()
        .unwrap();
    tokio::time::sleep(Duration::from_secs(1)).await;
    let muted = page
        .eval("window.livingspace.voice.sent")
        .await
        .as_u64()
        .unwrap()
        - muted_at;
    assert!(muted <= 1, "{muted} frames sent while muted");
    page.key("KeyT", true).await;
    tokio::time::sleep(Duration::from_secs(1)).await;
    page.key("KeyT", false).await;
    let talked = page
        .eval("window.livingspace.voice.sent")
        .await
        .as_u64()
        .unwrap()
        - muted_at;
    assert!(talked >= 25, "{talked} frames in a second of push-to-talk");
    page.eval("document.getElementById('mute').click()").await;
    assert_eq!(
        page.eval("window.livingspace.voice.error").await,
        Value::Null
    );

    // Sitting: "sit" by the board finds no chair near enough, and the page
    // says why; a click on a chair sits there, another stands up.
    page.eval("document.getElementById('sit').click()").await;
    let refused = outcome(&mut page, "sit").await;
    assert_eq!(refused["kind"], "refused", "{refused}");
    let notice = page
        .eval("document.getElementById('notice').textContent")
        .await;
    assert!(
        notice.as_str().unwrap().contains("no free chair"),
        "{notice}"
    );
    page.eval("document.getElementById('camera').click()").await;
    tokio::time::sleep(Duration::from_millis(200)).await;
    const CHAIR: &str = "(() => { const ls = window.livingspace, c = ls.room().chairs.chair2; \
        return ls.project(ls.seatOf(c)); })()";
    click_at(&mut page, CHAIR).await;
    let sat = outcome(&mut page, "sit on chair2").await;
    assert_eq!(sat["kind"], "applied", "{sat}");
    assert_eq!(
        page.eval("window.livingspace.room().seated.chair2").await,
        me
    );
    click_at(&mut page, CHAIR).await;
    let stood = outcome(&mut page, "stand").await;
    assert_eq!(stood["kind"], "applied", "{stood}");

    let errors = page.console_errors().to_vec();
    assert!(errors.is_empty(), "the console showed errors: {errors:#?}");
    // For the record: how the host fared beside a software-rendering
    // Chromium on the same cores.
    println!(
        "host: {}",
        page.eval("fetch('/stats').then(r => r.text())").await
    );
    drop(page);

    // The native observer saw all of it.
    tokio::time::sleep(Duration::from_millis(500)).await;
    observer.interrupt();
    let (status, err) = observer.wait(20);
    assert!(status.success(), "{err}");
    let r = read_json(&report);
    let board = &r["boards"]["board"];
    assert_eq!(board["slide"], 1, "the observer's board: {board}");
    assert_eq!(board["strokes"], 1, "the observer's board: {board}");
    let browser = r["peers"]
        .as_array()
        .unwrap()
        .iter()
        .find(|p| p["id"] == me)
        .unwrap_or_else(|| panic!("the observer never saw the page: {r}"));
    assert_eq!(browser["name"], "Browser");
    // The page's voice reached the native listener: the host mixed it into
    // what the observer heard.
    let speakers = r["voice"]["speakers"].as_array().unwrap();
    assert!(
        speakers.iter().any(|s| s["id"] == me),
        "the observer heard {speakers:?}, not the page ({me})"
    );
    println!("the observer heard {speakers:?}; the page is {me}");
    let last = &browser["last_position"];
    assert!(
        flat_distance(last, &after) < 0.2,
        "the observer has the page at {last}, the page itself at {after}"
    );
}

#[actix_rt::test]
async fn the_page_joins_with_the_hosts_token_and_says_why_when_it_is_wrong() {
    let _alone = common::cdp::ONE_BROWSER.lock().await;
    let Some(chrome) = chromium() else { return };
    let (_host, ws_url) = start_host(&["--token", "letmein"]);
    let http = ws_url.replace("ws://", "http://").replace("/ws", "/");
    let mut page = Chrome::open(chrome, &format!("{http}?name=Bo&token=guess")).await;
    let status = status_once(&mut page, "refused").await;
    assert!(status.as_str().unwrap().contains("wrong token"), "{status}");
    // The form: name and the right token.
    page.eval(
        "document.getElementById('name').value = 'Bo'; document.getElementById('token').value = 'letmein'; \
         document.getElementById('go').click()",
    )
    .await;
    let status = status_once(&mut page, "joined").await;
    assert_eq!(status, "joined as Bo");
    let errors = page.console_errors().to_vec();
    assert!(errors.is_empty(), "the console showed errors: {errors:#?}");
}

/// A participant page whose connection drops (cut in the network, as a
/// dropped Wi-Fi would) comes back by itself with its resume token as the
/// same member.
#[actix_rt::test]
async fn a_page_whose_connection_drops_comes_back_as_the_same_member() {
    let _alone = common::cdp::ONE_BROWSER.lock().await;
    let Some(chrome) = chromium() else { return };
    let (_host, ws_url) = start_host(&["--heartbeat", "1", "--resume-window", "30"]);
    let to = ws_url
        .trim_start_matches("ws://")
        .trim_end_matches("/ws")
        .parse()
        .expect("the host's address");
    let proxy = Cutter::start(to).await;
    let http = format!("http://{}/?name=Wanderer", proxy.addr);
    let mut page = Chrome::open(chrome, &http).await;
    assert_eq!(status_once(&mut page, "joined").await, "joined as Wanderer");
    let me = page.eval("window.livingspace.me()").await;
    assert!(me.as_u64().is_some(), "{me}");

    proxy.cut();
    let back = page
        .wait_for(
            "window.livingspace.joined && window.livingspace.reconnects",
            "the page to reconnect by itself",
            15,
        )
        .await;
    assert_eq!(back, 1);
    assert_eq!(page.eval("window.livingspace.me()").await, me);
    assert_eq!(
        page.eval("window.livingspace.resumed").await,
        Value::Bool(true)
    );
    assert_eq!(status_once(&mut page, "back").await, "back as Wanderer");

    let errors = page.console_errors().to_vec();
    assert!(errors.is_empty(), "the console showed errors: {errors:#?}");
}

#[test]
fn base64_reads_what_devtools_sends() {
    assert_eq!(base64_decode("iVBORw=="), b"\x89PNG");
    assert_eq!(base64_decode("aGVsbG8gd29ybGQ="), b"hello world");
}
