//! Multi-seed statistics (rliable-style): mean, sample std, interquartile mean and a
//! deterministic percentile-bootstrap 95% CI of the IQM.

use crate::base::seed::{stream, Component};

/// Summary of one metric over seeds.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Summary {
    /// Number of values.
    pub n: usize,
    /// Arithmetic mean.
    pub mean: f64,
    /// Sample standard deviation (n − 1 denominator; 0 for n = 1).
    pub std: f64,
    /// Interquartile mean.
    pub iqm: f64,
    /// Lower end of the bootstrap 95% CI of the IQM.
    pub ci_lo: f64,
    /// Upper end of the bootstrap 95% CI of the IQM.
    pub ci_hi: f64,
}

/// Mean of `xs` (NaN for an empty slice), summed in order.
pub fn mean(xs: &[f64]) -> f64 {
    if xs.is_empty() {
        return f64::NAN;
    }
    xs.iter().sum::<f64>() / xs.len() as f64
}

/// Sample standard deviation (n − 1); 0 for one value, NaN for none.
pub fn std(xs: &[f64]) -> f64 {
    match xs.len() {
        0 => f64::NAN,
        1 => 0.0,
        n => {
            let m = mean(xs);
            (xs.iter().map(|x| (x - m) * (x - m)).sum::<f64>() / (n - 1) as f64).sqrt()
        }
    }
}

/// Interquartile mean: the mean of the middle 50% of the sorted values, with fractional
/// weights at the cut points (as rliable / scipy `trim_mean(0.25)` generalised to any n).
pub fn iqm(xs: &[f64]) -> f64 {
    let n = xs.len();
    if n == 0 {
        return f64::NAN;
    }
    let mut v = xs.to_vec();
    v.sort_by(f64::total_cmp);
    let (lo, hi) = (0.25 * n as f64, 0.75 * n as f64);
    let mut acc = 0.0;
    for (i, x) in v.iter().enumerate() {
        let (a, b) = (i as f64, i as f64 + 1.0);
        let w = (b.min(hi) - a.max(lo)).max(0.0);
        acc += w * x;
    }
    acc / (hi - lo)
}

/// z of a two-sided 95% normal interval (the 0.975 quantile).
pub const Z95: f64 = 1.959963984540054;

/// Wilson score 95% interval of a binomial rate: `k` successes of `n` trials, as
/// `(lo, hi)` within [0, 1] (exactly 0 at k = 0 and 1 at k = n; (0, 1) for n = 0). Wilson (1927);
/// unlike the normal interval it is not degenerate at 0 or n successes.
pub fn wilson(k: u64, n: u64) -> (f64, f64) {
    if n == 0 {
        return (0.0, 1.0);
    }
    let nf = n as f64;
    let p = k as f64 / nf;
    let z2 = Z95 * Z95;
    let denom = 1.0 + z2 / nf;
    let centre = p + z2 / (2.0 * nf);
    let half = Z95 * (p * (1.0 - p) / nf + z2 / (4.0 * nf * nf)).sqrt();
    let lo = if k == 0 {
        0.0
    } else {
        ((centre - half) / denom).max(0.0)
    };
    let hi = if k >= n {
        1.0
    } else {
        ((centre + half) / denom).min(1.0)
    };
    (lo, hi)
}

/// Number of bootstrap resamples.
pub const BOOTSTRAP_RESAMPLES: usize = 2000;

/// Summary with a percentile-bootstrap 95% CI of the IQM, resampled with replacement from
/// the `Component::Bootstrap` stream of `key` (so the CI is deterministic per metric).
pub fn summarize(xs: &[f64], key: u64) -> Summary {
    let n = xs.len();
    let (mean, std, iqm_v) = (mean(xs), std(xs), iqm(xs));
    if n == 0 {
        return Summary {
            n,
            mean,
            std,
            iqm: iqm_v,
            ci_lo: f64::NAN,
            ci_hi: f64::NAN,
        };
    }
    let mut s = stream(key, Component::Bootstrap, 0, 0);
    let mut boots = Vec::with_capacity(BOOTSTRAP_RESAMPLES);
    let mut sample = vec![0.0; n];
    for _ in 0..BOOTSTRAP_RESAMPLES {
        for x in sample.iter_mut() {
            *x = xs[s.below(n as u64) as usize];
        }
        boots.push(iqm(&sample));
    }
    boots.sort_by(f64::total_cmp);
    let q = |p: f64| boots[((p * (BOOTSTRAP_RESAMPLES - 1) as f64).round()) as usize];
    Summary {
        n,
        mean,
        std,
        iqm: iqm_v,
        ci_lo: q(0.025),
        ci_hi: q(0.975),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hand_computed_values() {
        assert_eq!(mean(&[1.0, 2.0, 6.0]), 3.0);
        assert!((std(&[1.0, 2.0, 6.0]) - 7.0f64.sqrt()).abs() < 1e-15);
        // n = 4: middle two values.
        assert_eq!(iqm(&[10.0, 1.0, 3.0, 2.0]), 2.5);
        // n = 5: cut at 1.25 and 3.75 -> 0.75·x1 + x2 + 0.75·x3 over 2.5 (sorted 1..5).
        assert!(
            (iqm(&[5.0, 4.0, 3.0, 2.0, 1.0]) - (0.75 * 2.0 + 3.0 + 0.75 * 4.0) / 2.5).abs() < 1e-15
        );
        assert_eq!(iqm(&[7.0]), 7.0);
        let s = summarize(&[1.0, 2.0, 3.0, 4.0, 100.0], 1);
        assert!(s.ci_lo <= s.iqm && s.iqm <= s.ci_hi, "{s:?}");
        assert!(s.ci_hi < 100.0);
        assert_eq!(
            s,
            summarize(&[1.0, 2.0, 3.0, 4.0, 100.0], 1),
            "deterministic"
        );
        // Wilson: 475 of 500 (a finish rate of 0.95) -> [0.927, 0.966]; 25 of 500 -> [0.034, 0.073].
        let r3 = |(a, b): (f64, f64)| ((a * 1e3).round() / 1e3, (b * 1e3).round() / 1e3);
        assert_eq!(r3(wilson(475, 500)), (0.927, 0.966));
        assert_eq!(r3(wilson(25, 500)), (0.034, 0.073));
        assert_eq!(wilson(0, 20).0, 0.0);
        assert_eq!(wilson(20, 20).1, 1.0);
        assert_eq!(r3(wilson(0, 20)), (0.0, 0.161));
        assert_eq!(wilson(0, 0), (0.0, 1.0));
        let c = summarize(&[3.0, 3.0, 3.0], 9);
        assert_eq!((c.ci_lo, c.ci_hi, c.std), (3.0, 3.0, 0.0));
    }
}
