//! NumPy's legacy `RandomState(seed).uniform(low, high)`, which gym-aloha's
//! `sample_box_pose` and `sample_insertion_pose` draw the objects' poses with:
//! MT19937 seeded by `init_genrand` (`mt19937_seed`), doubles of 53 bits from
//! two outputs (`mt19937_next_double`), `low + (high - low) * u` per element.

const N: usize = 624;
const M: usize = 397;

pub struct RandomState {
    key: [u32; N],
    pos: usize,
}

impl RandomState {
    /// NumPy takes seeds 0 to 2³² − 1.
    pub fn new(seed: u32) -> RandomState {
        let mut key = [0u32; N];
        key[0] = seed;
        for i in 1..N {
            let prev = key[i - 1];
            key[i] = 1_812_433_253u32
                .wrapping_mul(prev ^ (prev >> 30))
                .wrapping_add(i as u32);
        }
        RandomState { key, pos: N }
    }

    fn generate(&mut self) {
        const UPPER: u32 = 0x8000_0000;
        const LOWER: u32 = 0x7fff_ffff;
        const MATRIX_A: u32 = 0x9908_b0df;
        for i in 0..N {
            let y = (self.key[i] & UPPER) | (self.key[(i + 1) % N] & LOWER);
            let mag = if y & 1 == 1 { MATRIX_A } else { 0 };
            self.key[i] = self.key[(i + M) % N] ^ (y >> 1) ^ mag;
        }
        self.pos = 0;
    }

    pub fn next_u32(&mut self) -> u32 {
        if self.pos == N {
            self.generate();
        }
        let mut y = self.key[self.pos];
        self.pos += 1;
        y ^= y >> 11;
        y ^= (y << 7) & 0x9d2c_5680;
        y ^= (y << 15) & 0xefc6_0000;
        y ^ (y >> 18)
    }

    /// A double in [0, 1) from two draws, as NumPy's `random_sample`.
    pub fn next_double(&mut self) -> f64 {
        let a = (self.next_u32() >> 5) as f64;
        let b = (self.next_u32() >> 6) as f64;
        (a * 67_108_864.0 + b) / 9_007_199_254_740_992.0
    }

    /// `uniform(low, high)` over arrays: one draw per element, in order.
    pub fn uniform<const K: usize>(&mut self, low: [f64; K], high: [f64; K]) -> [f64; K] {
        let mut out = [0.0; K];
        for i in 0..K {
            out[i] = low[i] + (high[i] - low[i]) * self.next_double();
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Printed by NumPy 1.26 (`np.random.RandomState(s).uniform(low, high)`).
    #[test]
    fn draws_what_numpy_draws() {
        let mut r = RandomState::new(0);
        assert_eq!(
            r.uniform([0.0, 0.4, 0.05], [0.2, 0.6, 0.05]),
            [0.10976270078546496, 0.5430378732744838, 0.05]
        );
        // sample_insertion_pose(7): the peg's draws, then the socket's.
        let mut r = RandomState::new(7);
        let peg = r.uniform([0.1, 0.4, 0.05], [0.2, 0.6, 0.05]);
        let socket = r.uniform([-0.2, 0.4, 0.05], [-0.1, 0.6, 0.05]);
        assert_eq!(peg, [0.10763082893739573, 0.555983758448023, 0.05]);
        assert_eq!(socket, [-0.12765348221690587, 0.5955979023993205, 0.05]);
        let mut r = RandomState::new(u32::MAX);
        assert_eq!(r.uniform([0.1], [0.2]), [0.10976320289940139]);
        let mut r = RandomState::new(5489);
        assert_eq!(
            r.next_u32(),
            3_499_211_612,
            "MT19937's reference first output"
        );
    }
}
