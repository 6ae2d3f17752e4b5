//! Drivers: scripted viewpoints that move a participant without a person.
//!
//! `livingspace join --drive` and the demo bots use these; the pilot samples
//! a driver at its own rate and estimates the avatar state from the samples
//! (see [`crate::state`]), exactly as it would from a tracker.

use std::fmt;
use std::path::{Path, PathBuf};
use std::str::FromStr;
use std::sync::Arc;

use glam::Vec3;

use crate::reckon::trajectory::Trajectory;
use crate::state::Viewpoint;

/// Fastest scripted walk we accept, m/s (a brisk run is about 5).
pub const MAX_DRIVE_SPEED: f32 = 10.0;

/// A scripted motion, as named on the command line.
#[derive(Debug, Clone, PartialEq)]
pub enum Driver {
    /// Stand where you start.
    Still,
    /// Walk straight along the starting heading at `speed` m/s.
    Line { speed: f32 },
    /// Walk a circle of `radius` metres at `speed` m/s, starting on it; a
    /// positive radius turns left, a negative one right.
    Circle { radius: f32, speed: f32 },
    /// Walk the root trajectory of a BVH clip (resampled at 60 Hz), looped:
    /// each pass starts where the last one ended, facing the way it faced;
    /// the clip's ankles go with it (the pilot of a tracked body sees them).
    Bvh { path: PathBuf, clip: Arc<ClipPath> },
}

/// A clip's root trajectory relative to its first sample (start at the
/// origin facing +Z), and the transform one pass makes.
#[derive(Debug, Clone, PartialEq)]
pub struct ClipPath {
    /// The root's samples, and the ankles on the floor (when the clip has
    /// legs), in the frame of the first sample.
    traj: Trajectory,
    /// Where one pass ends, relative to where it started.
    end: Viewpoint,
}

impl ClipPath {
    #[must_use]
    pub fn new(traj: &Trajectory) -> Option<Self> {
        let first = *traj.samples.first()?;
        let origin = Viewpoint::new(Vec3::new(first.pos.x, 0.0, first.pos.z), first.heading);
        let samples = traj
            .samples
            .iter()
            .map(|s| {
                let rel = origin.to_local(Vec3::new(s.pos.x, 0.0, s.pos.z));
                crate::reckon::estimate::Sample {
                    t_s: s.t_s,
                    pos: rel,
                    heading: s.heading - first.heading,
                }
            })
            .collect::<Vec<_>>();
        let feet = traj
            .feet
            .iter()
            .map(|f| f.map(|a| origin.to_local(Vec3::new(a.x, 0.0, a.z))))
            .collect();
        let last = *samples.last()?;
        Some(Self {
            end: Viewpoint::new(last.pos, last.heading),
            traj: Trajectory { samples, feet },
        })
    }

    #[must_use]
    pub fn duration_s(&self) -> f64 {
        self.traj.duration_s()
    }

    /// The viewpoint `t_s` after starting at `start`, looping.
    fn at(&self, start: Viewpoint, t_s: f32) -> Viewpoint {
        let (base, k, u) = self.locate(start, t_s);
        let (a, b) = (
            self.traj.samples[k],
            self.traj.samples[(k + 1).min(self.last())],
        );
        let heading = a.heading + crate::angle::wrap_angle(b.heading - a.heading) * u;
        base.compose(Viewpoint::new(a.pos.lerp(b.pos, u), heading))
    }

    /// The left and right ankles on the floor `t_s` after starting at
    /// `start`, looping, if the clip has legs.
    fn feet(&self, start: Viewpoint, t_s: f32) -> Option<[Vec3; 2]> {
        let (base, k, u) = self.locate(start, t_s);
        let a = self.traj.feet_at(k)?;
        let b = self.traj.feet_at((k + 1).min(self.last())).unwrap_or(a);
        Some(std::array::from_fn(|i| {
            base.compose(Viewpoint::new(a[i].lerp(b[i], u), 0.0))
                .pos_world
        }))
    }

    fn last(&self) -> usize {
        self.traj.samples.len() - 1
    }

    /// Where pass of `t_s` starts, the sample before `t_s` within it, and
    /// how far on to the next.
    fn locate(&self, start: Viewpoint, t_s: f32) -> (Viewpoint, usize, f32) {
        let d = self.duration_s().max(1.0 / 60.0);
        let t = f64::from(t_s.max(0.0));
        let passes = (t / d).floor() as u32;
        let mut base = start;
        for _ in 0..passes.min(10_000) {
            base = base.compose(self.end);
        }
        // Between samples, interpolate: a pilot's timer never ticks exactly
        // on the clip's frames, and a repeated frame would look like a stop.
        let within = t - f64::from(passes) * d;
        let x = within * 60.0;
        let k = (x.floor() as usize).min(self.last());
        let u = (x - k as f64).clamp(0.0, 1.0) as f32;
        (base, k, u)
    }
}

