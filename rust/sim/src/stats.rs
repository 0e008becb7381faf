//! Streaming moments and confidence intervals.
//!
//! Each batch of runs is reduced to `(n, mean, M2, M3, M4)` per point by two passes over its
//! lanes, and batches are merged with the pairwise update formulas of Pébay (2008), in a
//! fixed order, so memory does not grow with the number of runs and the result does not
//! depend on the number of threads.

/// Running sums kept by [`Moments::of`].
pub const PARTIALS: usize = 32;

/// The sum of the partial sums, pairwise in a fixed order.
#[inline(always)]
fn total(s: &[f64; PARTIALS]) -> f64 {
    let mut t = *s;
    let mut w = PARTIALS;
    while w > 1 {
        w /= 2;
        for j in 0..w {
            t[j] += t[j + w];
        }
    }
    t[0]
}

/// Count, mean and central moment sums `M_p = Σ (x - mean)^p`, `p = 2, 3, 4`.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Moments {
    pub n: f64,
    pub mean: f64,
    pub m2: f64,
    pub m3: f64,
    pub m4: f64,
}

impl Moments {
    /// The moments of a sample, by two passes. Each pass keeps [`PARTIALS`] running sums,
    /// element `j` into sum `j mod PARTIALS`, added up in a fixed order at the end: the same
    /// input gives the same bits, and the passes vectorise.
    #[inline(always)]
    pub fn of(x: &[f64]) -> Self {
        let n = x.len() as f64;
        if x.is_empty() {
            return Self::default();
        }
        let mut s = [0.0; PARTIALS];
        let chunks = x.chunks_exact(PARTIALS);
        let rest = chunks.remainder();
        for c in chunks {
            for j in 0..PARTIALS {
                s[j] += c[j];
            }
        }
        for (j, v) in rest.iter().enumerate() {
            s[j] += v;
        }
        let mean = total(&s) / n;
        let (mut m2, mut m3, mut m4) = ([0.0; PARTIALS], [0.0; PARTIALS], [0.0; PARTIALS]);
        let mut add = |j: usize, v: f64| {
            let d = v - mean;
            let d2 = d * d;
            m2[j] += d2;
            m3[j] += d2 * d;
            m4[j] += d2 * d2;
        };
        let chunks = x.chunks_exact(PARTIALS);
        for c in chunks {
            for j in 0..PARTIALS {
                add(j, c[j]);
            }
        }
        for (j, v) in rest.iter().enumerate() {
            add(j, *v);
        }
        Self {
            n,
            mean,
            m2: total(&m2),
            m3: total(&m3),
            m4: total(&m4),
        }
    }

    /// The moments of the union of two samples (Pébay 2008, eqs. 2.1, 3.1, 3.2).
    pub fn merge(&self, b: &Self) -> Self {
        let a = self;
        if a.n == 0.0 {
            return *b;
        }
        if b.n == 0.0 {
            return *a;
        }
        let n = a.n + b.n;
        let d = b.mean - a.mean;
        let d2 = d * d;
        let (na, nb) = (a.n, b.n);
        let mean = a.mean + d * nb / n;
        let m2 = a.m2 + b.m2 + d2 * na * nb / n;
        let m3 = a.m3
            + b.m3
            + d2 * d * na * nb * (na - nb) / (n * n)
            + 3.0 * d * (na * b.m2 - nb * a.m2) / n;
        let m4 = a.m4
            + b.m4
            + d2 * d2 * na * nb * (na * na - na * nb + nb * nb) / (n * n * n)
            + 6.0 * d2 * (na * na * b.m2 + nb * nb * a.m2) / (n * n)
            + 4.0 * d * (na * b.m3 - nb * a.m3) / n;
        Self {
            n,
            mean,
            m2,
            m3,
            m4,
        }
    }

    /// The unbiased sample variance `s² = M2 / (n - 1)`.
    pub fn variance(&self) -> f64 {
        if self.n > 1.0 {
            self.m2 / (self.n - 1.0)
        } else {
            0.0
        }
    }
}

