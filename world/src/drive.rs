//! Drivers: scripted viewpoints that move a participant without a person.
//!
//! `livingspace join --drive` and the demo bots use these; the pilot samples
//! a driver at its own rate and estimates the avatar state from the samples
//! (see [`crate::state`]), exactly as it would from a tracker.

use std::fmt;
use std::str::FromStr;

use glam::Vec3;

/// Fastest scripted walk we accept, m/s (a brisk run is about 5).
pub const MAX_DRIVE_SPEED: f32 = 10.0;

/// Where a participant stands and which way it faces.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Viewpoint {
    /// Floor position, world frame, metres.
    pub pos_world: Vec3,
    /// Yaw about +Y, radians (0 faces +Z, positive turns left towards +X).
    pub heading: f32,
}

impl Viewpoint {
    #[must_use]
    pub fn new(pos_world: Vec3, heading: f32) -> Self {
        Self { pos_world, heading }
    }

    /// Unit vector the viewpoint faces, in the floor plane.
    #[must_use]
    pub fn forward(&self) -> Vec3 {
        Vec3::new(self.heading.sin(), 0.0, self.heading.cos())
    }

    /// Unit vector to the viewpoint's left, in the floor plane.
    #[must_use]
    pub fn left(&self) -> Vec3 {
        Vec3::new(self.heading.cos(), 0.0, -self.heading.sin())
    }
}

/// A scripted motion, as named on the command line.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Driver {
    /// Stand where you start.
    Still,
    /// Walk straight along the starting heading at `speed` m/s.
    Line { speed: f32 },
    /// Walk a circle of `radius` metres at `speed` m/s, starting on it; a
    /// positive radius turns left, a negative one right.
    Circle { radius: f32, speed: f32 },
}

impl Driver {
    /// The viewpoint `t_s` seconds after starting at `start`.
    #[must_use]
    pub fn viewpoint_at(&self, start: Viewpoint, t_s: f32) -> Viewpoint {
        match *self {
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
        }
    }
}

/// Why a driver description was refused.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum DriverParseError {
    #[error("unknown driver '{0}': use still, line:SPEED or circle:RADIUS:SPEED")]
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
            assert_eq!(d, want);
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
