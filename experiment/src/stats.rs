//! Error statistics of one quantity under one condition: bias (mean signed error), mean
//! absolute error, RMS error, 95th-percentile and worst absolute error, and, for the
//! collision spheres, how often and by how much the estimated sphere crosses the true
//! surface (estimated radius − true radius > 0).

/// The statistics of a set of signed errors (estimate − truth).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ErrorStats {
    /// Subjects with an estimate and a truth.
    pub n: usize,
    /// Subjects with a truth but no estimate (the window never measured the quantity).
    pub missing: usize,
    pub bias: f64,
    pub mae: f64,
    pub rmse: f64,
    /// Standard deviation of the errors around their bias (population).
    pub sd: f64,
    /// 95th percentile of |error| (nearest rank).
    pub p95_abs: f64,
    /// The error of largest magnitude, with its sign.
    pub worst: f64,
    /// The largest signed error (for a sphere: how far the worst one reaches outside).
    pub max: f64,
    /// Fraction of errors > 0 (for a sphere: the sphere reaches outside the body).
    pub positive_rate: f64,
    /// Mean of the positive errors (how far a crossing sphere reaches out), 0 if none.
    pub positive_mean: f64,
    /// Errors above [`FAR_OUTSIDE_MM`] (for a sphere: it reaches that far outside the
    /// body; issue 10 allows none).
    pub far_outside: usize,
}

/// How far outside the true surface a sphere may reach before it counts in
/// [`ErrorStats::far_outside`], mm.
pub const FAR_OUTSIDE_MM: f64 = 10.0;

impl ErrorStats {
    /// Statistics of `errors` (non-finite values are ignored and counted as missing).
    #[must_use]
    pub fn of(errors: &[f64], missing: usize) -> Self {
        let finite: Vec<f64> = errors.iter().copied().filter(|e| e.is_finite()).collect();
        let missing = missing + (errors.len() - finite.len());
        let n = finite.len();
        if n == 0 {
            return Self {
                n,
                missing,
                bias: f64::NAN,
                mae: f64::NAN,
                rmse: f64::NAN,
                sd: f64::NAN,
                p95_abs: f64::NAN,
                worst: f64::NAN,
                max: f64::NAN,
                positive_rate: f64::NAN,
                positive_mean: f64::NAN,
                far_outside: 0,
            };
        }
        let count = n as f64;
        let bias = finite.iter().sum::<f64>() / count;
        let mae = finite.iter().map(|e| e.abs()).sum::<f64>() / count;
        let rmse = (finite.iter().map(|e| e * e).sum::<f64>() / count).sqrt();
        let sd = (finite.iter().map(|e| (e - bias).powi(2)).sum::<f64>() / count).sqrt();
        let mut abs: Vec<f64> = finite.iter().map(|e| e.abs()).collect();
        abs.sort_unstable_by(f64::total_cmp);
        let p95_abs = nearest_rank(&abs, 0.95);
        let worst = finite
            .iter()
            .copied()
            .max_by(|a, b| a.abs().total_cmp(&b.abs()))
            .unwrap_or(f64::NAN);
        let max = finite.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        let positive: Vec<f64> = finite.iter().copied().filter(|&e| e > 0.0).collect();
        let positive_rate = positive.len() as f64 / count;
        let positive_mean = if positive.is_empty() {
            0.0
        } else {
            positive.iter().sum::<f64>() / positive.len() as f64
        };
        Self {
            n,
            missing,
            bias,
            mae,
            rmse,
            sd,
            p95_abs,
            worst,
            max,
            positive_rate,
            positive_mean,
            far_outside: finite.iter().filter(|&&e| e > FAR_OUTSIDE_MM).count(),
        }
    }

    /// Fraction of the subjects with a truth that got an estimate.
    #[must_use]
    pub fn coverage(&self) -> f64 {
        let total = self.n + self.missing;
        if total == 0 {
            f64::NAN
        } else {
            self.n as f64 / total as f64
        }
    }
}

/// The nearest-rank `q` quantile of sorted `values` (NaN when empty).
#[must_use]
pub fn nearest_rank(sorted: &[f64], q: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    let rank = (q * sorted.len() as f64).ceil() as usize;
    sorted[rank.clamp(1, sorted.len()) - 1]
}

/// Mean and population standard deviation of finite `values` (NaN when empty).
#[must_use]
pub fn mean_sd(values: &[f64]) -> (f64, f64) {
    let v: Vec<f64> = values.iter().copied().filter(|x| x.is_finite()).collect();
    if v.is_empty() {
        return (f64::NAN, f64::NAN);
    }
    let mean = v.iter().sum::<f64>() / v.len() as f64;
    let var = v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / v.len() as f64;
    (mean, var.sqrt())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn statistics_of_a_known_set() {
        let s = ErrorStats::of(&[-2.0, 1.0, 3.0, -6.0], 1);
        assert_eq!(s.n, 4);
        assert_eq!(s.missing, 1);
        assert_eq!(s.bias, -1.0);
        assert_eq!(s.mae, 3.0);
        assert!((s.rmse - (50.0f64 / 4.0).sqrt()).abs() < 1e-12);
        assert_eq!(s.worst, -6.0);
        assert_eq!(s.max, 3.0);
        assert_eq!(s.p95_abs, 6.0);
        assert_eq!(s.positive_rate, 0.5);
        assert_eq!(s.positive_mean, 2.0);
        assert_eq!(s.far_outside, 0);
        assert_eq!(ErrorStats::of(&[10.0, 10.5, -30.0, 12.0], 0).far_outside, 2);
        assert!((s.coverage() - 0.8).abs() < 1e-12);
        // sd² = rmse² − bias²
        assert!((s.sd * s.sd - (s.rmse * s.rmse - 1.0)).abs() < 1e-9);
    }

    #[test]
    fn non_finite_errors_count_as_missing() {
        let s = ErrorStats::of(&[1.0, f64::NAN, f64::INFINITY], 0);
        assert_eq!((s.n, s.missing), (1, 2));
        let empty = ErrorStats::of(&[], 3);
        assert!(empty.bias.is_nan() && empty.coverage() == 0.0);
    }

    #[test]
    fn nearest_rank_percentile() {
        let v: Vec<f64> = (1..=100).map(f64::from).collect();
        assert_eq!(nearest_rank(&v, 0.95), 95.0);
        assert_eq!(nearest_rank(&v[..10], 0.95), 10.0);
        assert_eq!(nearest_rank(&[7.0], 0.95), 7.0);
        assert!(nearest_rank(&[], 0.5).is_nan());
    }

    #[test]
    fn spheres_that_never_cross_have_zero_crossing() {
        let s = ErrorStats::of(&[-5.0, -1.0, 0.0], 0);
        assert_eq!(s.positive_rate, 0.0);
        assert_eq!(s.positive_mean, 0.0);
    }
}
