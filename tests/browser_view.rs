//! The page's 3D view in real Chromium (headless, WebGL2 through
//! SwiftShader): each member drawn in its own avatar's body, in that
//! file's colours, its skinned knees bending as it walks; the slide legible
//! on the board itself; a VRM member in its own textured body; the frame
//! time with fifty walking members; the acoustic places drawn and the one
//! you are in said; and, without WebGL2, the page saying so and still
//! listing who is there.

mod common;

use std::time::Duration;

use common::cdp::{Chrome, chromium, screenshot_dir};
use common::process::{Proc, start_host};
use serde_json::Value;

/// Reads the WebGL canvas back in the task that drew it (`ls.render()`),
/// with and without the avatars, and aims the orbit camera at member `id`
/// first. For the pixels that member changes: how many, a 12-bin hue
/// histogram weighted by saturation, and how many fall in each of
/// NancyPrototypes.wrl's Materials' hues (Skin_Color 0.749 0.601 0.462,
/// hue 29°; Shirt_Color 0.6 0.0745 0.1137, hue 356°; Pants_Color 0.054
/// 0.233 0.39, hue 208°).
const BODY_COLOURS: &str = r#"((id) => {
  const ls = window.livingspace, c = document.getElementById('view');
  const a = ls.avatars().find(a => a.id === id);
  Object.assign(ls.cam, { target: [a.root[0], a.root[1] - 0.1, a.root[2]], dist: 3.2, pitch: 0.15 });
  const grab = () => ls.pixels();
  ls.hideAvatars = false;
  const shown = grab();
  const pts = ls.avatars().find(a => a.id === id).joints_mm.map(j => ls.project([a.root[0] + j[0] / 1000, a.root[1] + j[1] / 1000, a.root[2] + j[2] / 1000])).filter(Boolean);
  const s = c.width / c.clientWidth, pad = 40;
  const box = [Math.max(0, Math.min(...pts.map(p => p[0])) * s - pad), Math.max(0, Math.min(...pts.map(p => p[1])) * s - pad),
    Math.min(c.width - 1, Math.max(...pts.map(p => p[0])) * s + pad), Math.min(c.height - 1, Math.max(...pts.map(p => p[1])) * s + pad)];
  ls.hideAvatars = true;
  const empty = grab();
  ls.hideAvatars = false;
  const out = { n: 0, skin: 0, red: 0, blue: 0, hist: new Array(12).fill(0) };
  for (let y = Math.floor(box[1]); y <= box[3]; y++) for (let x = Math.floor(box[0]); x <= box[2]; x++) {
    const i = 4 * (y * c.width + x);
    if (Math.abs(shown[i] - empty[i]) + Math.abs(shown[i + 1] - empty[i + 1]) + Math.abs(shown[i + 2] - empty[i + 2]) <= 30) continue;
    const [r, g, b] = [shown[i] / 255, shown[i + 1] / 255, shown[i + 2] / 255];
    const max = Math.max(r, g, b), min = Math.min(r, g, b), d = max - min, sat = max ? d / max : 0;
    if (d < 0.02) continue;
    let h = max === r ? ((g - b) / d) % 6 : max === g ? (b - r) / d + 2 : (r - g) / d + 4;
    h = (h * 60 + 360) % 360;
    out.n++; out.hist[Math.floor(h / 30)] += sat;
    if ((h >= 340 || h < 12) && sat >= 0.45) out.red++;
    else if (h >= 15 && h < 45 && sat >= 0.1 && max >= 0.35) out.skin++;
    else if (h >= 190 && h < 230 && sat >= 0.4) out.blue++;
  }
  const total = out.hist.reduce((x, y) => x + y, 0) || 1;
  out.hist = out.hist.map(v => v / total);
  return out;
})"#;

/// The id of the member named `name` once its glTF body is drawn.
async fn wearing_glb(page: &mut Chrome, name: &str) -> Value {
    page.wait_for(
        &format!(
            "(() => {{ const ls = window.livingspace; const id = [...ls.names()].find(([, n]) => n === '{name}'); \
             return id && ls.bodies().some(b => b.id === id[0] && b.body === 'glb') ? id[0] : null; }})()"
        ),
        &format!("{name} drawn in a glTF body"),
        30,
    )
    .await
}

