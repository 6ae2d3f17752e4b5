//! What a listener heard, measured: a tone's power in one channel of
//! interleaved stereo (Goertzel), and its balance between the ears, for
//! the voice tests (in one host, and across a cluster's hosts).

use std::sync::{Arc, Mutex};
use std::time::Duration;

use actors::JoinOptions;
use audio::{SinkSpec, SourceSpec};

/// Where a `SinkSpec::Memory` speaker writes what it plays.
pub type Tap = Arc<Mutex<Vec<f32>>>;

/// These options, talking a sine tone of `hz`.
pub fn talking(mut o: JoinOptions, hz: f32) -> JoinOptions {
    o.mic = Some(SourceSpec::Sine(hz));
    o
}

/// These options, playing into a tap.
pub fn listening(mut o: JoinOptions) -> (JoinOptions, Tap) {
    let tap = Tap::default();
    o.speaker = Some(SinkSpec::Memory(tap.clone()));
    (o, tap)
}

/// Power of `hz` in one channel of interleaved stereo (Goertzel).
pub fn power(stereo: &[f32], ch: usize, hz: f64) -> f64 {
    let w = std::f64::consts::TAU * hz / 48_000.0;
    let coeff = 2.0 * w.cos();
    let (mut s1, mut s2) = (0.0f64, 0.0f64);
    let mut n = 0.0f64;
    for x in stereo.iter().skip(ch).step_by(2) {
        let s0 = f64::from(*x) + coeff * s1 - s2;
        s2 = s1;
        s1 = s0;
        n += 1.0;
    }
    (s1 * s1 + s2 * s2 - coeff * s1 * s2) / (n * n).max(1.0)
}

/// Left over right, dB, for `hz`.
pub fn balance_db(stereo: &[f32], hz: f64) -> f64 {
    10.0 * (power(stereo, 0, hz) / power(stereo, 1, hz).max(1e-30)).log10()
}

/// The next `seconds` of audio `tap` records (48 kHz stereo), however
/// long the listener takes to play them: a listener starved of the CPU
/// plays late and skips, and a wall-clock window would hold less. Panics
/// if they take more than `patience`.
pub async fn record_audio(tap: &Tap, seconds: f64, patience: Duration) -> Vec<f32> {
    let want = (seconds * 48_000.0 * 2.0) as usize;
    tap.lock().unwrap().clear();
    let deadline = tokio::time::Instant::now() + patience;
    while tap.lock().unwrap().len() < want {
        assert!(
            tokio::time::Instant::now() < deadline,
            "{} of {want} samples in {patience:?}",
            tap.lock().unwrap().len()
        );
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    let mut heard = std::mem::take(&mut *tap.lock().unwrap());
    heard.truncate(want);
    heard
}

/// What `tap` records over the next `d`.
pub async fn record(tap: &Tap, d: Duration) -> Vec<f32> {
    tap.lock().unwrap().clear();
    tokio::time::sleep(d).await;
    std::mem::take(&mut *tap.lock().unwrap())
}
