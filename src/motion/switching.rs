//! When the switching mass of [`RoboFlagModel`](super::RoboFlagModel) switches inside a step:
//! the Poisson process of retargeting, rate lambda, seen over one step of tau seconds (the grid
//! does not carry the switch times, so a step replaces them by means).
//!
//! Why the switch moves E[s | s < tau] on the old heading: switching at the start of the step
//! and moving the whole step on the new heading biases the prediction ahead of the true
//! dynamics; moving first for the mean time of the first jump given that there is one, then for
//! the rest of the step on the new heading, keeps the mean travelled on each heading right
//! (docs/MODEL.md, "The RoboFlag model").

/// How the switch times inside a step are modelled (the grid does not carry them).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SwitchTiming {
    /// docs/MODEL.md's rule: all switching mass, p_s = 1 - exp(-lambda*tau), switches once, at
    /// s = E[s | s < tau] ([`mean_switch_time`]).
    Mean,
    /// Closer to the Poisson process: the mass that jumps exactly once,
    /// lambda*tau*exp(-lambda*tau), switches at `nodes` equally spaced times (given one jump, its
    /// time is uniform over the step); the mass that jumps twice or more switches twice, at the
    /// mean first and last jump times given two or more ([`mean_first_of_several`]), with a
    /// leg on a heading from h between them.
    Refined {
        /// Switch times for the once-switching mass (at least 1).
        nodes: usize,
    },
}

/// One way through a step for part of the mass: move `legs[0]` seconds on the old heading, then
/// for each further leg (of `count`) take a new heading from h(theta | x, y) where it is and
/// move that long.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct SwitchPath {
    /// The share of the belief's mass that takes this path.
    pub(super) weight: f64,
    /// The legs' durations (s); the first `count` are used.
    pub(super) legs: [f64; 3],
    pub(super) count: usize,
}

/// The switching mass's paths through a step of `tau` under `timing` (its `nodes` at least 1),
/// for retargeting at `rate` (1/s), into `paths`; their weights sum to p_s.
pub(super) fn switch_paths(rate: f64, timing: SwitchTiming, tau: f64, paths: &mut Vec<SwitchPath>) {
    paths.clear();
    let x = rate * tau;
    if x <= 0.0 {
        return;
    }
    match timing {
        SwitchTiming::Mean => {
            let s = mean_switch_time(rate, tau);
            paths.push(SwitchPath {
                weight: switch_probability(rate, tau),
                legs: [s, tau - s, 0.0],
                count: 2,
            });
        }
        SwitchTiming::Refined { nodes } => {
            // P(N = 1) = x e^-x; P(N >= 2) = 1 - e^-x (1 + x), the latter from the series
            // x^2/2 - x^3/3 + x^4/8 - x^5/30 when x is small (the closed form cancels).
            let once = x * (-x).exp();
            let more = if x < 1e-3 {
                x * x * (0.5 - x / 3.0 + x * x / 8.0)
            } else {
                -(-x).exp_m1() - once
            };
            for j in 0..nodes {
                let s = tau * (j as f64 + 0.5) / nodes as f64;
                paths.push(SwitchPath {
                    weight: once / nodes as f64,
                    legs: [s, tau - s, 0.0],
                    count: 2,
                });
            }
            // By time reversal the last jump is as far from the end as the first from the
            // start.
            let first = mean_first_of_several(rate, tau);
            paths.push(SwitchPath {
                weight: more,
                legs: [first, tau - 2.0 * first, first],
                count: 3,
            });
        }
    }
}

/// Probability that a Poisson process of `rate` (1/s) jumps within `tau` seconds:
/// p_s = 1 - exp(-rate * tau).
pub fn switch_probability(rate: f64, tau: f64) -> f64 {
    -(-rate * tau).exp_m1()
}

/// E[s | s < tau] (s): the mean time of the first jump of a Poisson process of `rate` (1/s),
/// given that it falls inside a step of `tau` seconds.
///
/// With s ~ Exp(rate) truncated to [0, tau):
/// E[s | s < tau] = int_0^tau s rate e^(-rate s) ds / (1 - e^(-rate tau))
///                = 1/rate - tau e^(-rate tau) / (1 - e^(-rate tau)),
/// which tends to tau/2 (uniform) as rate*tau -> 0; below 1e-4 the series
/// tau/2 - rate tau^2/12 is used instead of the cancelling closed form.
pub fn mean_switch_time(rate: f64, tau: f64) -> f64 {
    let x = rate * tau;
    if x < 1e-4 {
        tau * (0.5 - x / 12.0)
    } else {
        1.0 / rate - tau * (-x).exp() / -(-x).exp_m1()
    }
}

