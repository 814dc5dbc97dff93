//! A small, seeded, portable random number generator.
//!
//! The data set must be byte-for-byte reproducible from its seed, on any machine and
//! with any version of the dependencies. A generator written here (SplitMix64 for
//! seeding, xoshiro256++ for the stream, Box-Muller for normals) cannot change under
//! us the way an external crate's algorithm or API can between releases.

/// SplitMix64 step: used to expand seeds and to derive independent streams.
pub fn splitmix64(state: &mut u64) -> u64 {
    *state = state.wrapping_add(0x9E37_79B9_7F4A_7C15);
    let mut z = *state;
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// Mixes a seed with a sequence of stream identifiers into one 64-bit seed, so that
/// (data set seed, sample index, purpose) gives a generator independent of all others.
pub fn derive_seed(seed: u64, parts: &[u64]) -> u64 {
    let mut s = seed ^ 0x6D6D_6367_616E_0001; // "mmcgan" tag keeps seed 0 non-trivial
    let mut out = splitmix64(&mut s);
    for &p in parts {
        s ^= p.wrapping_mul(0xD6E8_FEB8_6659_FD93);
        out ^= splitmix64(&mut s);
        s = out;
    }
    out
}

/// Stable 64-bit FNV-1a hash of a string, for naming streams by text.
pub fn hash_str(text: &str) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for b in text.as_bytes() {
        h ^= u64::from(*b);
        h = h.wrapping_mul(0x0100_0000_01b3);
    }
    h
}

/// A probability as the integer bound of [`Rng::chance_of`]: `uniform() < p` with
/// `uniform() = a * 2^-53` (a exact, the product exact) holds exactly when the integer
/// a is below `ceil(p * 2^53)`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Chance(u64);

impl Chance {
    pub fn new(p: f64) -> Self {
        Self((p.clamp(0.0, 1.0) * (1u64 << 53) as f64).ceil() as u64)
    }
}

/// xoshiro256++ (Blackman & Vigna), seeded through SplitMix64.
#[derive(Debug, Clone)]
pub struct Rng {
    s: [u64; 4],
    spare_normal: Option<f64>,
}

impl Rng {
    pub fn new(seed: u64) -> Self {
        let mut sm = seed;
        let s = [
            splitmix64(&mut sm),
            splitmix64(&mut sm),
            splitmix64(&mut sm),
            splitmix64(&mut sm),
        ];
        Self {
            s,
            spare_normal: None,
        }
    }

    /// A generator for one purpose of one item, independent of every other stream.
    pub fn for_stream(seed: u64, parts: &[u64]) -> Self {
        Self::new(derive_seed(seed, parts))
    }

    pub fn next_u64(&mut self) -> u64 {
        let result = (self.s[0].wrapping_add(self.s[3]))
            .rotate_left(23)
            .wrapping_add(self.s[0]);
        let t = self.s[1] << 17;
        self.s[2] ^= self.s[0];
        self.s[3] ^= self.s[1];
        self.s[1] ^= self.s[2];
        self.s[0] ^= self.s[3];
        self.s[2] ^= t;
        self.s[3] = self.s[3].rotate_left(45);
        result
    }

    /// Uniform in [0, 1) with 53 bits of precision.
    pub fn uniform(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
    }

    /// Uniform in [lo, hi).
    pub fn range(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.uniform()
    }

    /// Uniform integer in [0, n); n must be positive.
    pub fn below(&mut self, n: usize) -> usize {
        debug_assert!(n > 0);
        // Lemire's multiply-shift; the tiny bias for huge n is irrelevant here.
        ((u128::from(self.next_u64()) * n as u128) >> 64) as usize
    }

    pub fn chance(&mut self, p: f64) -> bool {
        self.uniform() < p
    }

    /// [`Rng::chance`] with `p` as a [`Chance`]: the same draw and the same outcome,
    /// compared as integers (no conversion to f64), for millions of draws with one p.
    pub fn chance_of(&mut self, c: Chance) -> bool {
        (self.next_u64() >> 11) < c.0
    }