#[actix_rt::test]
async fn each_member_wears_its_own_body_in_its_colours_and_its_knees_bend() {
    let Some(chrome) = chromium() else { return };
    let _alone = common::cdp::ONE_BROWSER.lock().await;
    let Some(nancy) = world::testdata::require("hanim_vrml/NancyPrototypes.wrl") else {
        return;
    };
    let (_host, ws_url) = start_host(&["--heartbeat", "1"]);
    let http = ws_url.replace("ws://", "http://").replace("/ws", "/");
    let walker = |name: &str, start: &str, avatar: Option<&str>| {
        let start = format!("--start={start}");
        let mut args = vec![
            "join",
            ws_url.as_str(),
            "--name",
            name,
            "--drive",
            "circle:1.2:1.0",
            start.as_str(),
            "--duration",
            "120",
        ];
        if let Some(a) = avatar {
            args.extend(["--avatar", a]);
        }
        let p = Proc::spawn(&args);
        p.line_with("joined", 20);
        p
    };
    let _nancy = walker("Nancy", "3.5,3", Some(nancy.to_str().unwrap()));
    let _plain = walker("Plain", "-3.5,3", None);
    let mut page = Chrome::open(chrome, &http).await;
    let nancy_id = wearing_glb(&mut page, "Nancy").await;
    let plain_id = wearing_glb(&mut page, "Plain").await;

    // Nancy's own colours where she stands; the default avatar's differ.
    let colours = |id: &Value| format!("{BODY_COLOURS}({id})");
    let n = page.eval(&colours(&nancy_id)).await;
    page.screenshot(&screenshot_dir().join("nancy.png")).await;
    let p = page.eval(&colours(&plain_id)).await;
    page.screenshot(&screenshot_dir().join("default_avatar.png"))
        .await;
    println!("Nancy's pixels {n}\nthe default avatar's {p}");
    let count = |v: &Value, k: &str| v[k].as_f64().unwrap();
    assert!(count(&n, "n") > 1500.0, "Nancy covers few pixels: {n}");
    for class in ["skin", "red", "blue"] {
        assert!(
            count(&n, class) > 0.03 * count(&n, "n"),
            "Nancy's {class} is missing: {n}"
        );
    }
    let hist = |v: &Value| -> Vec<f64> {
        v["hist"]
            .as_array()
            .unwrap()
            .iter()
            .map(|x| x.as_f64().unwrap())
            .collect()
    };
    let l1: f64 = hist(&n)
        .iter()
        .zip(hist(&p))
        .map(|(a, b)| (a - b).abs())
        .sum();
    assert!(
        count(&p, "n") > 1500.0 && l1 > 0.5,
        "the default avatar's hues ({p}) are Nancy's ({n}): L1 {l1:.2}"
    );

    // The skinned skeleton stands where the host's joints are (to 3 cm: a
    // part Nancy lacks, upper_back, has its rotation folded into its
    // children's), and a walker's knees bend: seen from her side, the
    // projected thigh and shin are not in line mid-stride.
    let sample = format!(
        "(() => {{ const ls = window.livingspace, id = {nancy_id}; ls.render();
          const names = {joints};
          let off = 0, worst = null;
          names.forEach((n) => {{
            const j = ls.joint(id, n), h = j.host; if (!j.at) return;
            const d = Math.hypot(j.at[0] - h[0], j.at[1] - h[1], j.at[2] - h[2]);
            if (d > off) {{ off = d; worst = n; }}
          }});
          const bend = (s) => {{
            const [h, k, f] = ['hip', 'knee', 'ankle'].map(p => ls.project(ls.joint(id, s + p).at));
            const t = [k[0] - h[0], k[1] - h[1]], u = [f[0] - k[0], f[1] - k[1]];
            return Math.acos(Math.min(1, (t[0] * u[0] + t[1] * u[1]) / Math.hypot(...t) / Math.hypot(...u))) * 180 / Math.PI;
          }};
          return {{ off, worst, left: bend('l_'), right: bend('r_'), body: ls.joint(id, 'l_knee').body }}; }})()",
        joints = page.eval("JSON.stringify(window.livingspace.joints)").await.as_str().unwrap(),
    );
    let mut most = 0f64;
    let mut off = 0f64;
    for _ in 0..30 {
        page.eval(&format!(
            "(() => {{ const ls = window.livingspace, a = ls.avatars().find(a => a.id === {nancy_id}); \
             Object.assign(ls.cam, {{ target: [a.root[0], 0.9, a.root[2]], dist: 4, pitch: 0.1, yaw: a.heading + Math.PI / 2 }}); }})()"
        ))
        .await;
        let s = page.eval(&sample).await;
        assert_eq!(s["body"], "glb", "{s}");
        most = most.max(
            s["left"]
                .as_f64()
                .unwrap()
                .max(s["right"].as_f64().unwrap()),
        );
        if s["off"].as_f64().unwrap() > off {
            off = s["off"].as_f64().unwrap();
            println!("{s}");
        }
        tokio::time::sleep(Duration::from_millis(100)).await;
    }
    println!(
        "Nancy's knees bend up to {most:.0}° projected; her bones are within {off:.3} m of the host's joints"
    );
    assert!(most > 15.0, "the knees stay straight: at most {most:.1}°");
    assert!(
        off < 0.03,
        "the skinned skeleton is {off:.3} m off the host's joints"
    );
    page.screenshot(&screenshot_dir().join("walking.png")).await;
    let errors = page.console_errors().to_vec();
    assert!(errors.is_empty(), "the console showed errors: {errors:#?}");
}

