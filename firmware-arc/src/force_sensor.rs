//! A simulated wrist force sensor (strain gauges behind an amplifier and an ADC),
//! for the simulated boards' [`crate::hw::ForceSensor`]: what the firmware reads is
//! not the plant's contact force but
//!
//! ```text
//! F_read = quantise(F_f + n),  dF_f/dt = (F_contact - F_f) 2 pi f_c
//! ```
//!
//! a first-order low-pass of the contact force (the gauges' amplifier, bandwidth
//! [`ForceSensorModel::bandwidth_hz`]), uniform noise `n` of at most
//! [`ForceSensorModel::noise_n`] per reading (a deterministic generator, so a test
//! repeats exactly) and the ADC's resolution [`ForceSensorModel::resolution_n`].
//! The defaults are those of a small six-axis sensor of the PUMA's payload class
//! (ATI Mini45-like: 1/16 N resolution, a few hundred hertz after its filter).

/// The sensor's parameters and state.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ForceSensorModel {
    /// Amplifier bandwidth (first-order low-pass), Hz.
    pub bandwidth_hz: f64,
    /// Largest noise on one reading, per axis, N.
    pub noise_n: f64,
    /// ADC resolution, N.
    pub resolution_n: f64,
    filtered_n: [f64; 3],
    noise_state: u32,
}

impl Default for ForceSensorModel {
    fn default() -> Self {
        ForceSensorModel {
            bandwidth_hz: 500.0,
            noise_n: 0.1,
            resolution_n: 1.0 / 16.0,
            filtered_n: [0.0; 3],
            noise_state: 0x2545_f491,
        }
    }
}

impl ForceSensorModel {
    /// Filter the contact force `contact_base_n` (N, base frame) over `dt_s`.
    pub fn step(&mut self, contact_base_n: &[f64; 3], dt_s: f64) {
        let a = (2.0 * core::f64::consts::PI * self.bandwidth_hz * dt_s).min(1.0);
        for (f, c) in self.filtered_n.iter_mut().zip(contact_base_n) {
            *f += a * (c - *f);
        }
    }

    /// One reading, N, base frame: filtered, with noise, quantised.
    pub fn read(&mut self) -> [f64; 3] {
        core::array::from_fn(|i| {
            let noisy = self.filtered_n[i] + self.noise_n * self.uniform();
            let q = self.resolution_n.max(f64::MIN_POSITIVE);
            libm::round(noisy / q) * q
        })
    }

    /// Uniform in [-1, 1] (xorshift32).
    fn uniform(&mut self) -> f64 {
        let mut x = self.noise_state;
        x ^= x << 13;
        x ^= x >> 17;
        x ^= x << 5;
        self.noise_state = x;
        f64::from(x) / f64::from(u32::MAX) * 2.0 - 1.0
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A step of 20 N: after five time constants the filtered reading is within the
    /// noise plus half a step of resolution of it; after one time constant it has
    /// made 1 - 1/e of the step (the first-order response).
    #[test]
    fn a_force_step_is_read_through_the_first_order_filter() {
        let mut s = ForceSensorModel {
            noise_n: 0.0,
            ..ForceSensorModel::default()
        };
        let tau_s = 1.0 / (2.0 * core::f64::consts::PI * s.bandwidth_hz);
        let dt = 1e-6;
        let steps = (tau_s / dt).round() as usize;
        for _ in 0..steps {
            s.step(&[0.0, 0.0, 20.0], dt);
        }
        let expected = 20.0 * (1.0 - (-1.0f64).exp());
        assert!((s.read()[2] - expected).abs() <= 0.5 * s.resolution_n + 0.01);
        for _ in 0..4 * steps {
            s.step(&[0.0, 0.0, 20.0], dt);
        }
        assert!((s.read()[2] - 20.0).abs() <= 0.5 * s.resolution_n + 0.15);
    }

    /// The noise stays within its bound and averages out; readings are multiples
    /// of the resolution.
    #[test]
    fn noise_is_bounded_zero_mean_and_quantised() {
        let mut s = ForceSensorModel::default();
        s.step(&[5.0, -3.0, 0.0], 1.0);
        let n = 10_000;
        let mut mean = [0.0; 3];
        for _ in 0..n {
            let r = s.read();
            for i in 0..3 {
                let target = [5.0, -3.0, 0.0][i];
                assert!((r[i] - target).abs() <= s.noise_n + 0.5 * s.resolution_n + 1e-12);
                let steps = r[i] / s.resolution_n;
                assert!((steps - steps.round()).abs() < 1e-9);
                mean[i] += r[i] / n as f64;
            }
        }
        assert!(
            (mean[0] - 5.0).abs() < 0.01 && (mean[1] + 3.0).abs() < 0.01,
            "{mean:?}"
        );
    }
}