impl Driver {
    /// Loads a BVH clip as a driver.
    pub fn bvh(path: &Path) -> Result<Driver, DriverParseError> {
        let clip = crate::bvh::Clip::load(path, crate::bvh::Units::Auto)
            .map_err(|e| DriverParseError::Bvh(format!("{}: {e}", path.display())))?;
        let traj = Trajectory::from_clip(&clip, 60.0);
        let clip = ClipPath::new(&traj)
            .ok_or_else(|| DriverParseError::Bvh(format!("{}: no frames", path.display())))?;
        Ok(Driver::Bvh {
            path: path.to_path_buf(),
            clip: Arc::new(clip),
        })
    }

    /// Velocity (world) and turn rate at `t_s`, where the driver knows them
    /// exactly (direct control); `None` for recorded motion.
    #[must_use]
    pub fn rates_at(&self, start: Viewpoint, t_s: f32) -> Option<(Vec3, f32)> {
        match *self {
            Driver::Still => Some((Vec3::ZERO, 0.0)),
            Driver::Line { speed } => Some((start.forward() * speed, 0.0)),
            Driver::Circle { radius, speed } => {
                let vp = self.viewpoint_at(start, t_s);
                Some((vp.forward() * speed, speed / radius))
            }
            Driver::Bvh { .. } => None,
        }
    }

    /// Where a driven body's ankles stand `t_s` seconds after starting at
    /// `start` (on the floor): a BVH clip's, when it has legs; `None` for
    /// the scripted walks, which have no body.
    #[must_use]
    pub fn feet_at(&self, start: Viewpoint, t_s: f32) -> Option<[Vec3; 2]> {
        match self {
            Driver::Bvh { clip, .. } => clip.feet(start, t_s),
            _ => None,
        }
    }

    /// The viewpoint `t_s` seconds after starting at `start`.
    #[must_use]
    pub fn viewpoint_at(&self, start: Viewpoint, t_s: f32) -> Viewpoint {
        match *self {
            Driver::Bvh { ref clip, .. } => clip.at(start, t_s),
            Driver::Still => start,
            Driver::Line { speed } => Viewpoint::new(
                start.pos_world + start.forward() * speed * t_s,
                start.heading,
            ),
            Driver::Circle { radius, speed } => {
                let centre = start.pos_world + start.left() * radius;
                let heading = start.heading + speed * t_s / radius;
                let on = Viewpoint::new(Vec3::ZERO, heading);
                Viewpoint::new(centre - on.left() * radius, heading)
            }
        }
    }
}

impl fmt::Display for Driver {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Driver::Still => write!(f, "still"),
            Driver::Line { speed } => write!(f, "line:{speed}"),
            Driver::Circle { radius, speed } => write!(f, "circle:{radius}:{speed}"),
            Driver::Bvh { path, .. } => write!(f, "bvh:{}", path.display()),
        }
    }
}

/// Why a driver description was refused.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum DriverParseError {
    #[error("unknown driver '{0}': use still, line:SPEED, circle:RADIUS:SPEED or bvh:FILE")]
    Unknown(String),
    #[error("driver '{text}' needs {want} parameter(s) after the name: {usage}")]
    Arity {
        text: String,
        want: usize,
        usage: &'static str,
    },
    #[error("driver parameter '{0}' is not a finite number")]
    NotANumber(String),
    #[error("driver speed {0} m/s is out of range: use a value between -10 and 10")]
    Speed(f32),
    #[error(
        "circle radius must not be zero (use a positive radius to turn left, negative to turn right)"
    )]
    ZeroRadius,
    #[error("cannot drive from the BVH clip {0}")]
    Bvh(String),
}

fn number(s: &str) -> Result<f32, DriverParseError> {
    match s.trim().parse::<f32>() {
        Ok(x) if x.is_finite() => Ok(x),
        _ => Err(DriverParseError::NotANumber(s.to_string())),
    }
}

fn speed(s: &str) -> Result<f32, DriverParseError> {
    let v = number(s)?;
    if v.abs() > MAX_DRIVE_SPEED {
        return Err(DriverParseError::Speed(v));
    }
    Ok(v)
}

impl FromStr for Driver {
    type Err = DriverParseError;

