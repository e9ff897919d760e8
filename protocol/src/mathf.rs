//! The activation functions of the policy network — `exp`, `tanh`, `sigmoid` in `f32` —
//! defined once for both implementations of the network (the trainer's batched forward
//! and the onboard single step). Invariant: these are the only activations of the
//! policy network in the workspace, so the two implementations differ only in the order
//! of their sums, never in their nonlinearities.
//!
//! Each function is straight-line IEEE arithmetic (no table, no libm call, no branch:
//! the one `if` is a select), so a loop over them vectorises, and a vector lane computes
//! bit for bit what the scalar code computes: results depend on the input only, not on
//! the vector width, the target or the thread. `f32::exp` / `f32::tanh` are opaque libm
//! calls the compiler cannot vectorise (~15..20 ns per `tanh` alone, several times the
//! cost of a whole 8-wide polynomial evaluation).
//!
//! Accuracy against `f64` (tests below): `exp` relative error < 3e-7 over its whole
//! clamped range (measured ~1.2e-7); `tanh` and `sigmoid` absolute error < 3e-7 (measured
//! ~1e-7), and `tanh` relative error < 3e-7 near 0. `NaN` propagates through all three.

/// `e^y`: Cody-Waite reduction `y = n ln 2 + r`, `|r| <= ln 2 / 2`, a degree-7 Taylor
/// polynomial of `e^r` (truncation < 6e-9 relative), and `2^n` built in the exponent
/// bits. Arguments are clamped to `[-87, 87]` (results `1.6e-38 ..= 6.1e37`, both
/// normal), so the result is never `0` or `inf`; `NaN` gives `NaN`.
#[inline(always)]
pub fn exp(y: f32) -> f32 {
    const LOG2_E: f32 = core::f32::consts::LOG2_E;
    // ln 2 split so that n * LN2_HI is exact for |n| < 2^9.
    const LN2_HI: f32 = 0.693_359_4;
    const LN2_LO: f32 = -2.121_944_4e-4;
    // 1.5 * 2^23: adding it rounds to an integer and leaves the integer in the low bits.
    const MAGIC: f32 = 12_582_912.0;
    // clamp (unlike min/max) keeps a NaN.
    let y = y.clamp(-87.0, 87.0);
    let shifted = y * LOG2_E + MAGIC;
    let n = shifted - MAGIC;
    // |n| <= 126 for clamped arguments; wrapping keeps a NaN argument panic-free too.
    let k = shifted.to_bits().wrapping_sub(MAGIC.to_bits()) as i32;
    let r = (y - n * LN2_HI) - n * LN2_LO;
    // Estrin's scheme: shorter dependency chains than Horner, same terms.
    let r2 = r * r;
    let p01 = 1.0 + r;
    let p23 = 0.5 + r * (1.0 / 6.0);
    let p45 = 1.0 / 24.0 + r * (1.0 / 120.0);
    let p67 = 1.0 / 720.0 + r * (1.0 / 5040.0);
    let p = p01 + r2 * (p23 + r2 * (p45 + r2 * p67));
    let scale = f32::from_bits((k.wrapping_add(127) as u32) << 23);
    p * scale
}

/// `tanh(x)`: the odd Taylor series below `|x| = 1/8` (where `1 - 2 / (e^{2x} + 1)`
/// would cancel), else `sign(x) (1 - 2 / (e^{2|x|} + 1))`; exactly `±1` from
/// `|x| ~ 9` on; `tanh(±0) = ±0`.
#[inline(always)]
pub fn tanh(x: f32) -> f32 {
    // clamp (unlike min) keeps a NaN, so NaN propagates.
    let ax = x.abs().clamp(0.0, 10.0);
    let x2 = x * x;
    // x - x^3/3 + 2x^5/15 - 17x^7/315; next term < 2e-10 at |x| = 1/8.
    let small = x * (1.0 + x2 * (-1.0 / 3.0 + x2 * (2.0 / 15.0 - x2 * (17.0 / 315.0))));
    let large = (1.0 - 2.0 / (exp(2.0 * ax) + 1.0)).copysign(x);
    if ax < 0.125 { small } else { large }
}