/// Members wearing debug_robot.vrm and RiggedFigure.glb are drawn in the
/// bodies made of their own meshes and textures (the robot's bars are
/// textured red, green and blue over a white base colour: red pixels show
/// the texture is drawn), their skinned skeletons on the host's joints.
#[actix_rt::test]
async fn a_vrm_member_is_drawn_in_its_own_textured_body_on_its_joints() {
    let Some(chrome) = chromium() else { return };
    let _alone = common::cdp::ONE_BROWSER.lock().await;
    let (Some(robot), Some(figure)) = (
        world::testdata::require("vrm/debug_robot.vrm"),
        world::testdata::require("vrm/RiggedFigure.glb"),
    ) else {
        return;
    };
    let (_host, ws_url) = start_host(&["--heartbeat", "1"]);
    let http = ws_url.replace("ws://", "http://").replace("/ws", "/");
    let walker = |name: &str, start: &str, avatar: &std::path::Path| {
        let start = format!("--start={start}");
        let p = Proc::spawn(&[
            "join",
            ws_url.as_str(),
            "--name",
            name,
            "--drive",
            "circle:1.2:1.0",
            start.as_str(),
            "--duration",
            "120",
            "--avatar",
            avatar.to_str().unwrap(),
        ]);
        p.line_with("joined", 20);
        p
    };
    let _robot = walker("Robot", "3.5,3", &robot);
    let _figure = walker("Figure", "-3.5,3", &figure);
    let mut page = Chrome::open(chrome, &http).await;
    let joints = page.eval("JSON.stringify(window.livingspace.joints)").await;
    // How far the page's bones are from the host's joints.
    let off = |id: &Value| {
        format!(
            "(() => {{ const ls = window.livingspace; ls.render(); let off = 0;
              {names}.forEach((n) => {{ const j = ls.joint({id}, n), h = j.host; if (!j.at) return;
                off = Math.max(off, Math.hypot(j.at[0] - h[0], j.at[1] - h[1], j.at[2] - h[2])); }});
              return off; }})()",
            names = joints.as_str().unwrap()
        )
    };
    for (name, shot) in [("Robot", "vrm_robot.png"), ("Figure", "gltf_figure.png")] {
        let id = wearing_glb(&mut page, name).await;
        let c = page.eval(&format!("{BODY_COLOURS}({id})")).await;
        page.screenshot(&screenshot_dir().join(shot)).await;
        let count = |k: &str| c[k].as_f64().unwrap();
        println!("{name}'s pixels {c}");
        assert!(count("n") > 300.0, "{name} covers few pixels: {c}");
        if name == "Robot" {
            assert!(
                count("red") > 0.05 * count("n"),
                "no red: the robot's textures are not drawn: {c}"
            );
        }
        let o = page.eval(&off(&id)).await;
        println!("{name}'s bones are within {o} m of the host's joints");
        assert!(o.as_f64().unwrap() < 0.03, "{name}: {o}");
    }
    let errors = page.console_errors().to_vec();
    assert!(errors.is_empty(), "the console showed errors: {errors:#?}");
}

