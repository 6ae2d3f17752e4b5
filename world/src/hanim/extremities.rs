//! Hand tips and the balls of the feet, by the skeleton's shape as well as
//! by names: a named fingertip or toe joint that is not where a hand or a
//! foot can be is replaced by one that is, or estimated, and a warning
//! says which.
//!
//! A hand tip is a joint or site under that side's wrist, on that side of
//! the body, farther from the elbow than the wrist, at a plausible hand's
//! length from the wrist. The ball of a foot is a joint (or site) under
//! that side's ankle, ahead of it, no higher than it and not below the floor,
//! at a plausible distance. Works on positions already in the avatar frame
//! (facing +Z, +X to the left, soles on y = 0); touches nothing else.

use std::collections::BTreeMap;

use glam::Vec3;

use super::skeleton::{RawJoint, RawSite};
use crate::body::Part;

// Anthropometric ratios to standing height H (Winter, "Biomechanics and
// Motor Control of Human Movement", after Drillis and Contini): hand
// (wrist to fingertip) 0.108 H; the ball of the foot some 0.065 H ahead
// of the ankle.
const HAND_RATIO: f32 = 0.108;
const BALL_RATIO: f32 = 0.065;
/// A hand tip from a third to half again the usual hand's length.
const HAND_RANGE: (f32, f32) = (0.35, 1.6);
/// The ball of the foot at least this share of the usual distance ahead
/// of the ankle, and within this many times it.
const BALL_AHEAD: f32 = 0.25;
const BALL_FAR: f32 = 2.5;
/// How far below the floor a toe may be, metres.
const BELOW_FLOOR: f32 = 0.03;

/// The skeleton as the reducer holds it, positions in the avatar frame.
pub(super) struct Skeleton<'a> {
    pub joints: &'a [RawJoint],
    pub jpos: &'a [Vec3],
    /// The name each joint is shown by.
    pub names: &'a [String],
    pub sites: &'a [RawSite],
    pub spos: &'a [Vec3],
    pub site_roles: &'a [String],
}

/// A joint or site that could serve a part.
#[derive(Clone, Copy, PartialEq)]
enum Point {
    Joint(usize),
    Site(usize),
}

/// What serves each part: the name and position, and the joint (if one).
pub(super) struct Served<'a> {
    pub served: &'a mut BTreeMap<Part, (String, Vec3)>,
    pub joint: &'a mut BTreeMap<Part, usize>,
}

fn fmt_v(v: Vec3) -> String {
    format!("({:.3}, {:.3}, {:.3})", v.x, v.y, v.z)
}

impl Skeleton<'_> {
    fn pos(&self, p: Point) -> Vec3 {
        match p {
            Point::Joint(i) => self.jpos[i],
            Point::Site(i) => self.spos[i],
        }
    }

    fn name(&self, p: Point) -> String {
        match p {
            Point::Joint(i) => self.names[i].clone(),
            Point::Site(i) => self.sites[i].name.clone(),
        }
    }

    /// Whether joint `j` is `anc` or below it.
    fn at_or_below(&self, mut j: usize, anc: usize) -> bool {
        loop {
            if j == anc {
                return true;
            }
            match self.joints[j].parent {
                Some(k) => j = k,
                None => return false,
            }
        }
    }

    /// Whether the point hangs below joint `anc` (a joint strictly below
    /// it, a site on its segment or below).
    fn under(&self, p: Point, anc: usize) -> bool {
        match p {
            Point::Joint(j) => j != anc && self.at_or_below(j, anc),
            Point::Site(s) => self.sites[s]
                .joint
                .is_some_and(|j| self.at_or_below(j, anc)),
        }
    }

    /// Every joint and site below joint `anc`.
    fn below(&self, anc: usize) -> Vec<Point> {
        (0..self.joints.len())
            .map(Point::Joint)
            .chain((0..self.sites.len()).map(Point::Site))
            .filter(|p| self.under(*p, anc))
            .collect()
    }

    /// The served part's point, found again from its position and name.
    fn point_of(&self, s: &Served, part: Part) -> Option<Point> {
        if let Some(j) = s.joint.get(&part) {
            return Some(Point::Joint(*j));
        }
        let (name, pos) = s.served.get(&part)?;
        (0..self.sites.len())
            .find(|i| self.sites[*i].name == *name && self.spos[*i] == *pos)
            .map(Point::Site)
    }
}

