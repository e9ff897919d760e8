//! The element-wise activations of the trainer's kernels (`tanh`, `sigmoid`, and the
//! `exp` beneath them): the workspace's one definition in [`portpilot_protocol::mathf`],
//! which the onboard network uses too. Invariant: the trainer and the onboard network
//! evaluate bit-identical nonlinearities, so trainer/onboard parity is a matter of
//! summation order only.
//!
//! They are branch-free straight-line arithmetic that vectorises in the element-wise
//! loops of a minibatch forward and backward (~1 M activations), where a libm
//! `f32::tanh` (~15 ns, ~30 ns inside the cell loop) would cost several times all of the
//! matrix products. Accuracy against `f64`: `exp` relative error < 3e-7, `tanh` and
//! `sigmoid` absolute error < 3e-7 — far inside the 1e-5 parity budget.

pub(crate) use portpilot_protocol::mathf::{sigmoid, tanh};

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

    #[test]
    fn tanh_and_sigmoid_are_accurate() {
        let (mut wt, mut ws) = (0.0f64, 0.0f64);
        for x in (-200_000..=200_000).map(|k| k as f32 * 1e-4) {
            wt = worse(wt, (f64::from(tanh(x)) - f64::from(x).tanh()).abs());
            let s = 1.0 / (1.0 + (-f64::from(x)).exp());
            ws = worse(ws, (f64::from(sigmoid(x)) - s).abs());
        }
        assert!(wt < 3e-7, "tanh abs error {wt}");
        assert!(ws < 3e-7, "sigmoid abs error {ws}");
        assert_eq!((tanh(100.0), tanh(-100.0)), (1.0, -1.0));
        assert!(sigmoid(1000.0) == 1.0 && sigmoid(-1000.0) < 1e-37);
        assert!(tanh(f32::NAN).is_nan() && sigmoid(f32::NAN).is_nan());
    }
}
