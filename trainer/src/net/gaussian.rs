//! The policy's diagonal Gaussian `N(mean, exp(log_std)^2)` over the `A` action
//! dimensions: log-density, entropy, their gradients, and sampling.
//!
//! Everything works on one action (`[A]` slices); a minibatch loops over rows.

use rand::{Rng, RngExt};
use rand_distr::StandardNormal;

/// `ln(sqrt(2 pi))`.
pub const LN_SQRT_2PI: f32 = 0.918_938_5;

/// `log N(a; mean, exp(log_std)^2)`, summed over the dimensions:
/// `sum_j -((a_j - mean_j) / std_j)^2 / 2 - log_std_j - ln sqrt(2 pi)`.
pub fn log_prob(a: &[f32], mean: &[f32], log_std: &[f32]) -> f32 {
    a.iter()
        .zip(mean)
        .zip(log_std)
        .map(|((&a, &m), &ls)| {
            let z = (a - m) * (-ls).exp();
            -0.5 * z * z - ls - LN_SQRT_2PI
        })
        .sum()
}

/// Adds `d_lp` times the gradient of [`log_prob`] into `d_mean [A]` and `d_log_std [A]`:
/// `d/d mean_j = (a_j - mean_j) / std_j^2`, `d/d log_std_j = ((a_j - mean_j) / std_j)^2 - 1`.
pub fn log_prob_backward(
    a: &[f32],
    mean: &[f32],
    log_std: &[f32],
    d_lp: f32,
    d_mean: &mut [f32],
    d_log_std: &mut [f32],
) {
    let it = a
        .iter()
        .zip(mean)
        .zip(log_std)
        .zip(d_mean.iter_mut())
        .zip(d_log_std.iter_mut());
    for ((((&a, &m), &ls), dm), dls) in it {
        let inv_std = (-ls).exp();
        let z = (a - m) * inv_std;
        *dm += d_lp * z * inv_std;
        *dls += d_lp * (z * z - 1.0);
    }
}

/// Differential entropy, summed over the dimensions: `sum_j 1/2 + ln sqrt(2 pi) + log_std_j`.
pub fn entropy(log_std: &[f32]) -> f32 {
    log_std.iter().map(|&ls| 0.5 + LN_SQRT_2PI + ls).sum()
}

/// Adds `d_ent` times the gradient of [`entropy`] (1 per dimension) into `d_log_std [A]`.
pub fn entropy_backward(d_ent: f32, d_log_std: &mut [f32]) {
    d_log_std.iter_mut().for_each(|d| *d += d_ent);
}

/// Draws `out [A] = mean + exp(log_std) * eps`, `eps ~ N(0, I)` (unclipped: the
/// environment clips, the log-probability is of the unclipped sample, as in CleanRL).
pub fn sample<R: Rng + ?Sized>(mean: &[f32], log_std: &[f32], rng: &mut R, out: &mut [f32]) {
    for ((o, &m), &ls) in out.iter_mut().zip(mean).zip(log_std) {
        let eps: f32 = rng.sample(StandardNormal);
        *o = m + ls.exp() * eps;
    }
}