/// `1 / (1 + e^{-x})`: exactly `1` for `x >= ~17`, `>= 1.6e-38` (never `0`) for very
/// negative `x`.
#[inline(always)]
pub fn sigmoid(x: f32) -> f32 {
    1.0 / (1.0 + exp(-x))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The larger of two errors, and NaN if either is: `f64::max` drops a NaN, so a NaN
    /// result would read as an error of 0 and pass the check.
    fn worse(worst: f64, err: f64) -> f64 {
        if err.is_nan() || err > worst {
            err
        } else {
            worst
        }
    }

    /// Issue 19, item 5: the accuracy checks took their maximum with `f64::max`, which
    /// drops NaN, so a NaN result read as an error of 0. The maximum they take now keeps
    /// it, and the check fails.
    #[test]
    fn a_nan_error_fails_the_accuracy_checks() {
        let passes = |w: f64| w < 3e-7;
        let w = [1e-9, f64::NAN, 2e-9].into_iter().fold(0.0, worse);
        assert!(w.is_nan() && !passes(w));
        assert!(worse(f64::NAN, 1.0).is_nan(), "NaN stays");
        assert!(!passes(worse(0.0, f64::INFINITY)));
        assert_eq!(worse(1e-9, 2e-9), 2e-9);
        assert_eq!([1e-9, 2e-9].into_iter().fold(0.0, f64::max), 2e-9);
        assert_eq!(
            [f64::NAN, 2e-9].into_iter().fold(0.0, f64::max),
            2e-9,
            "what went wrong"
        );
    }

    fn grid() -> impl Iterator<Item = f32> {
        let dense = (-200_000..=200_000).map(|k| k as f32 * 1e-4);
        let wide = (-1000..=1000).map(|k| k as f32 * 0.1);
        let tiny = (-50..=50).map(|k| k as f32 * 1e-7);
        dense
            .chain(wide)
            .chain(tiny)
            .chain([f32::MIN_POSITIVE, -0.0, 0.0])
    }

    #[test]
    fn exp_is_accurate_to_a_few_ulp() {
        let mut worst = 0.0f64;
        for y in (-870_000..=870_000).map(|k| k as f32 * 1e-4) {
            let want = f64::from(y).exp();
            worst = worse(worst, ((f64::from(exp(y)) - want) / want).abs());
        }
        println!("exp rel {worst:.2e}");
        assert!(worst < 3e-7, "exp relative error {worst}");
        assert_eq!(exp(0.0), 1.0);
        assert!(exp(-1000.0) > 0.0 && exp(1000.0).is_finite());
        assert!(exp(f32::NAN).is_nan());
        assert!(exp(f32::NEG_INFINITY) > 0.0 && exp(f32::INFINITY).is_finite());
    }

    #[test]
    fn tanh_and_sigmoid_are_accurate() {
        let (mut wt, mut ws, mut wt_rel_small) = (0.0f64, 0.0f64, 0.0f64);
        for x in grid() {
            let t = f64::from(x).tanh();
            wt = worse(wt, (f64::from(tanh(x)) - t).abs());
            if x != 0.0 && x.abs() < 0.125 {
                wt_rel_small = worse(wt_rel_small, ((f64::from(tanh(x)) - t) / t).abs());
            }
            let s = 1.0 / (1.0 + (-f64::from(x)).exp());
            ws = worse(ws, (f64::from(sigmoid(x)) - s).abs());
        }
        println!("tanh abs {wt:.2e}, tanh rel near 0 {wt_rel_small:.2e}, sigmoid abs {ws:.2e}");
        assert!(wt < 3e-7, "tanh abs error {wt}");
        assert!(
            wt_rel_small < 3e-7,
            "tanh relative error near 0 {wt_rel_small}"
        );
        assert!(ws < 3e-7, "sigmoid abs error {ws}");
    }

    #[test]
    fn limits_signs_and_nan() {
        assert_eq!((tanh(100.0), tanh(-100.0)), (1.0, -1.0));
        assert_eq!((tanh(f32::INFINITY), tanh(f32::NEG_INFINITY)), (1.0, -1.0));
        assert_eq!(tanh(0.0).to_bits(), 0.0f32.to_bits());
        assert_eq!(tanh(-0.0).to_bits(), (-0.0f32).to_bits());
        assert!(sigmoid(1000.0) == 1.0 && sigmoid(-1000.0) < 1e-37);
        assert!(sigmoid(-1000.0) >= 0.0);
        assert!(tanh(f32::NAN).is_nan() && sigmoid(f32::NAN).is_nan());
        // Odd and symmetric exactly, not just approximately.
        for x in (1..=2000).map(|k| k as f32 * 0.01) {
            assert_eq!(tanh(-x).to_bits(), (-tanh(x)).to_bits(), "tanh({x})");
            assert!(
                (sigmoid(x) + sigmoid(-x) - 1.0).abs() < 2e-7,
                "sigmoid({x})"
            );
        }
    }

    #[test]
    fn monotone_on_a_fine_grid() {
        let (mut pt, mut ps) = (tanh(-12.0), sigmoid(-30.0));
        for x in (-300_000..=300_000).map(|k| k as f32 * 1e-4) {
            let (t, s) = (tanh(x.clamp(-12.0, 12.0)), sigmoid(x));
            assert!(t >= pt, "tanh not monotone at {x}");
            assert!(s >= ps, "sigmoid not monotone at {x}");
            (pt, ps) = (t, s);
        }
    }
}
