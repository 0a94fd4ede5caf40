//! The linear probe of the health report: a least-squares map from latents
//! to one true quantity, scored on rows it was not fitted on.

/// Held-out R² of a least-squares linear map (with intercept) from the rows
/// of `x` (`dim` wide) to `y`: fitted on the even rows, scored on the odd.
pub fn probe_r2(x: &[f32], dim: usize, y: &[f64]) -> f64 {
    let p = dim + 1;
    let row = |i: usize| -> Vec<f64> {
        let mut r: Vec<f64> = x[i * dim..(i + 1) * dim]
            .iter()
            .map(|&v| f64::from(v))
            .collect();
        r.push(1.0);
        r
    };
    // Normal equations with a tiny ridge, solved by Gaussian elimination.
    let mut a = vec![0.0f64; p * p];
    let mut b = vec![0.0f64; p];
    for i in (0..y.len()).step_by(2) {
        let r = row(i);
        for j in 0..p {
            b[j] += r[j] * y[i];
            for k in 0..p {
                a[j * p + k] += r[j] * r[k];
            }
        }
    }
    for j in 0..p {
        a[j * p + j] += 1e-6;
    }
    let Some(w) = solve(&mut a, &mut b, p) else {
        return f64::NAN;
    };
    let test: Vec<usize> = (1..y.len()).step_by(2).collect();
    let mean = test.iter().map(|&i| y[i]).sum::<f64>() / test.len().max(1) as f64;
    let (mut ss_res, mut ss_tot) = (0.0, 0.0);
    for &i in &test {
        let pred: f64 = row(i).iter().zip(&w).map(|(a, b)| a * b).sum();
        ss_res += (y[i] - pred).powi(2);
        ss_tot += (y[i] - mean).powi(2);
    }
    if ss_tot <= 0.0 {
        return f64::NAN;
    }
    1.0 - ss_res / ss_tot
}

/// Solves `a w = b` (`p x p`, row-major) in place; `None` if singular.
fn solve(a: &mut [f64], b: &mut [f64], p: usize) -> Option<Vec<f64>> {
    for col in 0..p {
        let pivot =
            (col..p).max_by(|&i, &j| a[i * p + col].abs().total_cmp(&a[j * p + col].abs()))?;
        if a[pivot * p + col].abs() < 1e-12 {
            return None;
        }
        for k in 0..p {
            a.swap(col * p + k, pivot * p + k);
        }
        b.swap(col, pivot);
        for i in col + 1..p {
            let f = a[i * p + col] / a[col * p + col];
            for k in col..p {
                a[i * p + k] -= f * a[col * p + k];
            }
            b[i] -= f * b[col];
        }
    }
    let mut w = vec![0.0; p];
    for i in (0..p).rev() {
        let s: f64 = (i + 1..p).map(|k| a[i * p + k] * w[k]).sum();
        w[i] = (b[i] - s) / a[i * p + i];
    }
    Some(w)
}
