//! An Ogg Opus file from `ogg:FILE` against the real readers: Debian's
//! opus-tools (`opusinfo` checks the stream, `opusdec` decodes it). `.ci/run`
//! installs them; elsewhere the test says it skips, unless
//! `LIVINGSPACE_REQUIRE_DATA=1` makes their absence a failure.

use std::process::Command;

use audio::{Sink, SinkSpec, Source, SourceSpec};

fn have(tool: &str) -> bool {
    Command::new(tool).arg("--help").output().is_ok()
}

#[test]
fn opusinfo_accepts_and_opusdec_decodes_our_recording() {
    if !(have("opusinfo") && have("opusdec")) {
        let msg = "opusinfo/opusdec not found (apt-get install opus-tools)";
        assert!(
            std::env::var("LIVINGSPACE_REQUIRE_DATA").as_deref() != Ok("1"),
            "{msg}; LIVINGSPACE_REQUIRE_DATA=1 makes this a failure"
        );
        eprintln!("skipping: {msg}");
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let opus = dir.path().join("mix.opus");
    let mut sink = Sink::open(&SinkSpec::Ogg(opus.clone())).unwrap();
    let mut src = Source::open(&SourceSpec::Sine(440.0)).unwrap();
    let mut mono = vec![0.0; 960];
    for _ in 0..150 {
        src.fill(&mut mono);
        let stereo: Vec<f32> = mono.iter().flat_map(|&x| [x, 0.5 * x]).collect();
        sink.write(&stereo).unwrap();
    }
    sink.finish().unwrap();

    let info = Command::new("opusinfo").arg(&opus).output().unwrap();
    let text =
        String::from_utf8_lossy(&info.stdout).to_string() + &String::from_utf8_lossy(&info.stderr);
    println!("{text}");
    assert!(info.status.success(), "opusinfo failed: {text}");
    assert!(
        !text.to_lowercase().contains("warning"),
        "opusinfo warns: {text}"
    );
    assert!(text.contains("Channels: 2"), "{text}");
    // 150 frames of 20 ms, less the 312-sample pre-skip.
    assert!(text.contains("Playback length: 0m:02.99"), "{text}");

    let wav = dir.path().join("mix.wav");
    let dec = Command::new("opusdec")
        .arg(&opus)
        .arg(&wav)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&dec.stderr);
    assert!(dec.status.success(), "opusdec failed: {err}");
    let bytes = std::fs::read(&wav).unwrap();
    // 3 s of 48 kHz stereo 16-bit, less the pre-skip.
    let samples = (bytes.len() - 44) / 4;
    assert!(
        (140_000..=144_000).contains(&samples),
        "{samples} samples decoded"
    );
    let pcm: Vec<f32> = bytes[44..]
        .chunks_exact(2)
        .map(|s| f32::from(i16::from_le_bytes([s[0], s[1]])) / 32768.0)
        .collect();
    let (l, r): (f32, f32) = pcm[9600..]
        .chunks_exact(2)
        .fold((0.0, 0.0), |(l, r), f| (l + f[0] * f[0], r + f[1] * f[1]));
    let db = 10.0 * (l / r).log10();
    assert!(
        (db - 6.0).abs() < 1.5,
        "left over right {db} dB, recorded 6 dB"
    );
}
