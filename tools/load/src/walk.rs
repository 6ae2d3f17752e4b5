//! The load's walkers: varied paths made of `world::drive` segments (walk
//! straight, walk a curve, stop), each lasting a random time, so that every
//! walker's pilot sends on input changes as a person's would — about
//! `rate_hz` updates a second — and keeps to its square of the floor.

use glam::Vec3;
use world::{Driver, Viewpoint};

/// A small seeded generator (splitmix64): the same seed, the same walks.
#[derive(Debug, Clone)]
pub struct Rng(u64);

impl Rng {
    #[must_use]
    pub fn new(seed: u64) -> Self {
        Self(seed)
    }

    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^ (z >> 31)
    }

    /// Uniform in `[0, 1)`.
    pub fn unit(&mut self) -> f32 {
        (self.next_u64() >> 40) as f32 / (1u64 << 24) as f32
    }

    /// Uniform in `[lo, hi)`.
    pub fn range(&mut self, lo: f32, hi: f32) -> f32 {
        lo + (hi - lo) * self.unit()
    }

    /// Exponentially distributed with this mean.
    pub fn exp(&mut self, mean: f32) -> f32 {
        -mean * (1.0 - self.unit()).max(1e-6).ln()
    }
}

/// One walker's path.
#[derive(Debug, Clone)]
pub struct Wanderer {
    rng: Rng,
    centre: Vec3,
    half_m: f32,
    mean_segment_s: f32,
    driver: Driver,
    /// Where the segment began, and when (seconds of the walker's clock).
    start: Viewpoint,
    t_start: f32,
    t_next: f32,
}

impl Wanderer {
    /// A walker somewhere in the square of half-side `half_m` about
    /// `centre`, changing what it does `rate_hz` times a second on average.
    #[must_use]
    pub fn new(seed: u64, centre: Vec3, half_m: f32, rate_hz: f32) -> Self {
        let mut rng = Rng::new(seed);
        let pos = centre + Vec3::new(rng.range(-half_m, half_m), 0.0, rng.range(-half_m, half_m));
        let start = Viewpoint::new(pos, rng.range(-std::f32::consts::PI, std::f32::consts::PI));
        let mut w = Self {
            rng,
            centre,
            half_m,
            mean_segment_s: 1.0 / rate_hz.max(0.01),
            driver: Driver::Still,
            start,
            t_start: 0.0,
            t_next: 0.0,
        };
        w.begin(0.0, start);
        w
    }

    /// A walker that stays where it is put (the slideboard's presenters).
    #[must_use]
    pub fn standing(at: Viewpoint) -> Self {
        Self {
            rng: Rng::new(0),
            centre: at.pos_world,
            half_m: 0.0,
            mean_segment_s: f32::INFINITY,
            driver: Driver::Still,
            start: at,
            t_start: 0.0,
            t_next: f32::INFINITY,
        }
    }

    fn begin(&mut self, t: f32, at: Viewpoint) {
        let away = at.pos_world - self.centre;
        let outside = away.x.abs() > self.half_m || away.z.abs() > self.half_m;
        let walking = !matches!(self.driver, Driver::Still);
        let speed = self.rng.range(0.6, 1.6);
        self.driver = if outside {
            // Curve back towards the middle.
            let left = at.left().dot(-away) > 0.0;
            Driver::Circle {
                radius: if left { 2.0 } else { -2.0 },
                speed,
            }
        } else {
            let roll = self.rng.unit();
            if walking && roll < 0.15 {
                Driver::Still
            } else if roll < 0.5 {
                Driver::Line { speed }
            } else {
                let r = self.rng.range(1.5, 8.0);
                Driver::Circle {
                    radius: if self.rng.unit() < 0.5 { r } else { -r },
                    speed,
                }
            }
        };
        self.start = at;
        self.t_start = t;
        // A segment lasts at least a tenth of its mean: no flurries.
        self.t_next = t + self.mean_segment_s * 0.1 + self.rng.exp(self.mean_segment_s * 0.9);
    }

    /// When the next segment begins, seconds.
    #[must_use]
    pub fn next_change_s(&self) -> f32 {
        self.t_next
    }

    /// Where the walker is at `t` (not before the current segment's start),
    /// and its velocity (world) and turn rate there.
    #[must_use]
    pub fn at(&self, t: f32) -> (Viewpoint, Vec3, f32) {
        let dt = (t - self.t_start).max(0.0);
        let vp = self.driver.viewpoint_at(self.start, dt);
        let (v, w) = self
            .driver
            .rates_at(self.start, dt)
            .unwrap_or((Vec3::ZERO, 0.0));
        (vp, v, w)
    }

    /// Moves on to the segments due by `t`; answers how many began (the
    /// course changes since the last call).
    pub fn advance(&mut self, t: f32) -> u64 {
        let mut began = 0;
        while t >= self.t_next {
            let at = self
                .driver
                .viewpoint_at(self.start, self.t_next - self.t_start);
            self.begin(self.t_next, at);
            began += 1;
        }
        began
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn walkers_change_course_at_the_rate_asked_and_stay_near_their_square() {
        let mut w = Wanderer::new(7, Vec3::new(10.0, 0.0, -5.0), 20.0, 3.0);
        let mut changes = 0;
        let mut t = 0.0;
        let mut last = (w.at(0.0).0, 0.0);
        while t < 600.0 {
            t = w.next_change_s();
            assert_eq!(w.advance(t), 1);
            changes += 1;
            let (vp, v, _) = w.at(t);
            // Continuous: no jumps at a change.
            let (prev, t_prev) = last;
            assert!(
                vp.pos_world.distance(prev.pos_world) <= 1.6 * (t - t_prev) + 1e-3,
                "jumped at {t}"
            );
            assert!(v.length() <= 1.6);
            let d = vp.pos_world - Vec3::new(10.0, 0.0, -5.0);
            assert!(d.x.abs() < 30.0 && d.z.abs() < 30.0, "wandered off to {d}");
            last = (vp, t);
        }
        let rate = changes as f32 / 600.0;
        assert!((2.6..3.4).contains(&rate), "{rate} changes a second");
    }

    #[test]
    fn the_same_seed_walks_the_same_path() {
        let a = Wanderer::new(3, Vec3::ZERO, 10.0, 1.0);
        let b = Wanderer::new(3, Vec3::ZERO, 10.0, 1.0);
        let c = Wanderer::new(4, Vec3::ZERO, 10.0, 1.0);
        assert_eq!(a.at(0.5).0, b.at(0.5).0);
        assert_ne!(a.at(0.5).0, c.at(0.5).0);
        let s = Wanderer::standing(Viewpoint::new(Vec3::ONE, 1.0));
        assert_eq!(s.at(100.0).0, Viewpoint::new(Vec3::ONE, 1.0));
        assert!(s.next_change_s().is_infinite());
    }
}
