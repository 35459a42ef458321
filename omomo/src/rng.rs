//! numpy's legacy global random generator (`np.random.seed`, `RandomState`),
//! reproduced bit for bit.
//!
//! The reference BPS basis is drawn by `bps_torch.tools.sample_sphere_uniform`
//! after `np.random.seed(13)`, so rebuilding it without shipping the points
//! needs numpy's legacy stream exactly:
//!
//! - MT19937 seeded from an integer with Matsumoto–Nishimura's
//!   `init_genrand` (numpy's `_legacy_seeding` calls `mt19937_seed` for an
//!   integer seed; `init_by_array` is only used for array seeds);
//! - `random_sample` / `uniform`: 53-bit doubles from two 32-bit outputs,
//!   `((a >> 5) * 2^26 + (b >> 6)) / 2^53`;
//! - `normal` / `standard_normal`: the polar Box–Muller method of
//!   `legacy_gauss`, which returns the second value of each pair first and
//!   caches the other for the next call.
//!
//! Checked against numpy by `tools/gen_bps_fixture.py`
//! (`omomo/tests/bps_basis.rs`). Not a general-purpose or cryptographic RNG.

/// Size of the MT19937 state, 32-bit words.
const STATE_WORDS: usize = 624;
/// Middle word offset of the MT19937 recurrence.
const SHIFT_WORDS: usize = 397;
const MATRIX_A: u32 = 0x9908_b0df;
const UPPER_MASK: u32 = 0x8000_0000;
const LOWER_MASK: u32 = 0x7fff_ffff;

/// numpy's legacy `RandomState`: MT19937 plus the cached Gaussian.
#[derive(Debug, Clone)]
pub struct LegacyRandomState {
    key: [u32; STATE_WORDS],
    pos: usize,
    cached_gauss: Option<f64>,
}

impl LegacyRandomState {
    /// The state after `np.random.seed(seed)` for an integer seed
    /// (`init_genrand`).
    pub fn seed(seed: u32) -> Self {
        let mut key = [0u32; STATE_WORDS];
        let mut s = seed;
        for (pos, word) in key.iter_mut().enumerate() {
            *word = s;
            // pos + 1 < 625, so the cast is lossless.
            s = 1_812_433_253u32
                .wrapping_mul(s ^ (s >> 30))
                .wrapping_add(pos as u32 + 1);
        }
        Self {
            key,
            pos: STATE_WORDS,
            cached_gauss: None,
        }
    }

    /// Regenerates the 624-word block (`mt19937_gen`).
    fn generate(&mut self) {
        let mix = |upper: u32, lower: u32, far: u32| {
            let y = (upper & UPPER_MASK) | (lower & LOWER_MASK);
            far ^ (y >> 1) ^ (if y & 1 == 1 { MATRIX_A } else { 0 })
        };
        for i in 0..STATE_WORDS - SHIFT_WORDS {
            self.key[i] = mix(self.key[i], self.key[i + 1], self.key[i + SHIFT_WORDS]);
        }
        for i in STATE_WORDS - SHIFT_WORDS..STATE_WORDS - 1 {
            self.key[i] = mix(
                self.key[i],
                self.key[i + 1],
                self.key[i + SHIFT_WORDS - STATE_WORDS],
            );
        }
        self.key[STATE_WORDS - 1] = mix(
            self.key[STATE_WORDS - 1],
            self.key[0],
            self.key[SHIFT_WORDS - 1],
        );
        self.pos = 0;
    }

    /// The next tempered 32-bit output (`mt19937_next32`).
    pub fn next_u32(&mut self) -> u32 {
        if self.pos >= STATE_WORDS {
            self.generate();
        }
        let mut y = self.key[self.pos];
        self.pos += 1;
        y ^= y >> 11;
        y ^= (y << 7) & 0x9d2c_5680;
        y ^= (y << 15) & 0xefc6_0000;
        y ^ (y >> 18)
    }

    /// A double in `[0, 1)` with 53 random bits (`random_sample`).
    pub fn random_sample(&mut self) -> f64 {
        let a = f64::from(self.next_u32() >> 5);
        let b = f64::from(self.next_u32() >> 6);
        (a * 67_108_864.0 + b) / 9_007_199_254_740_992.0
    }

    /// `np.random.uniform(low, high)`: `low + (high - low) * random_sample()`.
    pub fn uniform(&mut self, low: f64, high: f64) -> f64 {
        low + (high - low) * self.random_sample()
    }

    /// A standard normal draw (`legacy_gauss`, polar Box–Muller with cache).
    pub fn standard_normal(&mut self) -> f64 {
        if let Some(cached) = self.cached_gauss.take() {
            return cached;
        }
        loop {
            let x1 = 2.0 * self.random_sample() - 1.0;
            let x2 = 2.0 * self.random_sample() - 1.0;
            let r2 = x1 * x1 + x2 * x2;
            if r2 < 1.0 && r2 != 0.0 {
                let f = (-2.0 * r2.ln() / r2).sqrt();
                self.cached_gauss = Some(f * x1);
                return f * x2;
            }
        }
    }

    /// `np.random.normal(loc, scale)`: `loc + scale * standard_normal()`.
    pub fn normal(&mut self, loc: f64, scale: f64) -> f64 {
        loc + scale * self.standard_normal()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The reference MT19937 output for `init_genrand(5489)` (the
    /// generator's default seed): its 10000th output is 4123659995, as in
    /// the C++ standard (`std::mt19937`, [rand.predef]).
    #[test]
    fn mt19937_default_seed_matches_the_standard_10000th_output() {
        let mut rng = LegacyRandomState::seed(5489);
        let mut last = 0;
        for _ in 0..10_000 {
            last = rng.next_u32();
        }
        assert_eq!(last, 4_123_659_995);
    }

    #[test]
    fn random_sample_lies_in_the_unit_interval() {
        let mut rng = LegacyRandomState::seed(1);
        for _ in 0..10_000 {
            let u = rng.random_sample();
            assert!((0.0..1.0).contains(&u));
        }
    }
}
