//! The panner's cues against measured data: the MIT KEMAR HRIR set
//! (Gardner & Martin, 1994; "normal" pinna, 44.1 kHz, as packed in the MIT
//! HRTF C library) at elevation 0, azimuths 0–180° in 5° steps.
//!
//! For each azimuth: the set's ITD by cross-correlating its two ears'
//! impulse responses, the panner's the same way from the impulse responses
//! it renders, and the broadband ILD of both (ear energy ratio).
//!
//! Both ears of both are low-passed at 1.5 kHz before the correlation:
//! ITD is a low-frequency cue, and the broadband correlation of the set is
//! not a stable measure of it (it jumps from 742 to 515 µs between 110° and
//! 115°, where the far ear's high-frequency lobe takes over). The table
//! prints the broadband figure too ("raw"); the assertion uses the
//! low-passed one, for the set and the panner alike. The goals
//! (issue 5): ITD within 80 µs everywhere, ILD of the same sign and within
//! 5 dB up to 90°. The table is printed either way; the test fails on any
//! row that misses.
//!
//! MIT numbers azimuth clockwise seen from above, so 90° is the
//! listener's right; so does `audio::spatial`.

use audio::spatial::{Geometry, HeadModel, SpeakerSignal, Voice};

const TAPS: usize = 128;
const KEMAR_RATE: f64 = 44_100.0;
const PANNER_RATE: f64 = 48_000.0;
const LOWPASS_HZ: f64 = 1_500.0;

/// The elevation-0 block of the header: 37 azimuths × (left, right) × 128.
fn kemar_elev0(text: &str) -> Vec<(Vec<f64>, Vec<f64>)> {
    let start = text
        .find("// elev0 ")
        .expect("the header has an elev0 block");
    let end = start
        + text[start..]
            .find("// elev10")
            .expect("an elev10 block follows");
    let numbers: Vec<f64> = text[start..end]
        .lines()
        .map(|l| l.split("//").next().unwrap_or(""))
        .flat_map(|l| {
            l.split(|c: char| !(c.is_ascii_digit() || c == '-'))
                .filter(|t| !t.is_empty() && *t != "-")
                .map(|t| t.parse::<f64>().expect("C short literal"))
                .collect::<Vec<_>>()
        })
        .collect();
    assert_eq!(
        numbers.len(),
        37 * 2 * TAPS,
        "37 azimuths of two 128-tap ears"
    );
    numbers
        .chunks(2 * TAPS)
        .map(|c| (c[..TAPS].to_vec(), c[TAPS..].to_vec()))
        .collect()
}

/// Lag (samples, fractional by parabolic interpolation) at which `late`
/// best matches `early` delayed: positive when `late` lags.
fn xcorr_lag(early: &[f64], late: &[f64], max_lag: i64) -> f64 {
    let corr = |lag: i64| -> f64 {
        (0..late.len() as i64)
            .filter_map(|i| {
                let j = i - lag;
                (j >= 0 && (j as usize) < early.len()).then(|| late[i as usize] * early[j as usize])
            })
            .sum()
    };
    let (best, _) = (-max_lag..=max_lag)
        .map(|l| (l, corr(l)))
        .fold((0, f64::MIN), |a, b| if b.1 > a.1 { b } else { a });
    let (y0, y1, y2) = (corr(best - 1), corr(best), corr(best + 1));
    let denom = y0 - 2.0 * y1 + y2;
    let frac = if denom.abs() > 1e-12 {
        0.5 * (y0 - y2) / denom
    } else {
        0.0
    };
    best as f64 + frac.clamp(-0.5, 0.5)
}

