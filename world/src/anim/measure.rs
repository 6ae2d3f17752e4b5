//! Measurements of a rendered motion, from the poses alone (what a viewer
//! would see), not from the motion's own bookkeeping: foot slide, feet
//! below the floor, steps and cadence.

use glam::{Vec2, Vec3};
use serde::Serialize;

use super::gait::{self, Step};
use super::pose::{Rig, World};
use crate::body::Side;

/// A sole point counts as on the floor within this height, m.
pub const CONTACT_HEIGHT: f32 = 0.005;
/// …and as planted below this horizontal speed, m/s.
pub const CONTACT_SPEED: f32 = 0.25;

/// What `livingspace animate --json` prints.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct Measurements {
    /// Largest horizontal travel of a planted sole point over one stance.
    pub foot_slide_mm_max: f32,
    /// Deepest a sole point went below the floor (0 if never).
    pub foot_below_floor_mm_max: f32,
    /// Mean over the steady steps (the clip's second half); none if no steps.
    pub step_length_m: Option<f32>,
    pub cadence_steps_per_min: Option<f32>,
    /// Mean body speed over those steps, m/s.
    pub speed_m_s: Option<f32>,
    pub steps: usize,
    /// Point: the beam's distance from the target; press: the palm's.
    pub target_error_m: Option<f32>,
    /// Sit: how far the seat bones (a tenth of a leg under the posed hip
    /// joints) are from the centre of the seat's top, m.
    pub pelvis_seat_error_m: Option<f32>,
    /// Why a motion was refused or fell short, if it did.
    pub notes: Vec<String>,
}

/// Foot slide, floor penetration and steps of a sequence of world poses
/// `dt` seconds apart.
#[must_use]
pub fn feet(rig: &Rig, frames: &[World], dt: f32) -> Measurements {
    let mut m = Measurements::default();
    if frames.is_empty() {
        return m;
    }
    let mut mids: [Vec<Vec3>; 2] = [Vec::new(), Vec::new()];
    for (si, side) in [Side::Left, Side::Right].into_iter().enumerate() {
        let soles: Vec<[Vec3; 2]> = frames.iter().map(|w| rig.sole_points(w, side)).collect();
        for k in 0..2 {
            let pts: Vec<Vec3> = soles.iter().map(|s| s[k]).collect();
            for p in &pts {
                m.foot_below_floor_mm_max = m.foot_below_floor_mm_max.max(-p.y * 1000.0);
            }
            m.foot_slide_mm_max = m.foot_slide_mm_max.max(slide_mm(&pts, dt));
        }
        mids[si] = soles.iter().map(|s| (s[0] + s[1]) * 0.5).collect();
    }
    let body: Vec<Vec3> = frames
        .iter()
        .map(|w| w.pos(crate::body::Part::Pelvis))
        .collect();
    let all = gait::steps([&mids[0], &mids[1]], &body, dt);
    m.steps = all.len();
    let half = frames.len() as f32 * dt / 2.0;
    let steady: Vec<&Step> = all.iter().filter(|s| s.t - s.duration >= half).collect();
    if !steady.is_empty() {
        let n = steady.len() as f32;
        let len = steady.iter().map(|s| s.length).sum::<f32>() / n;
        let dur = steady.iter().map(|s| s.duration).sum::<f32>() / n;
        m.step_length_m = Some(len);
        m.cadence_steps_per_min = Some(60.0 / dur);
        m.speed_m_s = Some(len / dur);
    }
    m
}

/// Largest horizontal travel (mm) of a point over any of its contacts (on
/// the floor and slow), measured from where each contact began.
#[must_use]
pub fn slide_mm(pts: &[Vec3], dt: f32) -> f32 {
    let mut worst = 0.0f32;
    let mut start: Option<Vec3> = None;
    for i in 0..pts.len() {
        let p = pts[i];
        let q = pts[(i + 1).min(pts.len() - 1)];
        let o = pts[i.saturating_sub(1)];
        let frames = ((i + 1).min(pts.len() - 1) - i.saturating_sub(1)).max(1) as f32;
        let v = Vec2::new(q.x - o.x, q.z - o.z).length() / (frames * dt);
        let contact = p.y < CONTACT_HEIGHT && v < CONTACT_SPEED;
        match (contact, start) {
            (true, None) => start = Some(p),
            (true, Some(s)) => {
                worst = worst.max(Vec2::new(p.x - s.x, p.z - s.z).length() * 1000.0);
            }
            (false, _) => start = None,
        }
    }
    worst
}
