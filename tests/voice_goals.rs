//! The mixer's speed goals of issue 5, as tests that run the documented
//! measurements (`cargo bench -p audio --bench mixer -- summary` and
//! `cargo bench -p audio --bench latency`) and read what they print. They
//! build the benches in release and take minutes, and most are not met on
//! the shared 2-core machine they were measured on (figures in each
//! reason and in docs/voice.md), so they are ignored; run them on a quiet machine with
//! `cargo test --test voice_goals -- --ignored --test-threads 1`.

use std::process::Command;

/// What `cargo bench -p audio --bench NAME -- ARGS` prints.
fn bench(name: &str, args: &[&str]) -> String {
    let out = Command::new(env!("CARGO"))
        .args(["bench", "-p", "audio", "--bench", name, "--"])
        .args(args)
        .output()
        .expect("cargo runs");
    let text = String::from_utf8_lossy(&out.stdout).into_owned();
    assert!(
        out.status.success(),
        "{text}{}",
        String::from_utf8_lossy(&out.stderr)
    );
    text
}

/// The mixer summary's row for `n` members: (tick on 1 thread, tick on 2
/// threads, codec floor), milliseconds.
fn mixer_row(summary: &str, n: u32) -> (f64, f64, f64) {
    summary
        .lines()
        .find_map(|l| {
            let w: Vec<&str> = l.split_whitespace().collect();
            (w.len() >= 9 && w[0] == n.to_string() && w[2] == "ms").then(|| {
                let ms = |i: usize| w[i].parse::<f64>().expect("a figure");
                (ms(1), ms(3), ms(5))
            })
        })
        .unwrap_or_else(|| panic!("no row for {n} in\n{summary}"))
}

#[test]
#[ignore = "goal (issue 5): a mixer tick within 1.3 x its codec floor at 10-200 members; not met: on a quiet machine at main 23b41be, one thread 1.24 / 1.32 / 1.37 / 1.31 x at 10 / 50 / 100 / 200 (two threads 0.81-0.89 x the one-thread floor); the panner's ~4 ms at 100 members is what is left above the codec calls"]
fn goal_a_mixer_tick_costs_at_most_1_3_times_its_codec_floor() {
    let s = bench("mixer", &["summary"]);
    for n in [10, 50, 100, 200] {
        let (one, _, floor) = mixer_row(&s, n);
        assert!(
            one <= 1.3 * floor,
            "{n}: tick {one} ms, floor {floor} ms\n{s}"
        );
    }
}

#[test]
#[ignore = "goal (issue 5): 100 members mixed within one 20 ms tick on one core; met on a quiet machine at main 23b41be (15.2 ms on one thread; 43 ms before the CELT downlink), left ignored because it builds the benches in release and times them: the figure belongs to `cargo bench -p audio --bench mixer -- summary`"]
fn goal_100_members_fit_a_tick_on_one_core() {
    let s = bench("mixer", &["summary"]);
    let (one, _, _) = mixer_row(&s, 100);
    assert!(one <= 20.0, "100 members: {one} ms on one thread\n{s}");
}

#[test]
#[ignore = "goal (issue 5): 200 members mixed within one 20 ms tick on two cores; met by 0.4 ms on a quiet machine at main 23b41be (19.6 ms on two threads; 48 ms before the CELT downlink), left ignored because it builds the benches in release and times them, and the margin is thin"]
fn goal_200_members_fit_a_tick_on_two_cores() {
    let s = bench("mixer", &["summary"]);
    let (_, two, _) = mixer_row(&s, 200);
    assert!(two <= 20.0, "200 members: {two} ms on two threads\n{s}");
}

#[test]
#[ignore = "goal (issue 5): server-added latency p99 under 25 ms with 100 members; not met: 47.8 ms on a quiet machine at main 23b41be (median 20.2 ms; p99 of its parts: tick work 21.6 ms against a 9.2 ms median, wait for the tick 24.9 ms: one packet in a hundred waits a whole frame)"]
fn goal_server_added_latency_p99_under_25_ms_with_100_members() {
    let s = bench("latency", &["100"]);
    let line = s
        .lines()
        .find(|l| l.starts_with("100 members") && l.contains("timed to the mixer"))
        .unwrap_or_else(|| panic!("no figure in\n{s}"));
    let p99: f64 = line
        .split("p99 ")
        .nth(1)
        .and_then(|t| t.split(" ms").next())
        .and_then(|t| t.parse().ok())
        .unwrap_or_else(|| panic!("no p99 in {line}"));
    assert!(p99 < 25.0, "{line}");
}
