//! Deterministic, seeded pseudo-random numbers for the plant's sensor noise
//! (xorshift64*, no_std, no allocation).

/// xorshift64* generator (Vigna 2016); never yields the all-zero state.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct XorShift64 {
    state: u64,
}

impl XorShift64 {
    /// A generator from a seed (0 is mapped to a fixed non-zero state).
    pub const fn new(seed: u64) -> Self {
        XorShift64 {
            state: if seed == 0 {
                0x9E37_79B9_7F4A_7C15
            } else {
                seed
            },
        }
    }

    /// Next 64 random bits.
    pub fn next_u64(&mut self) -> u64 {
        let mut x = self.state;
        x ^= x >> 12;
        x ^= x << 25;
        x ^= x >> 27;
        self.state = x;
        x.wrapping_mul(0x2545_F491_4F6C_DD1D)
    }

    /// Uniform in [0, 1).
    pub fn uniform(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
    }

    /// Approximately standard normal (Irwin-Hall: sum of 4 uniforms, rescaled to
    /// unit variance; bounded by +-3.46).
    pub fn normal(&mut self) -> f64 {
        let s = self.uniform() + self.uniform() + self.uniform() + self.uniform();
        (s - 2.0) * libm::sqrt(3.0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn deterministic_and_roughly_normal() {
        let mut a = XorShift64::new(7);
        let mut b = XorShift64::new(7);
        let (mut m, mut v) = (0.0, 0.0);
        let n = 20_000;
        for _ in 0..n {
            let x = a.normal();
            assert_eq!(x, b.normal());
            m += x;
            v += x * x;
        }
        m /= n as f64;
        v = v / n as f64 - m * m;
        assert!(m.abs() < 0.05, "{m}");
        assert!((v - 1.0).abs() < 0.05, "{v}");
    }
}