/// Where the title's ink is on the board's texture (rows with dark pixels
/// in the band the title was drawn in), and the text drawn.
const TITLE_INK: &str = r#"(() => {
  const d = window.livingspace.board('board'), c = d.canvas, g = c.getContext('2d');
  const [y0, y1] = d.titleBand.map(Math.round), px = g.getImageData(0, y0, c.width, y1 - y0).data;
  let top = null, bottom = null, dark = 0;
  for (let y = 0; y < y1 - y0; y++) {
    let row = 0;
    for (let x = 0; x < c.width; x++) { const i = 4 * (y * c.width + x); if (px[i] + px[i + 1] + px[i + 2] < 3 * 100) row++; }
    if (row) { top ??= y + y0; bottom = y + y0; dark += row; }
  }
  return { title: d.title, slide: d.slide, top, bottom, dark, height: c.height, width: c.width };
})()"#;

#[actix_rt::test]
async fn the_slide_is_drawn_on_the_board_legible_at_six_metres() {
    let Some(chrome) = chromium() else { return };
    let _alone = common::cdp::ONE_BROWSER.lock().await;
    let (_host, ws_url) = start_host(&["--heartbeat", "1"]);
    let http = ws_url.replace("ws://", "http://").replace("/ws", "/");
    let mut page = Chrome::open(chrome, &format!("{http}?name=Reader")).await;
    page.wait_for(
        "window.livingspace.joined && window.livingspace.board('board')",
        "the board drawn",
        30,
    )
    .await;
    page.eval("document.getElementById('camera').click()").await;
    // Six metres in front of the board, looking at its middle.
    page.eval(
        "(() => { const ls = window.livingspace, b = ls.room().boards.board, q = b.orientation;
           const n = [2 * (q[0] * q[2] + q[3] * q[1]), 2 * (q[1] * q[2] - q[3] * q[0]), 1 - 2 * (q[0] * q[0] + q[1] * q[1])];
           Object.assign(ls.cam, { target: [b.position[0], b.bottom + b.size[1] / 2, b.position[2]], yaw: Math.atan2(n[0], n[2]), pitch: 0, dist: 6 }); })()",
    )
    .await;
    let check = async |page: &mut Chrome| {
        let ink = page.eval(TITLE_INK).await;
        let want = page
            .eval("(b => b.slides[b.current].title)(window.livingspace.room().boards.board)")
            .await;
        assert_eq!(ink["title"], want, "{ink}");
        // The ink's height on screen at 6 m: its top and bottom rows
        // projected from the board.
        let on_screen = page
            .eval(&format!(
                "(() => {{ const ls = window.livingspace, b = ls.room().boards.board; ls.render();
                   const at = (row) => ls.project(ls.onBoardAt(b, [0.3, 1 - row / {h}]));
                   return at({bottom})[1] - at({top})[1]; }})()",
                h = ink["height"],
                top = ink["top"],
                bottom = ink["bottom"]
            ))
            .await
            .as_f64()
            .unwrap();
        println!("the title {want} drawn {ink}: {on_screen:.1} px tall at 6 m");
        // Some 14 px from ascender to descender is a cap height of about
        // 10 px: the smallest type a screen reads comfortably.
        assert!(
            on_screen >= 14.0,
            "the title is {on_screen:.1} px tall at 6 m"
        );
        // And it is on the board in the rendered view: dark pixels in the
        // title's place on screen.
        let dark = page
            .eval(&format!(
                "(() => {{ const ls = window.livingspace, b = ls.room().boards.board, c = document.getElementById('view'); ls.render();
                   const k = document.createElement('canvas'); k.width = c.width; k.height = c.height;
                   const g = k.getContext('2d'); g.drawImage(c, 0, 0);
                   const p = ls.project(ls.onBoardAt(b, [0.03, 1 - {top} / {h}])), q = ls.project(ls.onBoardAt(b, [0.97, 1 - {bottom} / {h}]));
                   const px = g.getImageData(p[0], p[1], q[0] - p[0], q[1] - p[1]).data;
                   let n = 0; for (let i = 0; i < px.length; i += 4) if (px[i] + px[i + 1] + px[i + 2] < 3 * 110) n++;
                   return n; }})()",
                h = ink["height"],
                top = ink["top"],
                bottom = ink["bottom"]
            ))
            .await;
        assert!(
            dark.as_u64().unwrap() > 150,
            "no title on the rendered board: {dark} dark pixels"
        );
    };
    check(&mut page).await;
    page.screenshot(&screenshot_dir().join("board_at_6m.png"))
        .await;
    // The next slide: the pad clicked (through the Raycaster), the
    // texture redrawn with its title.
    let p = page
        .eval("(() => { const ls = window.livingspace; ls.render(); return ls.project(ls.buttons(ls.room().boards.board).next); })()")
        .await;
    let hit = page
        .eval(&format!("window.livingspace.pick({}, {})", p[0], p[1]))
        .await;
    assert_eq!(hit["sensor"], "board.next", "{hit}");
    page.click(p[0].as_f64().unwrap(), p[1].as_f64().unwrap())
        .await;
    page.wait_for(
        "window.livingspace.board('board').slide === 1",
        "the next slide on the board",
        10,
    )
    .await;
    check(&mut page).await;
    let errors = page.console_errors().to_vec();
    assert!(errors.is_empty(), "the console showed errors: {errors:#?}");
}