/// Two-sided standard normal quantile for a 99% interval.
pub const Z99: f64 = 2.575_829_303_548_901;

/// A confidence interval `[lo, hi]`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Interval {
    pub lo: f64,
    pub hi: f64,
}

impl Interval {
    pub fn contains(&self, x: f64, floor: f64) -> bool {
        x >= self.lo - floor && x <= self.hi + floor
    }
}

/// 99% interval for the mean: `x̄ ± z s / √n`.
pub fn mean_interval(m: &Moments) -> Interval {
    let half = Z99 * (m.variance() / m.n).sqrt();
    Interval {
        lo: m.mean - half,
        hi: m.mean + half,
    }
}

/// 99% interval for the variance, valid for non-Gaussian data: the asymptotic normal
/// interval of `s²` with its standard error estimated from the fourth central moment,
/// `Var(s²) ≈ (μ4 - σ⁴ (n-3)/(n-1)) / n` (e.g. Cho, Cho and Eltinge 2005), clipped at 0.
pub fn variance_interval(m: &Moments) -> Interval {
    let s2 = m.variance();
    if m.n < 4.0 {
        return Interval {
            lo: 0.0,
            hi: f64::INFINITY,
        };
    }
    let mu4 = m.m4 / m.n;
    let var_s2 = ((mu4 - s2 * s2 * (m.n - 3.0) / (m.n - 1.0)) / m.n).max(0.0);
    let half = Z99 * var_s2.sqrt();
    Interval {
        lo: (s2 - half).max(0.0),
        hi: s2 + half,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    proptest! {
        /// Merging the moments of two parts gives the moments of the whole.
        #[test]
        fn merge_equals_whole(a in prop::collection::vec(-50.0f64..50.0, 1..40), b in prop::collection::vec(-5.0f64..80.0, 1..40)) {
            let whole: Vec<f64> = a.iter().chain(&b).copied().collect();
            let w = Moments::of(&whole);
            let m = Moments::of(&a).merge(&Moments::of(&b));
            let scale = whole.iter().fold(1.0f64, |s, x| s.max(x.abs()));
            prop_assert!((w.mean - m.mean).abs() <= 1e-12 * scale);
            prop_assert!((w.m2 - m.m2).abs() <= 1e-10 * scale.powi(2) * w.n);
            prop_assert!((w.m3 - m.m3).abs() <= 1e-9 * scale.powi(3) * w.n);
            prop_assert!((w.m4 - m.m4).abs() <= 1e-9 * scale.powi(4) * w.n);
        }
    }

    /// On data with known distribution the 99% intervals cover the truth about 99% of the
    /// time: exponential data (skewed, kurtosis 9), 2000 samples, 1000 repetitions. The
    /// count of misses is binomial(1000, 0.01) under a valid interval: mean 10, and more
    /// than 30 misses has probability below 1e-7. A Gaussian-theory variance interval
    /// (chi-square) would miss about 25% of the time here.
    #[test]
    fn intervals_cover_on_skewed_data() {
        let mut state = 12345u64;
        let mut next = || {
            state = state
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((state >> 11) as f64 + 0.5) / (1u64 << 53) as f64
        };
        let (mut mean_miss, mut var_miss) = (0, 0);
        for _ in 0..1000 {
            let x: Vec<f64> = (0..2000).map(|_| -next().ln()).collect(); // Exp(1): mean 1, var 1
            let m = Moments::of(&x);
            if !mean_interval(&m).contains(1.0, 0.0) {
                mean_miss += 1;
            }
            if !variance_interval(&m).contains(1.0, 0.0) {
                var_miss += 1;
            }
        }
        assert!(mean_miss <= 30, "{mean_miss}");
        assert!(var_miss <= 30, "{var_miss}");
        // And the intervals are not vacuous: some misses happen.
        assert!(mean_miss >= 1 && var_miss >= 1, "{mean_miss} {var_miss}");
    }
}
