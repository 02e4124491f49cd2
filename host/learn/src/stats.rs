//! Small statistics: Wilson intervals for rates, normal intervals for means.

use serde::Serialize;

/// A point estimate with a two-sided 95% confidence interval.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Estimate {
    pub value: f64,
    pub low: f64,
    pub high: f64,
}

/// z for a two-sided 95% interval.
pub const Z95: f64 = 1.959_963_984_540_054;

/// The Wilson score interval for `successes` out of `n` (95%). For `n = 0` the interval is
/// the whole of [0, 1].
pub fn wilson(successes: u64, n: u64) -> Estimate {
    if n == 0 {
        return Estimate {
            value: 0.0,
            low: 0.0,
            high: 1.0,
        };
    }
    let n_f = n as f64;
    let p = successes as f64 / n_f;
    let z2 = Z95 * Z95;
    let denom = 1.0 + z2 / n_f;
    let centre = (p + z2 / (2.0 * n_f)) / denom;
    let half = Z95 * (p * (1.0 - p) / n_f + z2 / (4.0 * n_f * n_f)).sqrt() / denom;
    Estimate {
        value: p,
        low: (centre - half).max(0.0),
        high: (centre + half).min(1.0),
    }
}

/// The mean of `xs` with a normal-approximation 95% interval (sample standard deviation).
pub fn mean_interval(xs: &[f64]) -> Estimate {
    Moments::of(xs).interval()
}

/// A running mean and variance in constant memory: the count, the sum (the mean is
/// `sum / n`, as a plain sum in order gives it) and Welford's sum of squared deviations
/// (stable where `Σx² - n·mean²` cancels).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Moments {
    n: u64,
    sum: f64,
    mean: f64,
    m2: f64,
}

impl Moments {
    /// The moments of `xs`, added in order.
    pub fn of(xs: &[f64]) -> Self {
        let mut m = Moments::default();
        xs.iter().for_each(|&x| m.add(x));
        m
    }

    pub fn add(&mut self, x: f64) {
        self.n += 1;
        self.sum += x;
        let d = x - self.mean;
        self.mean += d / self.n as f64;
        self.m2 += d * (x - self.mean);
    }

    pub fn count(&self) -> u64 {
        self.n
    }

    /// The mean (`sum / n`; 0 for none).
    pub fn mean(&self) -> f64 {
        self.sum / self.n.max(1) as f64
    }

    /// The sample standard deviation (`n - 1` in the denominator; 0 for fewer than two).
    pub fn std_dev(&self) -> f64 {
        match self.n {
            0 | 1 => 0.0,
            n => (self.m2 / (n - 1) as f64).sqrt(),
        }
    }

    /// The mean with a normal-approximation 95% interval; a point for one value, the whole
    /// line for none.
    pub fn interval(&self) -> Estimate {
        let n = self.n;
        if n == 0 {
            return Estimate {
                value: 0.0,
                low: f64::NEG_INFINITY,
                high: f64::INFINITY,
            };
        }
        let mean = self.mean();
        if n == 1 {
            return Estimate {
                value: mean,
                low: mean,
                high: mean,
            };
        }
        let var = self.m2 / (n - 1) as f64;
        let half = Z95 * (var / n as f64).sqrt();
        Estimate {
            value: mean,
            low: mean - half,
            high: mean + half,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wilson_matches_a_hand_computed_case() {
        // 50 of 100: p = 0.5, interval ~ [0.4038, 0.5962].
        let e = wilson(50, 100);
        assert!((e.low - 0.40383).abs() < 1e-4, "{e:?}");
        assert!((e.high - 0.59617).abs() < 1e-4, "{e:?}");
        // 0 of 10 stays inside [0, 1] and is not degenerate.
        let e = wilson(0, 10);
        assert_eq!(e.low, 0.0);
        assert!(e.high > 0.2 && e.high < 0.35, "{e:?}");
    }

    #[test]
    fn mean_interval_of_constant_is_a_point() {
        let e = mean_interval(&[2.0, 2.0, 2.0]);
        assert_eq!((e.value, e.low, e.high), (2.0, 2.0, 2.0));
    }

    #[test]
    fn running_moments_agree_with_the_two_pass_formula() {
        let xs: Vec<f64> = (0..1000)
            .map(|i| ((i * 37 % 101) as f64 - 50.0) / 7.0)
            .collect();
        let n = xs.len() as f64;
        let mean = xs.iter().sum::<f64>() / n;
        let var = xs.iter().map(|x| (x - mean) * (x - mean)).sum::<f64>() / (n - 1.0);
        let half = Z95 * (var / n).sqrt();
        let e = mean_interval(&xs);
        // The mean is the same plain sum in order, bit for bit; the variance within rounding.
        assert_eq!(e.value, mean);
        assert!(
            (e.high - e.value - half).abs() < 1e-12 * half,
            "{e:?} vs {half}"
        );
    }
}
