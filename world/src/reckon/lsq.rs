//! Small dense least squares: the pilot's fits (a handful of unknowns over a
//! window of samples), solved through the normal equations with partial
//! pivoting. `f64` throughout: the windows are short and the basis
//! functions nearly collinear at high sample rates.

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
        for (i, ri) in row.iter().enumerate() {
            let wi = w * ri;
            self.aty[i] += wi * y;
            for (cell, rj) in self.ata[i].iter_mut().zip(row) {
                *cell += wi * rj;
            }
        }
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
        let mut a = self.ata;
        let mut b = self.aty;
        for (i, row) in a.iter_mut().enumerate() {
            row[i] += ridge * row[i].abs().max(1e-12);
        }
        for col in 0..N {
            let pivot = (col..N).max_by(|&i, &j| a[i][col].abs().total_cmp(&a[j][col].abs()))?;
            if a[pivot][col].abs() < 1e-14 {
                return None;
            }
            a.swap(col, pivot);
            b.swap(col, pivot);
            let (top, rest) = a.split_at_mut(col + 1);
            let prow = &top[col];
            for (k, row) in rest.iter_mut().enumerate() {
                let f = row[col] / prow[col];
                if f != 0.0 {
                    for (x, p) in row[col..].iter_mut().zip(&prow[col..]) {
                        *x -= f * p;
                    }
                    b[col + 1 + k] -= f * b[col];
                }
            }
        }
        let mut x = [0.0; N];
        for r in (0..N).rev() {
            let s: f64 = (r + 1..N).map(|c| a[r][c] * x[c]).sum();
            x[r] = (b[r] - s) / a[r][r];
        }
        x.iter().all(|v| v.is_finite()).then_some(x)
    }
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
    fn under_determined_is_none() {
        let mut n = Normal::<3>::default();
        n.add(&[1.0, 0.0, 0.0], 1.0, 1.0);
        assert!(n.solve(0.0).is_none());
        n.add(&[1.0, 0.0, 0.0], 1.0, 1.0);
        n.add(&[1.0, 0.0, 0.0], 1.0, 1.0);
        assert!(n.solve(0.0).is_none(), "collinear rows are singular");
    }
}