/// The median of the page's next 60 frame intervals and drawing times
/// (milliseconds), or of as many as `secs` bring (at least 5), and the
/// last frame's draw calls.
async fn median_frame(page: &mut Chrome, secs: u64) -> (f64, f64, u64) {
    page.eval(
        "(t => { t.interval.length = 0; t.work.length = 0; })(window.livingspace.frameTimes())",
    )
    .await;
    let deadline = std::time::Instant::now() + Duration::from_secs(secs);
    loop {
        let n = page
            .eval("window.livingspace.frameTimes().interval.length")
            .await
            .as_u64()
            .unwrap();
        if n >= 60 || (n >= 5 && std::time::Instant::now() > deadline) {
            break;
        }
        assert!(
            std::time::Instant::now() < deadline + Duration::from_secs(60),
            "the page drew {n} frames in {} s",
            secs + 60
        );
        tokio::time::sleep(Duration::from_millis(500)).await;
    }
    let t = page
        .eval("(t => { const m = xs => { const s = [...xs].sort((a, b) => a - b); return s[s.length >> 1]; }; return [m(t.interval), m(t.work), t.interval.length, t.calls]; })(window.livingspace.frameTimes())")
        .await;
    println!("{} frames", t[2]);
    (
        t[0].as_f64().unwrap(),
        t[1].as_f64().unwrap(),
        t[3].as_u64().unwrap(),
    )
}

#[actix_rt::test]
async fn the_frame_time_with_fifty_walking_members_against_none() {
    let Some(chrome) = chromium() else { return };
    let _alone = common::cdp::ONE_BROWSER.lock().await;
    let (_empty, ws_url) = start_host(&[]);
    let empty = ws_url.replace("ws://", "http://").replace("/ws", "/");
    let demo = Proc::spawn(&[
        "demo",
        "--bots",
        "50",
        "--bind",
        "127.0.0.1:0",
        "--duration",
        "300",
    ]);
    let line = demo.line_with("listening on", 30);
    let busy = line
        .split_whitespace()
        .find(|w| w.starts_with("http://"))
        .expect("the demo names its page")
        .trim_end_matches(')')
        .to_string();
    let mut page = Chrome::open(chrome, &empty).await;
    page.wait_for("window.livingspace.room()", "the empty room", 20)
        .await;
    // Past the first frames (the shaders compiling).
    let _ = median_frame(&mut page, 10).await;
    let (none, none_work, none_calls) = median_frame(&mut page, 30).await;
    page.navigate(&busy).await;
    // The members in the pose frames (a loaded machine's host may not have
    // posed every bot yet: at least 40 of the 51), and every one of their
    // bodies loaded (a debug host converts each bot's avatar on its first
    // request).
    let deadline = std::time::Instant::now() + Duration::from_secs(180);
    let drawn = loop {
        let n = page
            .eval("(ls => [ls.avatars().length, ls.bodies().filter(b => b.loaded === 'glb').length, ls.bodies().filter(b => b.loaded === 'capsules').length])(window.livingspace)")
            .await;
        println!("members in the frames, bodies loaded, failed: {n}");
        let members = n[0].as_u64().unwrap();
        if members >= 40 && n[1].as_u64().unwrap() + n[2].as_u64().unwrap() >= members {
            break members;
        }
        assert!(
            std::time::Instant::now() < deadline,
            "the members not drawn in 180 s: {n}"
        );
        tokio::time::sleep(Duration::from_secs(5)).await;
    };
    let _ = median_frame(&mut page, 10).await;
    let (fifty, fifty_work, fifty_calls) = median_frame(&mut page, 30).await;
    page.screenshot(&screenshot_dir().join("fifty.png")).await;
    let bodies = page
        .eval("window.livingspace.bodies().reduce((o, b) => (o[b.body] = (o[b.body] || 0) + 1, o), {})")
        .await;
    println!(
        "the page's median frame: {none:.1} ms with no members, {fifty:.1} ms with {drawn} walking ({bodies}): {:.2}× \
         (drawing alone {none_work:.1} → {fifty_work:.1} ms; {none_calls} → {fifty_calls} draw calls), headless Chromium on SwiftShader",
        fifty / none
    );
    let errors = page.console_errors().to_vec();
    assert!(errors.is_empty(), "the console showed errors: {errors:#?}");
}

