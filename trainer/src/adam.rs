//! Adam over the flat parameter arena, and global gradient-norm clipping.
//!
//! Same arithmetic as `torch.optim.Adam` (which CleanRL's PPO uses, with `eps = 1e-5`)
//! and `torch.nn.utils.clip_grad_norm_`. The state is plain data (`Vec<f32>` moments in
//! the arena's layout and a step counter) so checkpoints can store it as is.

/// Adam's hyperparameters (the learning rate is passed per step: PPO anneals it).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AdamConfig {
    /// First-moment decay, default 0.9.
    pub beta1: f32,
    /// Second-moment decay, default 0.999.
    pub beta2: f32,
    /// Added to `sqrt(v_hat)`, default 1e-5 (CleanRL's PPO; PyTorch's default is 1e-8).
    pub eps: f32,
}

impl Default for AdamConfig {
    fn default() -> Self {
        Self {
            beta1: 0.9,
            beta2: 0.999,
            eps: 1e-5,
        }
    }
}

/// Adam's state: moments in the parameter arena's layout, and the number of steps taken.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct AdamState {
    /// First moments `m`, one per parameter.
    pub m: Vec<f32>,
    /// Second moments `v`, one per parameter.
    pub v: Vec<f32>,
    /// Steps taken so far (`t` of the bias correction).
    pub step: u64,
}

/// The Adam optimiser.
#[derive(Debug, Clone, PartialEq)]
pub struct Adam {
    /// Hyperparameters.
    pub config: AdamConfig,
    /// Moments and step counter.
    pub state: AdamState,
}

impl Adam {
    /// Fresh state (zero moments, step 0) for `n` parameters.
    pub fn new(n: usize, config: AdamConfig) -> Self {
        Self {
            config,
            state: AdamState {
                m: vec![0.0; n],
                v: vec![0.0; n],
                step: 0,
            },
        }
    }

    /// Resumes from a checkpointed state.
    ///
    /// # Panics
    ///
    /// If the two moment vectors differ in length.
    pub fn from_state(config: AdamConfig, state: AdamState) -> Self {
        assert_eq!(
            state.m.len(),
            state.v.len(),
            "Adam moments differ in length"
        );
        Self { config, state }
    }

    /// One update with learning rate `lr`:
    /// `m = b1 m + (1 - b1) g`, `v = b2 v + (1 - b2) g^2`,
    /// `p -= lr * (m / (1 - b1^t)) / (sqrt(v / (1 - b2^t)) + eps)`.
    ///
    /// # Panics
    ///
    /// If `params`, `grads` and the state differ in length.
    pub fn step(&mut self, params: &mut [f32], grads: &[f32], lr: f32) {
        let st = &mut self.state;
        assert_eq!(
            params.len(),
            st.m.len(),
            "params do not match the Adam state"
        );
        assert_eq!(grads.len(), st.m.len(), "grads do not match the Adam state");
        st.step += 1;
        let AdamConfig { beta1, beta2, eps } = self.config;
        let t = st.step as f64;
        let bc1 = 1.0 - f64::from(beta1).powf(t);
        let bc2 = 1.0 - f64::from(beta2).powf(t);
        // torch's form: p -= (lr / bc1) * m / (sqrt(v) / sqrt(bc2) + eps).
        let step_size = (f64::from(lr) / bc1) as f32;
        let inv_sqrt_bc2 = (1.0 / bc2.sqrt()) as f32;
        let it = params
            .iter_mut()
            .zip(grads)
            .zip(st.m.iter_mut())
            .zip(st.v.iter_mut());
        for (((p, &g), m), v) in it {
            *m = beta1 * *m + (1.0 - beta1) * g;
            *v = beta2 * *v + (1.0 - beta2) * g * g;
            *p -= step_size * *m / (v.sqrt() * inv_sqrt_bc2 + eps);
        }
    }
}

/// The global L2 norm of a gradient vector (accumulated in f64).
pub fn grad_norm(grads: &[f32]) -> f32 {
    grads
        .iter()
        .map(|&g| f64::from(g) * f64::from(g))
        .sum::<f64>()
        .sqrt() as f32
}

