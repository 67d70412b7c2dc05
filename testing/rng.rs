//! A small deterministic PRNG (xorshift64*) for the bounded fuzz runs inside
//! `cargo test`; included with `#[path]` by the tests that need it.

#![allow(dead_code)]

pub struct Rng(u64);

impl Rng {
    pub fn new(seed: u64) -> Rng {
        Rng(seed.max(1))
    }

    pub fn next(&mut self) -> u64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        self.0.wrapping_mul(0x2545_F491_4F6C_DD1D)
    }

    /// Uniform in 0..n (0 for n = 0).
    pub fn below(&mut self, n: usize) -> usize {
        (self.next() % n.max(1) as u64) as usize
    }

    pub fn bytes(&mut self, out: &mut [u8]) {
        for b in out {
            *b = self.next() as u8;
        }
    }

    /// One of the values that break naive code: zero, signs, extremes, non-finite.
    pub fn nasty_f64(&mut self) -> f64 {
        const NASTY: [f64; 12] = [
            0.0,
            -0.0,
            -1.0,
            1e-300,
            1e308,
            -1e308,
            f64::NAN,
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::MIN_POSITIVE,
            f64::EPSILON,
            4.0e18,
        ];
        NASTY[self.below(NASTY.len())]
    }

    pub fn nasty_u64(&mut self) -> u64 {
        const NASTY: [u64; 6] = [0, 1, u64::MAX, u64::MAX / 2, 1 << 63, 1_000_000_000_000];
        NASTY[self.below(NASTY.len())]
    }
}