    fn from_str(text: &str) -> Result<Self, Self::Err> {
        let parts: Vec<&str> = text.trim().split(':').collect();
        let arity = |want, usage| DriverParseError::Arity {
            text: text.to_string(),
            want,
            usage,
        };
        if let Some(path) = text.trim().strip_prefix("bvh:") {
            return Driver::bvh(Path::new(path));
        }
        match parts[0].to_ascii_lowercase().as_str() {
            "still" if parts.len() == 1 => Ok(Driver::Still),
            "still" => Err(arity(0, "still")),
            "line" if parts.len() == 2 => Ok(Driver::Line {
                speed: speed(parts[1])?,
            }),
            "line" => Err(arity(1, "line:SPEED")),
            "circle" if parts.len() == 3 => {
                let radius = number(parts[1])?;
                if radius == 0.0 {
                    return Err(DriverParseError::ZeroRadius);
                }
                Ok(Driver::Circle {
                    radius,
                    speed: speed(parts[2])?,
                })
            }
            "circle" => Err(arity(2, "circle:RADIUS:SPEED")),
            _ => Err(DriverParseError::Unknown(text.to_string())),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: Vec3, b: Vec3) -> bool {
        (a - b).length() < 1e-4
    }

    #[test]
    fn parses_every_driver_and_round_trips_display() {
        for (text, want) in [
            ("still", Driver::Still),
            ("line:1.5", Driver::Line { speed: 1.5 }),
            (
                "circle:2:0.8",
                Driver::Circle {
                    radius: 2.0,
                    speed: 0.8,
                },
            ),
            (
                "CIRCLE:-3:1",
                Driver::Circle {
                    radius: -3.0,
                    speed: 1.0,
                },
            ),
        ] {
            let d: Driver = text.parse().unwrap();
            assert_eq!(d, want.clone());
            assert_eq!(d.to_string().parse::<Driver>().unwrap(), d);
        }
    }

    #[test]
    fn refuses_bad_drivers_with_the_reason() {
        let err = |s: &str| s.parse::<Driver>().unwrap_err().to_string();
        assert!(err("jog:1").contains("unknown driver 'jog:1'"));
        assert!(err("line").contains("line:SPEED"));
        assert!(err("circle:1").contains("circle:RADIUS:SPEED"));
        assert!(err("line:fast").contains("'fast' is not a finite number"));
        assert!(err("line:NaN").contains("not a finite number"));
        assert!(err("line:40").contains("out of range"));
        assert!(err("circle:0:1").contains("zero"));
    }

    #[test]
    fn a_bvh_clip_loops_onward() {
        let Some(path) = crate::testdata::require("bvh/cmu_02_01_walk.bvh") else {
            return;
        };
        let d = Driver::bvh(&path).unwrap();
        let Driver::Bvh { ref clip, .. } = d else {
            panic!()
        };
        let dur = clip.duration_s() as f32;
        let start = Viewpoint::new(Vec3::new(1.0, 0.0, 1.0), 0.0);
        assert!(close(d.viewpoint_at(start, 0.0).pos_world, start.pos_world));
        // A straight walk of about 3.6 m: the second pass goes on ahead.
        let one = d.viewpoint_at(start, dur - 0.01).pos_world;
        let two = d.viewpoint_at(start, 2.0 * dur - 0.01).pos_world;
        assert!((one - start.pos_world).length() > 3.0, "{one}");
        assert!((two - start.pos_world).length() > 6.0, "{two}");
        assert!(d.rates_at(start, 1.0).is_none());
        // The ankles come along, on every pass: under the walker, taking
        // turns to lead.
        let mut leads = [0, 0];
        for k in 0..(2.0 * dur * 60.0) as u32 {
            let t = k as f32 / 60.0;
            let vp = d.viewpoint_at(start, t);
            let [l, r] = d.feet_at(start, t).expect("the clip has legs");
            for f in [l, r] {
                assert!((f - vp.pos_world).with_y(0.0).length() < 0.8, "{f} at {t}");
            }
            leads[usize::from((l - r).dot(vp.forward()) < 0.0)] += 1;
        }
        assert!(leads.iter().all(|&n| n > 60), "{leads:?}");
        assert_eq!(Driver::Still.feet_at(start, 1.0), None);
        assert!(
            "bvh:/no/such.bvh"
                .parse::<Driver>()
                .unwrap_err()
                .to_string()
                .contains("/no/such.bvh")
        );
    }

    #[test]
    fn line_walks_along_the_heading() {
        let start = Viewpoint::new(Vec3::new(1.0, 0.0, 2.0), std::f32::consts::FRAC_PI_2);
        let v = Driver::Line { speed: 2.0 }.viewpoint_at(start, 1.5);
        // Heading +90° faces +X.
        assert!(close(v.pos_world, Vec3::new(4.0, 0.0, 2.0)), "{v:?}");
        assert_eq!(v.heading, start.heading);
    }

    #[test]
    fn circle_starts_on_itself_keeps_its_radius_and_returns() {
        let start = Viewpoint::new(Vec3::new(0.5, 0.0, -1.0), 0.3);
        for radius in [2.0f32, -2.0] {
            let d = Driver::Circle { radius, speed: 1.0 };
            assert!(close(d.viewpoint_at(start, 0.0).pos_world, start.pos_world));
            let centre = start.pos_world + start.left() * radius;
            let period = std::f32::consts::TAU * radius.abs() / 1.0;
            for i in 0..20 {
                let t = period * i as f32 / 20.0;
                let r = (d.viewpoint_at(start, t).pos_world - centre).length();
                assert!((r - radius.abs()).abs() < 1e-4);
            }
            assert!(close(
                d.viewpoint_at(start, period).pos_world,
                start.pos_world
            ));
            // Moving along the heading at t = 0.
            let step = d.viewpoint_at(start, 0.01).pos_world - start.pos_world;
            assert!(step.normalize().dot(start.forward()) > 0.999);
        }
    }
}
