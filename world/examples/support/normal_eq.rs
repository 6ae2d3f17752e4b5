//! The scratch studies' least squares (world/examples/reckon_heading.rs,
//! reckon_turn.rs), shared by `#[path]`: not an example of its own.

/// Least squares by normal equations (small n).
pub fn solve(rows: &[(Vec<f64>, f64)]) -> Option<Vec<f64>> {
    let n = rows.first()?.0.len();
    if rows.len() < n + 2 {
        return None;
    }
    let mut a = vec![vec![0.0; n]; n];
    let mut y = vec![0.0; n];
    for (b, v) in rows {
        for p in 0..n {
            y[p] += b[p] * v;
            for q in 0..n {
                a[p][q] += b[p] * b[q];
            }
        }
    }
    for c in 0..n {
        let piv = (c..n).max_by(|&i, &j| a[i][c].abs().total_cmp(&a[j][c].abs()))?;
        a.swap(c, piv);
        y.swap(c, piv);
        if a[c][c].abs() < 1e-12 {
            return None;
        }
        let (pivot_row, pivot_y) = (a[c].clone(), y[c]);
        for (r, (row, yr)) in a.iter_mut().zip(y.iter_mut()).enumerate() {
            if r != c {
                let f = row[c] / pivot_row[c];
                for (x, p) in row.iter_mut().zip(&pivot_row) {
                    *x -= f * p;
                }
                *yr -= f * pivot_y;
            }
        }
    }
    Some((0..n).map(|i| y[i] / a[i][i]).collect())
}