/// A 4th-order Butterworth-like low pass (two cascaded 2-pole sections,
/// bilinear), zero-padded so nothing is cut off the tail.
fn lowpass(x: &[f64], fc: f64, rate: f64) -> Vec<f64> {
    let k = (std::f64::consts::PI * fc / rate).tan();
    let mut y: Vec<f64> = x
        .iter()
        .copied()
        .chain(std::iter::repeat_n(0.0, 64))
        .collect();
    for q in [0.5412, 1.3066] {
        let norm = 1.0 / (1.0 + k / q + k * k);
        let (b0, b1, b2) = (k * k * norm, 2.0 * k * k * norm, k * k * norm);
        let (a1, a2) = (2.0 * (k * k - 1.0) * norm, (1.0 - k / q + k * k) * norm);
        let (mut x1, mut x2, mut y1, mut y2) = (0.0, 0.0, 0.0, 0.0);
        for v in &mut y {
            let x0 = *v;
            let out = b0 * x0 + b1 * x1 + b2 * x2 - a1 * y1 - a2 * y2;
            (x2, x1, y2, y1) = (x1, x0, y1, out);
            *v = out;
        }
    }
    y
}

fn energy(x: &[f64]) -> f64 {
    x.iter().map(|v| v * v).sum()
}

/// The panner's (left, right) impulse responses for a source at `az_deg`.
fn panner_ir(az_deg: f64) -> (Vec<f64>, Vec<f64>) {
    let head = HeadModel::default();
    let g = Geometry {
        azimuth: (az_deg as f32).to_radians(),
        elevation: 0.0,
        distance: 1.0,
    };
    let mut sig = SpeakerSignal::new(960);
    let mut impulse = vec![0.0f32; 960];
    impulse[100] = 1.0;
    sig.push(&impulse);
    let mut out = vec![0.0f32; 1920];
    Voice::new().render(&head, &sig, head.cues(&g, 1.0), &mut out);
    let l = out.iter().step_by(2).map(|&x| f64::from(x)).collect();
    let r = out
        .iter()
        .skip(1)
        .step_by(2)
        .map(|&x| f64::from(x))
        .collect();
    (l, r)
}

#[test]
fn panner_cues_match_the_mit_kemar_set() {
    let Some(path) = world::testdata::require("hrtf/mit_hrtf_normal_44100.h") else {
        return;
    };
    let bytes = std::fs::read(&path).expect("readable HRTF header");
    // The header's copyright line is Latin-1; the numbers are ASCII.
    let text = String::from_utf8_lossy(&bytes);
    let set = kemar_elev0(&text);
    println!("azimuth  raw  ITD KEMAR  ITD panner  diff    ILD KEMAR  ILD panner  diff");
    let mut failures = Vec::new();
    for (i, (l, r)) in set.iter().enumerate() {
        let az = 5.0 * i as f64;
        let raw_k = xcorr_lag(r, l, 40) / KEMAR_RATE * 1e6;
        let itd_k = xcorr_lag(
            &lowpass(r, LOWPASS_HZ, KEMAR_RATE),
            &lowpass(l, LOWPASS_HZ, KEMAR_RATE),
            40,
        ) / KEMAR_RATE
            * 1e6;
        let ild_k = 10.0 * (energy(r) / energy(l)).log10();
        let (pl, pr) = panner_ir(az);
        let itd_p = xcorr_lag(
            &lowpass(&pr, LOWPASS_HZ, PANNER_RATE),
            &lowpass(&pl, LOWPASS_HZ, PANNER_RATE),
            40,
        ) / PANNER_RATE
            * 1e6;
        let ild_p = 10.0 * (energy(&pr) / energy(&pl)).log10();
        let (d_itd, d_ild) = (itd_p - itd_k, ild_p - ild_k);
        println!(
            "{az:5.0}°  {raw_k:5.0} {itd_k:7.0} µs  {itd_p:7.0} µs  {d_itd:+5.0}   {ild_k:6.1} dB  {ild_p:6.1} dB  {d_ild:+5.1}"
        );
        if d_itd.abs() > 80.0 {
            failures.push(format!("{az}°: ITD off by {d_itd:.0} µs"));
        }
        if az <= 90.0 {
            let same_sign = ild_k.abs() < 1.0 || ild_p.signum() == ild_k.signum();
            if !same_sign || d_ild.abs() > 5.0 {
                failures.push(format!("{az}°: ILD {ild_p:.1} dB against {ild_k:.1} dB"));
            }
        }
    }
    assert!(
        failures.is_empty(),
        "cues miss the KEMAR set: {failures:#?}"
    );
}
