//! Deterministic random numbers.
//!
//! Every draw in lp comes from a generator derived from (config seed, stage name,
//! ids...) through blake3, never from thread order or the clock: the same config
//! gives the same artifacts with 1 thread or many. The generator is
//! xoshiro256** (Blackman & Vigna), small and fast, implemented here so the
//! stream is fixed by lp's own code rather than by a dependency's version.

/// xoshiro256** generator.
#[derive(Debug, Clone)]
pub struct Rng {
    s: [u64; 4],
}

impl Rng {
    /// A generator for `(seed, stage, ids)`: e.g. `Rng::derive(seed, "costs", &[env_id, element_id])`.
    pub fn derive(seed: u64, stage: &str, ids: &[u64]) -> Rng {
        let mut h = blake3::Hasher::new();
        h.update(b"lp-rng-v1\0");
        h.update(&seed.to_le_bytes());
        h.update(stage.as_bytes());
        h.update(&[0]);
        for id in ids {
            h.update(&id.to_le_bytes());
        }
        let bytes = h.finalize();
        let b = bytes.as_bytes();
        let mut s = [0u64; 4];
        for (i, w) in s.iter_mut().enumerate() {
            *w = u64::from_le_bytes(b[i * 8..(i + 1) * 8].try_into().unwrap());
        }
        if s == [0; 4] {
            s[0] = 1;
        }
        Rng { s }
    }

    pub fn next_u64(&mut self) -> u64 {
        let result = self.s[1].wrapping_mul(5).rotate_left(7).wrapping_mul(9);
        let t = self.s[1] << 17;
        self.s[2] ^= self.s[0];
        self.s[3] ^= self.s[1];
        self.s[1] ^= self.s[2];
        self.s[0] ^= self.s[3];
        self.s[2] ^= t;
        self.s[3] = self.s[3].rotate_left(45);
        result
    }

    /// Uniform in [0, 1).
    pub fn uniform(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
    }

    /// Uniform in [lo, hi).
    pub fn range(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.uniform()
    }

    /// Uniform integer in [0, n). `n` must be positive.
    pub fn below(&mut self, n: u64) -> u64 {
        debug_assert!(n > 0);
        // Lemire's multiply-shift with rejection: unbiased.
        let mut x = self.next_u64();
        let mut m = (x as u128) * (n as u128);
        let mut l = m as u64;
        if l < n {
            let t = n.wrapping_neg() % n;
            while l < t {
                x = self.next_u64();
                m = (x as u128) * (n as u128);
                l = m as u64;
            }
        }
        (m >> 64) as u64
    }

    /// Standard normal (Box-Muller; one value per call, for a simple fixed stream).
    pub fn normal(&mut self) -> f64 {
        let u1 = 1.0 - self.uniform(); // (0, 1]
        let u2 = self.uniform();
        (-2.0 * u1.ln()).sqrt() * (2.0 * std::f64::consts::PI * u2).cos()
    }

    /// Poisson(mean): Knuth's product method for small means, a normal
    /// approximation with continuity correction beyond 500.
    pub fn poisson(&mut self, mean: f64) -> u64 {
        if mean <= 0.0 {
            return 0;
        }
        if mean > 500.0 {
            return (mean + mean.sqrt() * self.normal() + 0.5).max(0.0) as u64;
        }
        let limit = (-mean).exp();
        let mut k = 0u64;
        let mut p = self.uniform();
        while p > limit {
            k += 1;
            p *= self.uniform();
        }
        k
    }

    /// Fisher-Yates shuffle.
    pub fn shuffle<T>(&mut self, v: &mut [T]) {
        for i in (1..v.len()).rev() {
            let j = self.below(i as u64 + 1) as usize;
            v.swap(i, j);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn derived_streams_are_reproducible_and_distinct() {
        let a: Vec<u64> = (0..4)
            .map({
                let mut r = Rng::derive(7, "sample", &[3]);
                move |_| r.next_u64()
            })
            .collect();
        let b: Vec<u64> = (0..4)
            .map({
                let mut r = Rng::derive(7, "sample", &[3]);
                move |_| r.next_u64()
            })
            .collect();
        let mut c = Rng::derive(7, "sample", &[4]);
        assert_eq!(a, b);
        assert_ne!(a[0], c.next_u64());
    }

    /// Known answers of xoshiro256** from state (1, 2, 3, 4), as the reference C
    /// code (Blackman & Vigna, xoshiro256starstar.c) computes them (recomputed
    /// with an independent Python transcription).
    #[test]
    fn xoshiro256starstar_known_answers() {
        let mut r = Rng { s: [1, 2, 3, 4] };
        let got: Vec<u64> = (0..4).map(|_| r.next_u64()).collect();
        assert_eq!(got, [11520, 0, 1509978240, 1215971899390074240]);
    }

    #[test]
    fn moments_are_right() {
        let mut r = Rng::derive(1, "test", &[]);
        let n = 200_000;
        let (mut su, mut sn, mut sn2, mut sp) = (0.0, 0.0, 0.0, 0.0);
        for _ in 0..n {
            su += r.uniform();
            let z = r.normal();
            sn += z;
            sn2 += z * z;
            sp += r.poisson(40.0) as f64;
        }
        let n = n as f64;
        assert!((su / n - 0.5).abs() < 0.005);
        assert!((sn / n).abs() < 0.01);
        assert!((sn2 / n - 1.0).abs() < 0.02);
        assert!((sp / n - 40.0).abs() < 0.1);
        let mut counts = [0u32; 3];
        for _ in 0..30_000 {
            counts[r.below(3) as usize] += 1;
        }
        assert!(counts.iter().all(|&c| (c as i64 - 10_000).abs() < 400));
    }
}
