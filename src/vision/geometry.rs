//! Small numerics the detector and the pose solver share: 4-point homographies and small dense
//! linear solves. Written here because they are a few dozen lines and glam has no general solver;
//! pulling in nalgebra for an 8 × 8 system would not pay.

use glam::{DMat3, DVec2, DVec3};

/// Solves `a x = b` (n × n, row-major) by Gaussian elimination with partial pivoting.
pub fn solve<const N: usize>(mut a: [[f64; N]; N], mut b: [f64; N]) -> Option<[f64; N]> {
    for col in 0..N {
        let pivot = (col..N).max_by(|&i, &j| a[i][col].abs().total_cmp(&a[j][col].abs()))?;
        if a[pivot][col].abs() < 1e-14 {
            return None;
        }
        a.swap(col, pivot);
        b.swap(col, pivot);
        for row in col + 1..N {
            let f = a[row][col] / a[col][col];
            let pivot_row = a[col];
            for (x, p) in a[row][col..].iter_mut().zip(&pivot_row[col..]) {
                *x -= f * p;
            }
            b[row] -= f * b[col];
        }
    }
    let mut x = [0.0; N];
    for row in (0..N).rev() {
        let mut s = b[row];
        for k in row + 1..N {
            s -= a[row][k] * x[k];
        }
        x[row] = s / a[row][row];
    }
    Some(x)
}

/// The homography H (H[2][2] = 1) with H·src[i] ∝ dst[i] for four point pairs.
pub fn homography(src: &[DVec2; 4], dst: &[DVec2; 4]) -> Option<DMat3> {
    let mut a = [[0.0; 8]; 8];
    let mut b = [0.0; 8];
    for i in 0..4 {
        let (x, y) = (src[i].x, src[i].y);
        let (u, v) = (dst[i].x, dst[i].y);
        a[2 * i] = [x, y, 1.0, 0.0, 0.0, 0.0, -u * x, -u * y];
        b[2 * i] = u;
        a[2 * i + 1] = [0.0, 0.0, 0.0, x, y, 1.0, -v * x, -v * y];
        b[2 * i + 1] = v;
    }
    let h = solve(a, b)?;
    // glam is column-major: from_cols takes columns.
    Some(DMat3::from_cols(
        DVec3::new(h[0], h[3], h[6]),
        DVec3::new(h[1], h[4], h[7]),
        DVec3::new(h[2], h[5], 1.0),
    ))
}

/// Applies a homography to a point.
pub fn apply(h: &DMat3, p: DVec2) -> DVec2 {
    let q = *h * DVec3::new(p.x, p.y, 1.0);
    DVec2::new(q.x / q.z, q.y / q.z)
}

/// Otsu's threshold over a set of values: the cut that maximises the between-class variance.
/// Returns `None` when all values are equal.
pub fn otsu(values: &[f64]) -> Option<f64> {
    let mut v = values.to_vec();
    v.sort_by(f64::total_cmp);
    let n = v.len() as f64;
    let total: f64 = v.iter().sum();
    let mut best = (f64::NEG_INFINITY, None);
    let mut sum_lo = 0.0;
    for i in 0..v.len() - 1 {
        sum_lo += v[i];
        if v[i] == v[i + 1] {
            continue;
        }
        let n_lo = (i + 1) as f64;
        let n_hi = n - n_lo;
        let m_lo = sum_lo / n_lo;
        let m_hi = (total - sum_lo) / n_hi;
        let between = n_lo * n_hi * (m_lo - m_hi) * (m_lo - m_hi);
        if between > best.0 {
            best = (between, Some(0.5 * (v[i] + v[i + 1])));
        }
    }
    best.1
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn homography_maps_the_four_points() {
        let src = [
            DVec2::new(0.0, 0.0),
            DVec2::new(7.0, 0.0),
            DVec2::new(7.0, 7.0),
            DVec2::new(0.0, 7.0),
        ];
        let dst = [
            DVec2::new(10.0, 12.0),
            DVec2::new(80.0, 15.0),
            DVec2::new(75.0, 70.0),
            DVec2::new(12.0, 60.0),
        ];
        let h = homography(&src, &dst).unwrap();
        for i in 0..4 {
            assert!((apply(&h, src[i]) - dst[i]).length() < 1e-9);
        }
    }

    #[test]
    fn otsu_splits_two_clusters() {
        let t = otsu(&[10.0, 12.0, 11.0, 200.0, 210.0, 190.0, 205.0]).unwrap();
        assert!(t > 12.0 && t < 190.0);
        assert!(otsu(&[5.0, 5.0]).is_none());
    }
}
