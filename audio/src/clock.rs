//! A talker's send clock, timed to the host's mixer.
//!
//! The host mixes on its own 20 ms clock. A frame that reaches it just
//! after a tick waits nearly a whole frame for the next one: with talkers
//! whose clocks stand anywhere against the mixer's, that wait alone is
//! spread evenly over 0–20 ms, and it is most of the server-added latency
//! (../shared/DESIGN.md, "Processes"; issue 5). The host's pongs say how
//! long until its next tick (`net::HostPong`); from that and the ping's
//! round trip a talker places its own frame clock so that each frame lands
//! a small margin before a tick. The wait then moves, for a live
//! microphone, to the talker's capture buffer (the same total), and for a
//! simulated source it is gone.

use std::time::{Duration, Instant};

/// One voice frame, microseconds: the mixer's tick and every talker's.
pub const FRAME_US: u64 = 20_000;

/// The mixer's clock: when its frame 0 began. The host's mixer ticks on
/// it; its sessions read it to tell talkers when the next tick comes.
#[derive(Debug, Clone, Copy)]
pub struct MixerClock(Instant);

impl MixerClock {
    #[must_use]
    pub fn start() -> Self {
        Self(Instant::now())
    }

    /// When frame 0 began.
    #[must_use]
    pub fn frame_zero(&self) -> Instant {
        self.0
    }

    /// Microseconds from now until the mixer's next tick, under a frame.
    #[must_use]
    pub fn tick_in_us(&self) -> u32 {
        let since = u64::try_from(self.0.elapsed().as_micros()).unwrap_or(0);
        u32::try_from(FRAME_US - since % FRAME_US).unwrap_or(0)
    }
}

/// How long from now until frame `n` of a 20 ms clock started at `t0` is
/// due (zero when it is already).
#[must_use]
pub fn until_frame(t0: Instant, n: u64) -> Duration {
    (t0 + Duration::from_micros(n * FRAME_US)).saturating_duration_since(Instant::now())
}

/// Margin a frame should land before the mixer's tick is due,
/// microseconds: the timers of both ends (about a millisecond each) and
/// scheduling noise. The mixer ticks as soon as every talker's frame is
/// in ([`may_tick_early`]), so the margin costs no latency: the wider it
/// is, the fewer frames miss their tick (a frame that does waits a frame
/// more, and its stream's jitter buffer holds a frame more for a second).
pub const MARGIN_US: u64 = 10_000;

/// How long before its due time a mixer tick may run, microseconds, once
/// every talker's frame for it has come (`audio::hub::Hub::ready`): more
/// than [`MARGIN_US`] and the realignment's slack ([`REALIGN_US`]), so that
/// frames timed to the mixer are mixed the moment they land; less than a
/// frame, so that streams whose jitter buffers always hold their next
/// frame cannot run the mixer ahead of its clock.
pub const EARLY_US: u64 = 15_000;

// Frames timed to the mixer land within the window, and the window is
// under a frame (20 ms).
const _: () = assert!(EARLY_US > MARGIN_US + REALIGN_US && EARLY_US < 20_000);

/// Whether the tick due at `due_us` should run now, at `now_us` (the same
/// clock): every talker's frame is in (`ready`) and the due time is at most
/// [`EARLY_US`] away. Otherwise it runs at its due time, without the
/// frames still missing (their streams conceal or wait a frame).
///
/// A well-made conferencing server mixes as soon as the frames are in: a
/// tick on a fixed clock makes each frame wait for it, a whole frame for
/// one that lands just after a tick.
#[must_use]
pub fn may_tick_early(now_us: u64, due_us: u64, ready: bool) -> bool {
    ready && now_us + EARLY_US >= due_us
}

/// Off by more than this, microseconds, the talker moves its clock; less,
/// and it stays put (a round trip's noise must not shake it).
pub const REALIGN_US: u64 = 2_000;

/// The phase, in `0..frame_us` on the talker's frame clock, at which it
/// should send so that its frames reach the mixer `margin_us` before a
/// tick. `recv_us`: when the pong came, on that clock (microseconds since
/// its frame 0); `rtt_us`: the ping's round trip; `tick_in_us`: what the
/// pong said. The pong left about half a round trip before it came, and a
/// frame takes about as long the other way.
#[must_use]
pub fn send_phase_us(
    recv_us: u64,
    rtt_us: u64,
    tick_in_us: u64,
    margin_us: u64,
    frame_us: u64,
) -> u64 {
    let frame = frame_us.max(1) as i128;
    let at =
        i128::from(recv_us) + i128::from(tick_in_us) - i128::from(rtt_us) - i128::from(margin_us);
    at.rem_euclid(frame) as u64
}

/// How far phase `to` lies from phase `from` the shortest way round a
/// frame, microseconds (positive: later).
#[must_use]
pub fn phase_offset_us(from: u64, to: u64, frame_us: u64) -> i64 {
    let frame = frame_us.max(1) as i64;
    let d = (to as i64 - from as i64).rem_euclid(frame);
    if d > frame / 2 { d - frame } else { d }
}

#[cfg(test)]
mod tests {
    use super::*;

    const FRAME: u64 = 20_000;

    /// A host whose ticks fall at `tick_phase` (µs on the talker's clock)
    /// and a link of one-way delay `one_way`: where the talker's frames
    /// land before the tick when it sends at the phase it was told.
    fn lead_before_tick(tick_phase: u64, one_way: u64, recv: u64) -> i64 {
        // The pong left at recv − one_way; the next tick after that.
        let left = recv - one_way;
        let tick_in = (tick_phase as i64 - left as i64).rem_euclid(FRAME as i64) as u64;
        let send = send_phase_us(recv, 2 * one_way, tick_in, MARGIN_US, FRAME);
        let lands = (send + one_way) % FRAME;
        phase_offset_us(lands, tick_phase, FRAME)
    }

    #[test]
    fn frames_land_the_margin_before_the_tick_whatever_the_phases() {
        for tick_phase in (0..FRAME).step_by(1_700) {
            for one_way in [0u64, 150, 4_000, 19_000, 47_000] {
                for recv in [100_000u64, 123_456, 999_999] {
                    let lead = lead_before_tick(tick_phase, one_way, recv);
                    assert_eq!(
                        lead, MARGIN_US as i64,
                        "tick at {tick_phase}, one way {one_way}, pong at {recv}"
                    );
                }
            }
        }
    }

    #[test]
    fn a_tick_runs_early_only_when_every_frame_is_in_and_it_is_nearly_due() {
        let due = 1_000_000;
        assert!(may_tick_early(due - EARLY_US, due, true));
        assert!(may_tick_early(due - 1, due, true));
        assert!(!may_tick_early(due - EARLY_US - 1, due, true));
        assert!(!may_tick_early(due - 1, due, false));
    }

    #[test]
    fn phase_offsets_go_the_short_way_round() {
        assert_eq!(phase_offset_us(1_000, 3_000, FRAME), 2_000);
        assert_eq!(phase_offset_us(19_000, 1_000, FRAME), 2_000);
        assert_eq!(phase_offset_us(1_000, 19_000, FRAME), -2_000);
        assert_eq!(phase_offset_us(5, 5, FRAME), 0);
    }
}