#[actix_rt::test]
async fn without_webgl2_the_page_says_so_and_lists_who_is_there() {
    let Some(chrome) = chromium() else { return };
    let _alone = common::cdp::ONE_BROWSER.lock().await;
    let (_host, ws_url) = start_host(&[]);
    let http = ws_url.replace("ws://", "http://").replace("/ws", "/");
    let _bot = Proc::spawn(&["join", &ws_url, "--name", "Ada", "--duration", "60"]);
    let mut page = Chrome::open_with(chrome, &http, &["--disable-webgl", "--disable-webgl2"]).await;
    let said = page
        .wait_for(
            "(e => !e.hidden && e.textContent)(document.getElementById('noview'))",
            "the page saying it has no 3D view",
            20,
        )
        .await;
    assert!(said.as_str().unwrap().contains("WebGL2"), "{said}");
    page.wait_for(
        "document.getElementById('people').textContent.includes('Ada')",
        "Ada listed",
        20,
    )
    .await;
    let slide = page
        .eval("document.getElementById('slide').textContent")
        .await;
    assert!(
        slide.as_str().unwrap().contains("Walk with W A S D"),
        "the bullets beside the view: {slide}"
    );
}

#[actix_rt::test]
async fn the_page_draws_the_places_and_says_which_one_you_are_in() {
    let Some(chrome) = chromium() else { return };
    let _alone = common::cdp::ONE_BROWSER.lock().await;
    let (_host, ws_url) = start_host(&[]);
    let http = ws_url.replace("ws://", "http://").replace("/ws", "/");
    let mut page = Chrome::open(chrome, &format!("{http}?name=Walker")).await;
    page.wait_for(
        "window.livingspace && window.livingspace.joined",
        "joined",
        30,
    )
    .await;
    // Both places are drawn on the floor (and on the map).
    let drawn = page
        .eval("window.livingspace.room().places.map(p => p.id).join(',')")
        .await;
    assert_eq!(drawn, "at_table,stage");
    // A participant starts 3 m before the board, between the two places.
    let place =
        "window.livingspace.place === PLACE && document.getElementById('place').textContent";
    let none = page
        .wait_for(
            &place.replace("PLACE", "null"),
            "the page saying it is in no place",
            30,
        )
        .await;
    assert_eq!(none, "you are in no place");
    // Walking to the board: onto the stage.
    page.key("KeyW", true).await;
    let said = page
        .wait_for(
            &place.replace("PLACE", "'stage'"),
            "the page saying it is on the stage",
            30,
        )
        .await;
    page.key("KeyW", false).await;
    assert!(
        said.as_str()
            .unwrap()
            .contains("you are in stage (stage, heard by all)"),
        "{said}"
    );
    // Walking backwards, away from the board, off it and to the table.
    page.key("KeyS", true).await;
    page.wait_for(
        &place.replace("PLACE", "null"),
        "the page saying it left the stage",
        30,
    )
    .await;
    let at = page
        .wait_for(
            &place.replace("PLACE", "'at_table'"),
            "the page saying it is at the table",
            30,
        )
        .await;
    page.key("KeyS", false).await;
    assert!(
        at.as_str()
            .unwrap()
            .contains("you are in at_table (table, everyone at -3 dB)"),
        "{at}"
    );
    page.screenshot(&screenshot_dir().join("places.png")).await;
}