/// Why a point cannot be the hand tip, or `None` when it can.
fn hand_fault(
    sk: &Skeleton,
    p: Point,
    left: bool,
    e: Vec3,
    w: Vec3,
    wj: Option<usize>,
    hand: f32,
) -> Option<String> {
    let v = sk.pos(p);
    if let Some(wj) = wj
        && !sk.under(p, wj)
    {
        return Some(format!("not under the wrist {}", sk.names[wj]));
    }
    if (v.x > 0.0) != left {
        return Some("on the other side of the body".into());
    }
    if (v - e).length() <= (w - e).length() {
        return Some("no farther from the elbow than the wrist".into());
    }
    let len = (v - w).length();
    if len < HAND_RANGE.0 * hand || len > HAND_RANGE.1 * hand {
        return Some(format!(
            "{len:.3} m from the wrist, where a hand is {:.2}–{:.2} m",
            HAND_RANGE.0 * hand,
            HAND_RANGE.1 * hand
        ));
    }
    None
}

/// Why a point cannot be the ball of the foot, or `None` when it can.
fn foot_fault(sk: &Skeleton, p: Point, a: Vec3, aj: Option<usize>, ball: f32) -> Option<String> {
    let v = sk.pos(p);
    if let Some(aj) = aj
        && !sk.under(p, aj)
    {
        return Some(format!("not under the ankle {}", sk.names[aj]));
    }
    let ahead = v.z - a.z;
    if ahead < BALL_AHEAD * ball {
        return Some(format!(
            "{ahead:.3} m ahead of the ankle, not in front of it"
        ));
    }
    if v.y > a.y + 0.01 || v.y < -BELOW_FLOOR {
        return Some(format!(
            "at y = {:.3} m, not between the floor and the ankle (y = {:.3} m)",
            v.y, a.y
        ));
    }
    if (v - a).length() > BALL_FAR * ball {
        return Some(format!("{:.3} m from the ankle", (v - a).length()));
    }
    None
}

/// What [`settle`] decided: every part's rest position, how each
/// estimate was made, and what it has to say.
pub(super) struct Settled {
    pub rest: BTreeMap<Part, Vec3>,
    pub estimated: BTreeMap<Part, String>,
    pub warnings: Vec<String>,
}

/// For one part: the file's own point and why it fails, the point found
/// instead (and how), and the estimate should none be found.
struct Choice {
    part: Part,
    was: Option<String>,
    found: Option<Point>,
    how_found: String,
    estimate: (Vec3, String),
}