    /// Standard normal by Marsaglia's polar method (keeps the second value); no
    /// trigonometry, which matters at several normals per pixel.
    pub fn normal(&mut self) -> f64 {
        if let Some(v) = self.spare_normal.take() {
            return v;
        }
        loop {
            let x = 2.0 * self.uniform() - 1.0;
            let y = 2.0 * self.uniform() - 1.0;
            let s = x * x + y * y;
            if s > 0.0 && s < 1.0 {
                let f = (-2.0 * s.ln() / s).sqrt();
                self.spare_normal = Some(y * f);
                return x * f;
            }
        }
    }

    pub fn pick<'a, T>(&mut self, items: &'a [T]) -> &'a T {
        &items[self.below(items.len())]
    }

    /// Index drawn with probability proportional to `weights` (non-negative, not all 0).
    pub fn weighted(&mut self, weights: &[f64]) -> usize {
        let total: f64 = weights.iter().sum();
        let mut x = self.uniform() * total;
        for (i, w) in weights.iter().enumerate() {
            if x < *w {
                return i;
            }
            x -= w;
        }
        weights.iter().rposition(|w| *w > 0.0).unwrap_or(0)
    }

    pub fn shuffle<T>(&mut self, items: &mut [T]) {
        for i in (1..items.len()).rev() {
            let j = self.below(i + 1);
            items.swap(i, j);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn same_seed_same_stream_and_streams_differ() {
        let a: Vec<u64> = (0..5).map(|_| Rng::new(7).next_u64()).collect();
        assert!(a.windows(2).all(|w| w[0] == w[1]));
        let mut r1 = Rng::for_stream(1, &[0, 1]);
        let mut r2 = Rng::for_stream(1, &[0, 2]);
        assert_ne!(r1.next_u64(), r2.next_u64());
    }

    #[test]
    fn chance_of_decides_as_chance() {
        // Same outcomes draw for draw, for rates that are and are not dyadic, the
        // ends, and out-of-range or NaN rates.
        for p in [
            0.2,
            0.5,
            1.0 / 3.0,
            0.0,
            1.0,
            1e-17,
            1.0 - 1e-16,
            -0.5,
            1.5,
            f64::NAN,
        ] {
            let (mut a, mut b) = (Rng::new(3), Rng::new(3));
            let c = Chance::new(p);
            for i in 0..20_000 {
                assert_eq!(a.chance(p), b.chance_of(c), "p {p} draw {i}");
            }
        }
        // At the boundary itself: a draw equal to p in value is not below it.
        let mut r = Rng::new(5);
        let x = r.clone().uniform();
        assert!(!r.chance_of(Chance::new(x)));
    }

    #[test]
    fn xoshiro_reference_value() {
        // Fixed value: guards against accidental changes of the algorithm, which would
        // silently change every generated data set.
        let mut r = Rng::new(0);
        assert_eq!(r.next_u64(), 0x53175d61490b23df);
    }

    #[test]
    fn uniform_and_normal_moments() {
        let mut r = Rng::new(42);
        let n = 200_000;
        let (mut s, mut s2) = (0.0, 0.0);
        for _ in 0..n {
            let x = r.normal();
            s += x;
            s2 += x * x;
        }
        let mean = s / n as f64;
        let var = s2 / n as f64 - mean * mean;
        assert!(mean.abs() < 0.01, "mean {mean}");
        assert!((var - 1.0).abs() < 0.02, "var {var}");
        let u: f64 = (0..n).map(|_| r.uniform()).sum::<f64>() / n as f64;
        assert!((u - 0.5).abs() < 0.005);
    }

    #[test]
    fn weighted_respects_zero_weights() {
        let mut r = Rng::new(3);
        for _ in 0..1000 {
            assert_ne!(r.weighted(&[1.0, 0.0, 2.0]), 1);
        }
    }
}
