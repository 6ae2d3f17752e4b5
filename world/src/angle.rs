//! Angles in the floor plane: differences of headings taken the short way.
//!
//! Headings are yaws about +Y in radians (see the crate's axis convention).
//! Uses nothing else in the crate.

/// Wraps an angle difference into (-π, π].
#[must_use]
pub fn wrap_angle(a: f32) -> f32 {
    let tau = std::f32::consts::TAU;
    let r = a.rem_euclid(tau);
    if r > std::f32::consts::PI { r - tau } else { r }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wrap_angle_takes_the_short_way() {
        assert!(
            (wrap_angle(3.0 * std::f32::consts::PI / 2.0) + std::f32::consts::FRAC_PI_2).abs()
                < 1e-5
        );
        assert!((wrap_angle(-0.1) + 0.1).abs() < 1e-6);
    }

    #[test]
    fn wrap_angle_wraps_whole_turns() {
        use std::f32::consts::PI;
        assert!((wrap_angle(3.0 * PI) - PI).abs() < 1e-5);
        assert!((wrap_angle(-0.5) + 0.5).abs() < 1e-6);
        assert!((wrap_angle(2.0 * PI + 0.25) - 0.25).abs() < 1e-5);
    }
}
