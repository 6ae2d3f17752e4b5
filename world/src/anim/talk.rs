//! Talking made visible: the head bobs with a talker's loudness (a body
//! has no jaw joint of its own, `crate::body::Part`), so that every viewer
//! sees who speaks, those without sound too. The host feeds the mixer's
//! levels in; [`Talk::advance`] gives the head's extra pitch each frame.
//! Uses nothing else of the crate.

use std::f32::consts::TAU;

/// The head's largest bob, radians (about 5°).
pub const TALK_PITCH: f32 = 0.09;
/// The bob's rate, Hz: about a syllable's.
pub const TALK_HZ: f32 = 4.0;
/// How fast the bob follows the level: rising, falling (time constants, s).
const ATTACK_S: f32 = 0.06;
const RELEASE_S: f32 = 0.2;
/// A level under this is silence (and the bob has ended).
const REST: f32 = 1e-3;

/// A body's talking: its level now and the bob's phase.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Talk {
    target: f32,
    level: f32,
    t: f32,
}

impl Talk {
    /// The talker's loudness now, 0 (silent) to 1 (full scale).
    pub fn hear(&mut self, level: f32) {
        self.target = if level.is_finite() {
            level.clamp(0.0, 1.0)
        } else {
            0.0
        };
    }

    /// Whether the head still moves (talking, or coming to rest).
    #[must_use]
    pub fn moving(&self) -> bool {
        self.target > REST || self.level > REST
    }

    /// Moves on by `dt` seconds; the head's extra pitch (down), radians:
    /// 0 at rest, bobbing up to [`TALK_PITCH`] by the level while talking.
    pub fn advance(&mut self, dt: f32) -> f32 {
        let tau = if self.target > self.level {
            ATTACK_S
        } else {
            RELEASE_S
        };
        self.level += (self.target - self.level) * (1.0 - (-dt / tau).exp());
        if !self.moving() {
            *self = Self::default();
            return 0.0;
        }
        self.t = (self.t + dt) % (1.0 / TALK_HZ);
        self.level * TALK_PITCH * 0.5 * (1.0 - (TAU * TALK_HZ * self.t).cos())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_head_bobs_with_the_level_and_rests_in_silence() {
        let mut t = Talk::default();
        assert_eq!(t.advance(0.05), 0.0);
        t.hear(1.0);
        let talking: Vec<f32> = (0..60).map(|_| t.advance(1.0 / 60.0)).collect();
        let (lo, hi) = talking[20..]
            .iter()
            .fold((f32::MAX, f32::MIN), |(a, b), &x| (a.min(x), b.max(x)));
        assert!(
            hi > 0.8 * TALK_PITCH && lo < 0.1 * TALK_PITCH,
            "{lo} to {hi}"
        );
        // Quieter, smaller.
        t.hear(0.3);
        let soft = (0..60)
            .map(|_| t.advance(1.0 / 60.0))
            .skip(30)
            .fold(0.0f32, f32::max);
        assert!(soft < 0.4 * TALK_PITCH && soft > 0.2 * TALK_PITCH, "{soft}");
        t.hear(0.0);
        for _ in 0..120 {
            t.advance(1.0 / 60.0);
        }
        assert!(!t.moving());
        assert_eq!(t.advance(1.0 / 60.0), 0.0);
    }

    #[test]
    fn a_talking_characters_head_moves_and_rests_in_silence() {
        use crate::body::Part;
        let mut ch = crate::anim::Character::new(crate::anim::reference_body(1.75)).unwrap();
        let head = |ch: &mut crate::anim::Character| {
            ch.advance(1.0 / 30.0);
            ch.world().rot(Part::Head)
        };
        let rest = head(&mut ch);
        assert!(!ch.busy());
        ch.talk(0.8);
        assert!(ch.busy(), "a talker must be animated");
        let angles: Vec<f32> = (0..30).map(|_| head(&mut ch).angle_between(rest)).collect();
        let most = angles.iter().copied().fold(0.0, f32::max);
        let least = angles[10..].iter().copied().fold(f32::MAX, f32::min);
        assert!(most > 0.05, "the head moved {most} rad while talking");
        assert!(most - least > 0.04, "it bobs: {least} to {most} rad");
        ch.talk(0.0);
        for _ in 0..60 {
            head(&mut ch);
        }
        let still = head(&mut ch).angle_between(rest);
        assert!(still < 1e-3, "the head rests {still} rad off in silence");
        assert!(!ch.busy());
    }
}
