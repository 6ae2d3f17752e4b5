//! What the scratch studies (world/examples/reckon_bounds.rs,
//! reckon_heading.rs, reckon_turn.rs) share, by `#[path]`: not an example
//! of its own.

use world::reckon::estimate::Sample;

/// Least squares by normal equations (small n), with world's solver; at
/// least two rows more than unknowns.
pub fn solve(rows: &[(Vec<f64>, f64)]) -> Option<Vec<f64>> {
    let n = rows.first()?.0.len();
    if rows.len() < n + 2 {
        return None;
    }
    world::reckon::lsq::solve_rows(rows, 0.0)
}

/// Rate and acceleration at sample k of a quadratic fitted to `y` (times
/// `t`, seconds) over the last `w` seconds.
pub fn quadratic(t: &[f64], y: &[f64], k: usize, w: f64) -> Option<(f64, f64)> {
    let lo = (0..=k).find(|&i| t[k] - t[i] <= w + 1e-9)?;
    let rows: Vec<_> = (lo..=k)
        .map(|i| {
            let tau = t[i] - t[k];
            (vec![1.0, tau, tau * tau], y[i])
        })
        .collect();
    let x = solve(&rows)?;
    Some((x[1], 2.0 * x[2]))
}

/// The facing, unwrapped (radians, continuous through ±π), per sample.
pub fn unwrapped_heading(s: &[Sample]) -> Vec<f64> {
    let mut h = vec![f64::from(s[0].heading)];
    for w in s.windows(2) {
        h.push(
            h.last().unwrap() + f64::from(world::angle::wrap_angle(w[1].heading - w[0].heading)),
        );
    }
    h
}

/// The stride period (s) per sample: the cadence prior from the mean floor
/// speed over the last second.
pub fn cadence_period(s: &[Sample]) -> Vec<f64> {
    (0..s.len())
        .map(|k| {
            let lo = (0..=k).find(|&i| s[k].t_s - s[i].t_s <= 1.0).unwrap();
            let d = s[k].pos - s[lo].pos;
            let dt = (s[k].t_s - s[lo].t_s).max(1e-3) as f32;
            let speed = (glam::Vec3::new(d.x, 0.0, d.z).length() / dt).max(0.3);
            let spm =
                world::anim::gait::MOCAP.cadence_steps_per_min(speed, s[k].pos.y.clamp(0.5, 1.3));
            (120.0 / f64::from(spm)).clamp(0.6, 2.0)
        })
        .collect()
}
