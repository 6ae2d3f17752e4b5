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
#[ignore = "goal (issue 5): a mixer tick within 1.3 x its codec floor at 10-200 members; met on the quiet machine at main b189ba6 (one thread 1.13 / 1.20 / 1.21 / 1.21 x at 10 / 50 / 100 / 200, load average 0.3; was 1.24-1.37 at 23b41be); left ignored because it builds the benches in release and times them: the figure belongs to `cargo bench -p audio --bench mixer -- summary`"]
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
#[ignore = "goal (issue 5): 100 members mixed within one 20 ms tick on one core; met: 12.3 ms on one thread on the quiet machine at main b189ba6 (15.2 ms at 23b41be; 43 ms before the CELT downlink); left ignored because it builds the benches in release and times them: the figure belongs to `cargo bench -p audio --bench mixer -- summary`"]
fn goal_100_members_fit_a_tick_on_one_core() {
    let s = bench("mixer", &["summary"]);
    let (one, _, _) = mixer_row(&s, 100);
    assert!(one <= 20.0, "100 members: {one} ms on one thread\n{s}");
}

#[test]
#[ignore = "goal (issue 5): 200 members mixed within one 20 ms tick on two cores; met: 13.8 ms on two threads on the quiet machine at main b189ba6 (19.6 ms at 23b41be; 48 ms before the CELT downlink); left ignored because it builds the benches in release and times them: the figure belongs to `cargo bench -p audio --bench mixer -- summary`"]
fn goal_200_members_fit_a_tick_on_two_cores() {
    let s = bench("mixer", &["summary"]);
    let (_, two, _) = mixer_row(&s, 200);
    assert!(two <= 20.0, "200 members: {two} ms on two threads\n{s}");
}

#[test]
#[ignore = "goal (issue 5): server-added latency p99 under 25 ms with 100 members; met for talkers timed to the mixer, as `join` times them (quiet machine, main b189ba6: median 13.0 ms, p99 18.3 ms, wait p99 0.2 ms; was 47.8 ms at 23b41be); talkers at free phases (the browser page does not time its frames): p99 51.4 ms; left ignored because it builds the bench in release and times it: the figure belongs to `cargo bench -p audio --bench latency`"]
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
