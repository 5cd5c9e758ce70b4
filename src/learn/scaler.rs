//! skrl's `RunningStandardScaler`, bit-for-bit in its arithmetic order
//! where that is specified and in a fixed, documented order where it is not.
//!
//! Statistics are f64: `mean = 0`, `var = 1`, `count = 1` initially. An update with a batch of
//! `n` rows computes the batch mean and the **unbiased** batch variance in f64 (two passes, rows
//! summed in index order), then merges them with the parallel-variance formula:
//!
//! ```text
//! delta = m − mean; tot = count + n
//! M2    = var·count + v·n + delta²·count·n/tot
//! mean += delta·n/tot; var = M2/tot; count = tot
//! ```
//!
//! The transforms are f32, as skrl's (`mean.float()`, `sqrt(var.float())`):
//! `normalize(x) = clamp((x − mean) / (sqrt(var) + ε), −clip, clip)` and
//! `inverse(y) = sqrt(var) · clamp(y, −clip, clip) + mean` (no ε).

use serde::{Deserialize, Serialize};

/// skrl's default ε added to the standard deviation (1e-8).
pub const EPSILON: f32 = 1e-8;
/// skrl's default clamp of normalised values (5.0).
pub const CLIP: f32 = 5.0;

/// Running mean/variance of `size` features with skrl's update and transforms.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RunningStandardScaler {
    /// Running mean per feature (f64).
    pub mean: Vec<f64>,
    /// Running (biased, over all seen samples) variance per feature (f64).
    pub var: Vec<f64>,
    /// Number of samples seen plus the initial 1 (f64, as skrl).
    pub count: f64,
}

impl RunningStandardScaler {
    /// A fresh scaler: mean 0, variance 1, count 1.
    pub fn new(size: usize) -> Self {
        RunningStandardScaler {
            mean: vec![0.0; size],
            var: vec![1.0; size],
            count: 1.0,
        }
    }

    /// Number of features.
    pub fn size(&self) -> usize {
        self.mean.len()
    }

    /// Merges the statistics of `x` (`rows × size`, row-major) as skrl's `forward(train=True)`.
    /// Rows are summed in index order in f64. With one row the unbiased variance is NaN in
    /// skrl; here it is taken as 0 (documented divergence; never happens with real batches).
    pub fn update(&mut self, x: &[f32]) {
        let d = self.size();
        assert!(
            d > 0 && x.len().is_multiple_of(d),
            "scaler update: length {} not a multiple of {d}",
            x.len()
        );
        let n = x.len() / d;
        if n == 0 {
            return;
        }
        let mut m = vec![0.0f64; d];
        for row in x.chunks_exact(d) {
            for (mj, &xj) in m.iter_mut().zip(row) {
                *mj += xj as f64;
            }
        }
        let nf = n as f64;
        for mj in m.iter_mut() {
            *mj /= nf;
        }
        let mut v = vec![0.0f64; d];
        for row in x.chunks_exact(d) {
            for ((vj, &xj), &mj) in v.iter_mut().zip(row).zip(&m) {
                let e = xj as f64 - mj;
                *vj += e * e;
            }
        }
        for vj in v.iter_mut() {
            *vj = if n > 1 { *vj / (nf - 1.0) } else { 0.0 };
        }
        self.merge(&m, &v, nf);
    }

    /// Merges a batch given by its mean `m`, unbiased variance `v` and size `n`.
    pub fn merge(&mut self, m: &[f64], v: &[f64], n: f64) {
        let tot = self.count + n;
        for j in 0..self.size() {
            let delta = m[j] - self.mean[j];
            let m2 = self.var[j] * self.count + v[j] * n + delta * delta * self.count * n / tot;
            self.mean[j] += delta * n / tot;
            self.var[j] = m2 / tot;
        }
        self.count = tot;
    }

    /// `out = clamp((x − mean) / (sqrt(var) + ε), −5, 5)` in f32, rows of `size` features.
    pub fn normalize(&self, x: &[f32], out: &mut [f32]) {
        let d = self.size();
        assert_eq!(x.len(), out.len());
        let (mean, den) = self.f32_stats();
        for (xr, or) in x.chunks_exact(d).zip(out.chunks_exact_mut(d)) {
            for j in 0..d {
                or[j] = ((xr[j] - mean[j]) / (den[j] + EPSILON)).clamp(-CLIP, CLIP);
            }
        }
    }

    /// `out = sqrt(var) · clamp(y, −5, 5) + mean` in f32 (skrl's `inverse=True`; no ε).
    pub fn inverse(&self, y: &[f32], out: &mut [f32]) {
        let d = self.size();
        assert_eq!(y.len(), out.len());
        let (mean, sd) = self.f32_stats();
        for (yr, or) in y.chunks_exact(d).zip(out.chunks_exact_mut(d)) {
            for j in 0..d {
                or[j] = sd[j] * yr[j].clamp(-CLIP, CLIP) + mean[j];
            }
        }
    }

    /// The f32 mean and standard deviation the transforms use (`mean.float()`,
    /// `sqrt(var.float())`).
    pub fn f32_stats(&self) -> (Vec<f32>, Vec<f32>) {
        let mean = self.mean.iter().map(|&m| m as f32).collect();
        let sd = self.var.iter().map(|&v| (v as f32).sqrt()).collect();
        (mean, sd)
    }
}