/// E[s_1 | N >= 2] (s): the mean first jump time of a Poisson process of `rate` (1/s) inside a
/// step of `tau` seconds, given at least two jumps in it.
///
/// Given N = n jumps they are n uniform points, so E[s_1 | N = n] = tau / (n + 1). With
/// x = rate*tau and P(N = n) = e^-x x^n / n!, sum_n P(n) / (n + 1) = (1 - e^-x) / x, hence
/// E[s_1 | N >= 2] = tau ((1 - e^-x)/x - e^-x (1 + x/2)) / (1 - e^-x (1 + x)),
/// which tends to tau/3 (the smaller of two uniform points) as x -> 0; below x = 1e-3 the
/// series tau (1/3 - x/36) replaces the cancelling closed form.
pub fn mean_first_of_several(rate: f64, tau: f64) -> f64 {
    let x = rate * tau;
    if x < 1e-3 {
        return tau * (1.0 / 3.0 - x / 36.0);
    }
    let e = (-x).exp();
    let num = -(-x).exp_m1() / x - e * (1.0 + 0.5 * x);
    let den = -(-x).exp_m1() - x * e;
    tau * num / den
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Simpson's rule over [0, tau] with `n` (even) intervals.
    fn simpson(f: impl Fn(f64) -> f64, tau: f64, n: usize) -> f64 {
        let h = tau / n as f64;
        let sum: f64 = (0..=n)
            .map(|i| {
                let w = if i == 0 || i == n {
                    1.0
                } else if i % 2 == 1 {
                    4.0
                } else {
                    2.0
                };
                w * f(i as f64 * h)
            })
            .sum();
        sum * h / 3.0
    }

    #[test]
    fn mean_switch_time_matches_the_closed_form_worked_by_hand() {
        // lambda = 1.6/s, tau = 0.5 s: e^-0.8 = 0.449329, 1 - e^-0.8 = 0.550671,
        // 1/1.6 - 0.5 * 0.449329 / 0.550671 = 0.625 - 0.407983 = 0.217017 s.
        assert!((mean_switch_time(1.6, 0.5) - 0.217017).abs() < 1e-6);
        // lambda = 1, tau = 1: 1 - 0.367879 / 0.632121 = 0.418023 s.
        assert!((mean_switch_time(1.0, 1.0) - 0.418023).abs() < 1e-6);
        // Rare switching: uniform inside the step; the series and the closed form agree at
        // the branch point.
        assert!((mean_switch_time(1e-9, 0.5) - 0.25).abs() < 1e-9);
        let (below, above) = (
            mean_switch_time(0.999_999e-4, 1.0),
            mean_switch_time(1.000_001e-4, 1.0),
        );
        assert!((below - above).abs() < 1e-10);
        // Against a numerical integral (Simpson, 2000 intervals) of s rate e^(-rate s).
        for (rate, tau) in [(0.3, 0.5), (1.6, 0.2), (5.0, 1.0)] {
            let integral = simpson(|s| s * rate * (-rate * s).exp(), tau, 2000);
            let expected = integral / switch_probability(rate, tau);
            assert!((mean_switch_time(rate, tau) - expected).abs() < 1e-10);
        }
    }

    #[test]
    fn mean_first_of_several_matches_the_poisson_series() {
        // x = 0.8, tau = 0.5: ((0.688339 - 0.629061) / 0.191208) * 0.5 = 0.155010 s.
        assert!((mean_first_of_several(1.6, 0.5) - 0.155010).abs() < 1e-6);
        // Two uniform points in the limit: the smaller is tau/3 on average.
        assert!((mean_first_of_several(1e-9, 0.6) - 0.2).abs() < 1e-9);
        for (rate, tau) in [(0.02, 0.5), (1.6, 0.5), (6.0, 0.5)] {
            let x: f64 = rate * tau;
            let (mut p, mut num, mut den) = ((-x).exp() * x, 0.0, 0.0);
            for n in 2..80 {
                p *= x / n as f64;
                num += p * tau / (n as f64 + 1.0);
                den += p;
            }
            assert!((mean_first_of_several(rate, tau) - num / den).abs() < 1e-9);
        }
    }

    #[test]
    fn refined_paths_weigh_the_poisson_counts() {
        let mut paths = Vec::new();
        switch_paths(1.6, SwitchTiming::Refined { nodes: 2 }, 0.5, &mut paths);
        let weights: Vec<f64> = paths.iter().map(|p| p.weight).collect();
        // P(N = 1) = 0.8 e^-0.8 = 0.359463, split over two nodes; P(N >= 2) = 0.191208.
        assert!((weights[0] - 0.179732).abs() < 1e-6 && (weights[1] - weights[0]).abs() < 1e-15);
        assert!((weights[2] - 0.191208).abs() < 1e-6);
        assert!((weights.iter().sum::<f64>() - switch_probability(1.6, 0.5)).abs() < 1e-15);
        assert_eq!(paths[0].legs[..2], [0.125, 0.375]);
        assert_eq!(paths[1].legs[..2], [0.375, 0.125]);
        let legs: f64 = paths[2].legs.iter().sum();
        assert!((legs - 0.5).abs() < 1e-15 && paths[2].count == 3);
        switch_paths(1.6, SwitchTiming::Mean, 0.5, &mut paths);
        assert_eq!(paths.len(), 1);
        assert!((paths[0].legs[0] - mean_switch_time(1.6, 0.5)).abs() < 1e-15);
    }
}
