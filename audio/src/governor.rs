//! How hard the downlink's encoder works, set by how busy the mixer is.
//!
//! The mixes' encodes (one stereo CELT frame per listener who hears
//! anyone) are most of a tick's work (docs/voice.md). On a host whose
//! cores are shared (with the relay, with other processes), a tick that
//! no longer fits its frame is worse for everyone than a cheaper encode:
//! an overrun is a late or skipped frame in every listener's ear. So the
//! host steps the encoder's complexity down while its ticks take most of
//! a frame, and back up once they have room again, as a video call steps
//! its resolution when the CPU is overused. The levels: 5 (the downlink's
//! setting, with CELT's pitch pre-filter), 1 and 0, about 0.7 and 0.6 of
//! its cost (`cargo bench -p audio --bench mixer -- summary`).

/// The complexities stepped through, dearest first.
pub const LEVELS: [u8; 3] = [5, 1, 0];

/// Ticks judged at a time: a second of 20 ms frames.
const WINDOW: usize = 50;
/// A window whose 90th percentile of tick work is above this share of a
/// frame steps down.
const BUSY: f64 = 0.7;
/// Below this share, for `CALM_WINDOWS` windows in a row, steps up (a step
/// up costs at most 1.4 times the encodes: from 40% a tick stays well
/// under `BUSY`).
const CALM: f64 = 0.4;
const CALM_WINDOWS: u32 = 5;

/// Picks the downlink encoder's complexity from the mixer's tick times.
#[derive(Debug, Clone)]
pub struct Governor {
    frame_us: u64,
    level: usize,
    window: Vec<u64>,
    calm: u32,
    steps: u64,
}

impl Governor {
    /// A governor for ticks of `frame_us`, starting at the dearest level.
    #[must_use]
    pub fn new(frame_us: u64) -> Self {
        Self {
            frame_us: frame_us.max(1),
            level: 0,
            window: Vec::with_capacity(WINDOW),
            calm: 0,
            steps: 0,
        }
    }

    /// The complexity to encode at now.
    #[must_use]
    pub fn complexity(&self) -> u8 {
        LEVELS[self.level]
    }

    /// How many times it has stepped, down or up.
    #[must_use]
    pub fn steps(&self) -> u64 {
        self.steps
    }

    /// Takes one tick's work (its wall time, microseconds); returns the
    /// new complexity when it changes.
    pub fn observe(&mut self, work_us: u64) -> Option<u8> {
        self.window.push(work_us);
        if self.window.len() < WINDOW {
            return None;
        }
        self.window.sort_unstable();
        let p90 = self.window[WINDOW * 9 / 10] as f64 / self.frame_us as f64;
        self.window.clear();
        if p90 > BUSY {
            self.calm = 0;
            if self.level + 1 < LEVELS.len() {
                self.level += 1;
                self.steps += 1;
                return Some(self.complexity());
            }
        } else if p90 < CALM {
            self.calm += 1;
            if self.calm >= CALM_WINDOWS && self.level > 0 {
                self.calm = 0;
                self.level -= 1;
                self.steps += 1;
                return Some(self.complexity());
            }
        } else {
            self.calm = 0;
        }
        None
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const FRAME: u64 = 20_000;

    fn windows(g: &mut Governor, n: usize, work_us: u64) -> Vec<u8> {
        (0..n * WINDOW).filter_map(|_| g.observe(work_us)).collect()
    }

    #[test]
    fn busy_ticks_step_down_and_calm_ones_step_back_up_slowly() {
        let mut g = Governor::new(FRAME);
        assert_eq!(g.complexity(), 5);
        // Ticks taking 16 ms of 20: a step down per second, to the floor.
        assert_eq!(windows(&mut g, 3, 16_000), [1, 0]);
        assert_eq!(g.complexity(), 0);
        // In between: it stays.
        assert!(windows(&mut g, 10, 10_000).is_empty());
        // Calm (6 ms): up one level after five calm seconds, then another.
        assert!(windows(&mut g, 4, 6_000).is_empty());
        assert_eq!(windows(&mut g, 1, 6_000), [1]);
        assert_eq!(windows(&mut g, 5, 6_000), [5]);
        assert_eq!(g.steps(), 4);
    }

    #[test]
    fn a_few_slow_ticks_in_a_second_do_not_step() {
        let mut g = Governor::new(FRAME);
        // Four of fifty ticks at 19 ms: under the 90th percentile.
        let stepped: Vec<u8> = (0..WINDOW)
            .filter_map(|i| g.observe(if i % 13 == 0 { 19_000 } else { 9_000 }))
            .collect();
        assert!(stepped.is_empty());
        assert_eq!(g.complexity(), 5);
    }
}