/// Checks each side's hand tip and ball of the foot, replaces or
/// estimates the ones that fail, and estimates the ones the file lacks.
pub(super) fn settle(sk: &Skeleton, mut s: Served, height: f32) -> Settled {
    use Part::*;
    let mut out = Settled {
        rest: BTreeMap::new(),
        estimated: BTreeMap::new(),
        warnings: Vec::new(),
    };
    let mut extra: BTreeMap<Part, Vec3> = BTreeMap::new();
    let pos = |s: &Served, q: Part| s.served.get(&q).map(|x| x.1);
    let hand = HAND_RATIO * height;
    let ball = BALL_RATIO * height;

    for (left, elbow, wrist, tip) in [
        (true, LElbow, LWrist, LHandTip),
        (false, RElbow, RWrist, RHandTip),
    ] {
        let (Some(e), Some(w)) = (pos(&s, elbow), pos(&s, wrist)) else {
            continue;
        };
        let wj = s.joint.get(&wrist).copied();
        let fault = |p: Point| hand_fault(sk, p, left, e, w, wj, hand);
        let named = sk.point_of(&s, tip);
        let why = match named {
            Some(p) => match fault(p) {
                None => continue,
                Some(why) => Some((p, why)),
            },
            None => None,
        };
        // The farthest joint or site under the wrist that can be a tip.
        let found = wj.and_then(|wj| {
            sk.below(wj)
                .into_iter()
                .filter(|p| Some(*p) != named && fault(*p).is_none())
                .max_by(|a, b| {
                    (sk.pos(*a) - w)
                        .length()
                        .total_cmp(&(sk.pos(*b) - w).length())
                })
        });
        let side = if left { "left" } else { "right" };
        let dir = (w - e).normalize_or(Vec3::NEG_Y);
        let choice = Choice {
            part: tip,
            was: why.map(|(p, why)| {
                format!(
                    "the {side} hand tip {} {} is not on the hand ({why})",
                    sk.name(p),
                    fmt_v(sk.pos(p))
                )
            }),
            found,
            how_found: format!("the farthest point under the {side} wrist"),
            estimate: (
                w + dir * hand,
                "along the forearm, from the body's height".to_string(),
            ),
        };
        take(sk, &mut s, &mut out, &mut extra, choice);
    }

    for (left, ankle, toes) in [(true, LAnkle, LToes), (false, RAnkle, RToes)] {
        let Some(a) = pos(&s, ankle) else {
            continue;
        };
        let aj = s.joint.get(&ankle).copied();
        let fault = |p: Point| foot_fault(sk, p, a, aj, ball);
        let named = sk.point_of(&s, toes);
        let why = match named {
            Some(p) => match fault(p) {
                None => continue,
                Some(why) => Some((p, why)),
            },
            None => None,
        };
        // The joint under the ankle nearest where the ball is (the toes
        // bend at a joint; a site there marks their tip, used below).
        let found = aj.and_then(|aj| {
            let d = |p: Point| ((sk.pos(p) - a).length() - ball).abs();
            sk.below(aj)
                .into_iter()
                .filter(|p| matches!(p, Point::Joint(_)))
                .filter(|p| Some(*p) != named && fault(*p).is_none())
                .min_by(|x, y| d(*x).total_cmp(&d(*y)))
        });
        let side = if left { "left" } else { "right" };
        let prefix = if left { "l_" } else { "r_" };
        let tip_names = [
            format!("{prefix}forefoot_tip"),
            format!("{prefix}middistal_tip"),
        ];
        let tip = sk
            .site_roles
            .iter()
            .position(|r| tip_names.contains(r))
            .map(|i| sk.spos[i])
            .filter(|t| t.z - a.z > BALL_AHEAD * ball && t.y < a.y);
        let estimate = match tip {
            Some(t) => {
                let h = a.lerp(t, 0.75);
                (
                    Vec3::new(h.x, a.y * 0.3, h.z),
                    format!(
                        "three quarters of the way from the ankle to site {}",
                        tip_names[0]
                    ),
                )
            }
            None => (
                Vec3::new(a.x, a.y * 0.3, a.z + ball),
                "from the ankle and the body's height".to_string(),
            ),
        };
        let choice = Choice {
            part: toes,
            was: why.map(|(p, why)| {
                format!(
                    "the {side} ball of the foot {} {} is not on the foot ({why})",
                    sk.name(p),
                    fmt_v(sk.pos(p))
                )
            }),
            found,
            how_found: format!(
                "the nearest point under the {side} ankle to where a foot's ball is"
            ),
            estimate,
        };
        take(sk, &mut s, &mut out, &mut extra, choice);
    }
    out.rest = s.served.iter().map(|(k, v)| (*k, v.1)).collect();
    out.rest.extend(extra);
    out
}

/// Serves the part by the point found, else by the estimate, saying why
/// when the file's own point failed.
fn take(
    sk: &Skeleton,
    s: &mut Served,
    out: &mut Settled,
    extra: &mut BTreeMap<Part, Vec3>,
    c: Choice,
) {
    let part = c.part;
    s.served.remove(&part);
    s.joint.remove(&part);
    match c.found {
        Some(p) => {
            let name = sk.name(p);
            out.warnings.push(format!(
                "{}: {name} {} serves as {part:?} ({})",
                c.was
                    .unwrap_or_else(|| format!("no joint is named as {part:?}")),
                fmt_v(sk.pos(p)),
                c.how_found
            ));
            s.served.insert(part, (name, sk.pos(p)));
            if let Point::Joint(j) = p {
                s.joint.insert(part, j);
            }
        }
        None => {
            let (v, how) = c.estimate;
            if let Some(was) = c.was {
                out.warnings
                    .push(format!("{was}: {part:?} estimated {how}"));
            }
            extra.insert(part, v);
            out.estimated.insert(part, how);
        }
    }
}
