//! Voice end to end through the built binary: `join --mic sine:440` talks,
//! `join --speaker ogg:FILE` records the host's mix, and the recording is
//! a standard Ogg Opus file (opusinfo and opusdec, Debian's opus-tools,
//! read it; `.ci/run` installs them).

use std::io::{BufRead, BufReader};
use std::process::{Child, Command, Stdio};
use std::time::Duration;

const BIN: &str = env!("CARGO_BIN_EXE_livingspace");

struct Proc(Child);

impl Drop for Proc {
    fn drop(&mut self) {
        let _ = self.0.kill();
    }
}

fn spawn(args: &[&str]) -> Proc {
    Proc(
        Command::new(BIN)
            .args(args)
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .expect("the binary runs"),
    )
}

fn finish(mut p: Proc, secs: u64) -> (bool, String, String) {
    let deadline = std::time::Instant::now() + Duration::from_secs(secs);
    while p.0.try_wait().unwrap().is_none() {
        assert!(
            std::time::Instant::now() < deadline,
            "no exit within {secs} s"
        );
        std::thread::sleep(Duration::from_millis(50));
    }
    use std::io::Read;
    let (mut out, mut err) = (String::new(), String::new());
    let _ = p.0.stdout.take().unwrap().read_to_string(&mut out);
    let _ = p.0.stderr.take().unwrap().read_to_string(&mut err);
    (p.0.wait().unwrap().success(), out, err)
}

/// A host on a free port with a store of its own (tests run side by
/// side), its WebSocket address, and the store's folder.
fn host() -> (Proc, String, tempfile::TempDir) {
    let data = tempfile::tempdir().unwrap();
    let dir = data.path().to_str().unwrap();
    let mut host = spawn(&["host", "--bind", "127.0.0.1:0", "--data", dir]);
    let out = host.0.stdout.take().unwrap();
    let line = BufReader::new(out)
        .lines()
        .map_while(Result::ok)
        .find(|l| l.contains("listening on"))
        .expect("the host says where it listens");
    let url = line
        .split_whitespace()
        .find(|w| w.starts_with("ws://"))
        .unwrap()
        .to_string();
    (host, url, data)
}

fn have(tool: &str) -> bool {
    Command::new(tool).arg("--help").output().is_ok()
}

#[test]
fn a_recorded_mix_is_an_ogg_opus_file_that_opus_tools_read() {
    let (host, url, _data) = host();
    let dir = tempfile::tempdir().unwrap();
    let opus = dir.path().join("heard.opus");
    let report = dir.path().join("heard.json");
    let talker = spawn(&[
        "join",
        &url,
        "--name",
        "ada",
        "--start",
        "2,0",
        "--mic",
        "sine:440",
        "--duration",
        "4",
    ]);
    let speaker = format!("ogg:{}", opus.display());
    let listener = spawn(&[
        "join",
        &url,
        "--name",
        "bob",
        "--speaker",
        &speaker,
        "--duration",
        "3",
        "--report",
        report.to_str().unwrap(),
    ]);
    let (ok, out, err) = finish(listener, 20);
    assert!(ok, "listener failed: {err}");
    assert!(out.contains("voice: "), "{out}");
    let (ok, _, err) = finish(talker, 20);
    assert!(ok, "talker failed: {err}");
    drop(host);

    let r: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&report).unwrap()).unwrap();
    let v = &r["voice"];
    assert!(v["frames_received"].as_u64().unwrap() > 50, "{v}");
    assert_eq!(v["speaker"], speaker.as_str());
    let heard = v["speakers"].as_array().unwrap();
    assert_eq!(heard.len(), 1, "{v}");
    assert_eq!(heard[0]["name"], "ada");
    assert!(heard[0]["share"].as_f64().unwrap() > 0.99, "{v}");

    if !(have("opusinfo") && have("opusdec")) {
        let msg = "opusinfo/opusdec not found (apt-get install opus-tools)";
        assert!(
            std::env::var("LIVINGSPACE_REQUIRE_DATA").as_deref() != Ok("1"),
            "{msg}; LIVINGSPACE_REQUIRE_DATA=1 makes this a failure"
        );
        eprintln!("skipping the opus-tools half: {msg}");
        return;
    }
    let info = Command::new("opusinfo").arg(&opus).output().unwrap();
    let text =
        String::from_utf8_lossy(&info.stdout).to_string() + &String::from_utf8_lossy(&info.stderr);
    assert!(info.status.success(), "opusinfo: {text}");
    assert!(
        !text.to_lowercase().contains("warning"),
        "opusinfo warns: {text}"
    );
    assert!(text.contains("Channels: 2"), "{text}");
    let wav = dir.path().join("heard.wav");
    let dec = Command::new("opusdec")
        .arg(&opus)
        .arg(&wav)
        .output()
        .unwrap();
    assert!(
        dec.status.success(),
        "opusdec: {}",
        String::from_utf8_lossy(&dec.stderr)
    );
    let bytes = std::fs::read(&wav).unwrap();
    let pcm: Vec<f32> = bytes[44..]
        .chunks_exact(2)
        .map(|s| f32::from(i16::from_le_bytes([s[0], s[1]])) / 32768.0)
        .collect();
    let (l, r) = pcm.chunks_exact(2).fold((0.0f32, 0.0f32), |(l, r), f| {
        (l + f[0] * f[0], r + f[1] * f[1])
    });
    assert!(pcm.len() > 2 * 48_000, "{} samples decoded", pcm.len());
    // ada stands 2 m to bob's left (+X): the recording says so.
    assert!(l > 2.0 * r, "left {l} right {r}");
}

#[test]
fn without_devices_join_names_the_simulated_choices() {
    let p = spawn(&[
        "join",
        "ws://127.0.0.1:1/ws",
        "--name",
        "x",
        "--mic",
        "default",
    ]);
    let (ok, _, err) = finish(p, 10);
    assert!(!ok);
    assert!(
        err.contains("--mic sine:440") && err.contains("--speaker ogg:FILE"),
        "{err}"
    );
    let p = spawn(&[
        "join",
        "ws://127.0.0.1:1/ws",
        "--name",
        "x",
        "--mic",
        "sine:loud",
    ]);
    let (ok, _, err) = finish(p, 10);
    assert!(!ok);
    assert!(err.contains("'sine:loud' is not a voice source"), "{err}");
    let p = spawn(&[
        "join",
        "ws://127.0.0.1:1/ws",
        "--name",
        "x",
        "--mic",
        "wav:/nonexistent/voice.wav",
    ]);
    let (ok, _, err) = finish(p, 10);
    assert!(!ok);
    assert!(err.contains("/nonexistent/voice.wav"), "{err}");
}

/// With feature `device` the microphone and speakers are the defaults; on
/// a machine without a sound card (this one, CI's) a join that names none
/// goes ahead with voice off and says why, naming the simulated choices.
#[cfg(feature = "device")]
#[test]
fn with_devices_a_machine_without_a_sound_card_joins_with_voice_off() {
    if audio::device::Mic::open_default().is_ok() {
        println!("skipped: this machine has a microphone, so the no-device path cannot be shown");
        return;
    }
    let (_host, url, _data) = host();
    let p = spawn(&["join", &url, "--name", "quiet", "--duration", "1"]);
    let (ok, out, err) = finish(p, 20);
    assert!(ok, "{out}\n{err}");
    assert!(
        out.contains("no audio device") && out.contains("the microphone is off"),
        "{out}"
    );
    assert!(
        out.contains("--mic sine:440") && out.contains("--speaker ogg:FILE"),
        "{out}"
    );
}
