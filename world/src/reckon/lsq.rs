//! Small dense least squares: the pilot's fits (a handful of unknowns over a
//! window of samples), solved through the normal equations with partial
//! pivoting. `f64` throughout: the windows are short and the basis
//! functions nearly collinear at high sample rates.
//!
//! Public (hidden from the docs) only so that the studies in world/examples
//! fit with this solver rather than a copy of it; not part of the API.

/// Accumulates `A^T A` and `A^T y` for `N` unknowns.
#[derive(Debug, Clone)]
pub struct Normal<const N: usize> {
    ata: [[f64; N]; N],
    aty: [f64; N],
    rows: usize,
}

impl<const N: usize> Default for Normal<N> {
    fn default() -> Self {
        Self {
            ata: [[0.0; N]; N],
            aty: [0.0; N],
            rows: 0,
        }
    }
}

impl<const N: usize> Normal<N> {
    /// Adds one observation `y ≈ row · x` with weight `w`.
    pub fn add(&mut self, row: &[f64; N], y: f64, w: f64) {
        accumulate(&mut self.ata, &mut self.aty, row, y, w);
        self.rows += 1;
    }

    /// The least-squares solution, or `None` when under-determined or
    /// singular. `ridge` (relative to the diagonal) keeps nearly singular
    /// systems finite.
    #[must_use]
    pub fn solve(&self, ridge: f64) -> Option<[f64; N]> {
        if self.rows < N {
            return None;
        }
        let (mut a, mut b, mut x) = (self.ata, self.aty, [0.0; N]);
        eliminate(&mut a, &mut b, &mut x, ridge).then_some(x)
    }
}

/// [`Normal`] sized at run time: the least-squares solution of the
/// unit-weight observations `y ≈ basis · x` in `rows` (every basis of one
/// length), or `None` as for [`Normal::solve`].
#[must_use]
pub fn solve_rows(rows: &[(Vec<f64>, f64)], ridge: f64) -> Option<Vec<f64>> {
    let n = rows.first()?.0.len();
    if rows.len() < n {
        return None;
    }
    let (mut a, mut b, mut x) = (vec![vec![0.0; n]; n], vec![0.0; n], vec![0.0; n]);
    for (row, y) in rows {
        accumulate(&mut a, &mut b, row, *y, 1.0);
    }
    eliminate(&mut a, &mut b, &mut x, ridge).then_some(x)
}

/// Adds `w`-weighted `row` (observing `y`) to `A^T A` and `A^T y`.
fn accumulate<R: AsMut<[f64]>>(ata: &mut [R], aty: &mut [f64], row: &[f64], y: f64, w: f64) {
    for (i, ri) in row.iter().enumerate() {
        let wi = w * ri;
        aty[i] += wi * y;
        for (cell, rj) in ata[i].as_mut().iter_mut().zip(row) {
            *cell += wi * rj;
        }
    }
}

/// Solves `a x = b` (square, `b.len()` unknowns, `a` and `b` overwritten)
/// by elimination with partial pivoting after adding the ridge; false when
/// singular or not finite.
fn eliminate<R>(a: &mut [R], b: &mut [f64], x: &mut [f64], ridge: f64) -> bool
where
    R: AsRef<[f64]> + AsMut<[f64]>,
{
    let n = b.len();
    for (i, row) in a.iter_mut().enumerate() {
        let row = row.as_mut();
        row[i] += ridge * row[i].abs().max(1e-12);
    }
    for col in 0..n {
        let Some(pivot) = (col..n).max_by(|&i, &j| {
            a[i].as_ref()[col]
                .abs()
                .total_cmp(&a[j].as_ref()[col].abs())
        }) else {
            return false;
        };
        if a[pivot].as_ref()[col].abs() < 1e-14 {
            return false;
        }
        a.swap(col, pivot);
        b.swap(col, pivot);
        let (top, rest) = a.split_at_mut(col + 1);
        let prow = top[col].as_ref();
        for (k, row) in rest.iter_mut().enumerate() {
            let row = row.as_mut();
            let f = row[col] / prow[col];
            if f != 0.0 {
                for (x, p) in row[col..].iter_mut().zip(&prow[col..]) {
                    *x -= f * p;
                }
                b[col + 1 + k] -= f * b[col];
            }
        }
    }
    for r in (0..n).rev() {
        let s: f64 = (r + 1..n).map(|c| a[r].as_ref()[c] * x[c]).sum();
        x[r] = (b[r] - s) / a[r].as_ref()[r];
    }
    x.iter().all(|v| v.is_finite())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn recovers_a_quadratic_exactly() {
        let mut n = Normal::<3>::default();
        for i in 0..20 {
            let t = f64::from(i) * 0.016 - 0.3;
            n.add(&[1.0, t, t * t], 2.0 - 3.0 * t + 0.5 * t * t, 1.0);
        }
        let x = n.solve(0.0).unwrap();
        assert!(
            (x[0] - 2.0).abs() < 1e-9 && (x[1] + 3.0).abs() < 1e-9 && (x[2] - 0.5).abs() < 1e-8
        );
    }

    #[test]
    fn solve_rows_is_normal_sized_at_run_time() {
        let mut n = Normal::<3>::default();
        let mut rows = Vec::new();
        for i in 0..20 {
            let t = f64::from(i) * 0.016 - 0.3;
            let (row, y) = ([1.0, t, t * t], (3.0 * t).sin());
            n.add(&row, y, 1.0);
            rows.push((row.to_vec(), y));
        }
        assert_eq!(solve_rows(&rows, 1e-9).unwrap(), n.solve(1e-9).unwrap());
        assert!(solve_rows(&rows[..2], 0.0).is_none());
        assert!(solve_rows(&[], 0.0).is_none());
    }

    #[test]
    fn under_determined_is_none() {
        let mut n = Normal::<3>::default();
        n.add(&[1.0, 0.0, 0.0], 1.0, 1.0);
        assert!(n.solve(0.0).is_none());
        n.add(&[1.0, 0.0, 0.0], 1.0, 1.0);
        n.add(&[1.0, 0.0, 0.0], 1.0, 1.0);
        assert!(n.solve(0.0).is_none(), "collinear rows are singular");
    }
}