/// Scales `grads` so its global L2 norm is at most `max_norm` (as
/// `torch.nn.utils.clip_grad_norm_`: factor `max_norm / (norm + 1e-6)` when below 1);
/// returns the norm before clipping.
pub fn clip_grad_norm(grads: &mut [f32], max_norm: f32) -> f32 {
    let norm = grad_norm(grads);
    let coef = max_norm / (norm + 1e-6);
    if coef < 1.0 {
        grads.iter_mut().for_each(|g| *g *= coef);
    }
    norm
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Adam in f64, written from the paper's algorithm (Kingma & Ba, Alg. 1).
    fn reference(p: &mut [f64], g: &[f64], m: &mut [f64], v: &mut [f64], t: i32, lr: f64) {
        let (b1, b2, eps) = (0.9f64, 0.999f64, 1e-5f64);
        for k in 0..p.len() {
            m[k] = b1 * m[k] + (1.0 - b1) * g[k];
            v[k] = b2 * v[k] + (1.0 - b2) * g[k] * g[k];
            let mh = m[k] / (1.0 - b1.powi(t));
            let vh = v[k] / (1.0 - b2.powi(t));
            p[k] -= lr * mh / (vh.sqrt() + eps);
        }
    }

    #[test]
    fn adam_matches_the_algorithm_in_f64() {
        let n = 7;
        let mut adam = Adam::new(n, AdamConfig::default());
        let mut p32: Vec<f32> = (0..n).map(|k| 0.3 * k as f32 - 1.0).collect();
        let mut p64: Vec<f64> = p32.iter().map(|&x| f64::from(x)).collect();
        let (mut m, mut v) = (vec![0.0; n], vec![0.0; n]);
        for t in 1..=50 {
            let g64: Vec<f64> = (0..n)
                .map(|k| ((t * 7 + k as i32 * 3) as f64).sin() * (k as f64 + 0.5))
                .collect();
            let g32: Vec<f32> = g64.iter().map(|&x| x as f32).collect();
            adam.step(&mut p32, &g32, 3e-3);
            reference(&mut p64, &g64, &mut m, &mut v, t, 3e-3);
        }
        assert_eq!(adam.state.step, 50);
        for (a, b) in p32.iter().zip(&p64) {
            assert!((f64::from(*a) - b).abs() < 1e-5, "{a} vs {b}");
        }
    }

    #[test]
    fn first_adam_step_moves_each_parameter_by_about_lr() {
        // With bias correction, step 1 is lr * g / (|g| + eps) = ~lr * sign(g).
        let mut adam = Adam::new(3, AdamConfig::default());
        let mut p = vec![0.0f32; 3];
        adam.step(&mut p, &[2.0, -0.5, 1e-3], 0.1);
        assert!((p[0] + 0.1).abs() < 1e-5);
        assert!((p[1] - 0.1).abs() < 1e-5);
        assert!((p[2] + 0.1 * 1e-3 / (1e-3 + 1e-5)).abs() < 1e-5);
    }

    #[test]
    fn adam_state_round_trips_through_plain_data() {
        let mut a = Adam::new(4, AdamConfig::default());
        let mut p = vec![1.0f32; 4];
        a.step(&mut p, &[0.1, 0.2, 0.3, 0.4], 1e-3);
        let saved = a.state.clone();
        let mut b = Adam::from_state(AdamConfig::default(), saved);
        let mut p2 = p.clone();
        a.step(&mut p, &[0.4, 0.3, 0.2, 0.1], 1e-3);
        b.step(&mut p2, &[0.4, 0.3, 0.2, 0.1], 1e-3);
        assert_eq!(p, p2);
        assert_eq!(a, b);
    }

    #[test]
    fn clipping_scales_to_max_norm_and_returns_the_old_norm() {
        let mut g = vec![3.0f32, 4.0];
        let n = clip_grad_norm(&mut g, 1.0);
        assert!((n - 5.0).abs() < 1e-6);
        assert!((grad_norm(&g) - 1.0).abs() < 1e-5);
        assert!((g[0] / g[1] - 0.75).abs() < 1e-6);
        // Below the threshold: untouched.
        let mut g = vec![0.3f32, 0.4];
        let n = clip_grad_norm(&mut g, 1.0);
        assert!((n - 0.5).abs() < 1e-6);
        assert_eq!(g, vec![0.3, 0.4]);
    }
}
