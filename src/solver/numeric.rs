//! Central-difference Jacobians of any factor, for checking analytic ones.

use super::factor::Factor;
use super::variable::Value;
use nalgebra::DMatrix;

/// Numeric Jacobians `(r(x ⊞ +h e_k) - r(x ⊞ -h e_k)) / 2h` per key; `None` when the factor
/// rejects the values.
pub fn numeric_jacobians(
    factor: &dyn Factor,
    values: &[Value],
    h: f64,
) -> Option<Vec<DMatrix<f64>>> {
    let mut out = Vec::with_capacity(values.len());
    for (k, v) in values.iter().enumerate() {
        let mut j = DMatrix::zeros(factor.dim(), v.dim());
        for c in 0..v.dim() {
            let mut d = vec![0.0; v.dim()];
            let eval = |d: &[f64]| {
                let mut vals: Vec<Value> = values.to_vec();
                if let Some(slot) = vals.get_mut(k) {
                    *slot = v.retract(d);
                }
                let refs: Vec<&Value> = vals.iter().collect();
                factor.residual(&refs)
            };
            d[c] = h;
            let plus = eval(&d)?;
            d[c] = -h;
            let minus = eval(&d)?;
            j.set_column(c, &((plus - minus) / (2.0 * h)));
        }
        out.push(j);
    }
    Some(out)
}

/// Largest absolute difference between analytic and numeric Jacobians, relative to
/// `max(1, |J|_max)` of each block; `None` when the factor rejects the values.
pub fn check_jacobians(factor: &dyn Factor, values: &[Value], h: f64) -> Option<f64> {
    let refs: Vec<&Value> = values.iter().collect();
    let lin = factor.linearize(&refs)?;
    let num = numeric_jacobians(factor, values, h)?;
    if lin.jacobians.len() != num.len() {
        return None;
    }
    let mut worst: f64 = 0.0;
    for (a, n) in lin.jacobians.iter().zip(&num) {
        if a.shape() != n.shape() {
            return None;
        }
        let scale = a.amax().max(1.0);
        worst = worst.max((a - n).amax() / scale);
    }
    Some(worst)
}
