//! Random streams: the [`SeedTree`] every `vsn` run derives its randomness from, and the
//! numpy-compatible legacy generator ([`RandomState`]) that reproduces the paper's test mazes.

mod mt19937;
mod tree;

pub use mt19937::{RandomState, gym_np_random, gym_seed_words};
pub use tree::{ChaChaStream, SeedTree};

/// A source of 32-bit words with numpy's legacy derived draws on top of it.
///
/// Both the MT19937 stream of the `paper` profile and the ChaCha streams of the `vsn`
/// profile implement this, so the world generator consumes either the same way.
pub trait Draws {
    /// The next raw 32-bit word of the stream.
    fn next_u32(&mut self) -> u32;

    /// numpy `RandomState.randint(0, n)`: masked rejection sampling on 32-bit words.
    /// `n == 1` draws nothing, as numpy does. `n` must be at least 1.
    fn randint(&mut self, n: u32) -> u32 {
        debug_assert!(n >= 1, "randint needs a non-empty range");
        let range = n.saturating_sub(1);
        if range == 0 {
            return 0;
        }
        let mask = u32::MAX >> range.leading_zeros();
        loop {
            let v = self.next_u32() & mask;
            if v <= range {
                return v;
            }
        }
    }

    /// numpy `random_sample()`: a 53-bit double in [0, 1) from two 32-bit words.
    fn random_sample(&mut self) -> f64 {
        let a = self.next_u32() >> 5;
        let b = self.next_u32() >> 6;
        (f64::from(a) * 67_108_864.0 + f64::from(b)) / 9_007_199_254_740_992.0
    }

    /// numpy `uniform(low, high)`: `low + (high - low) * random_sample()`.
    fn uniform(&mut self, low: f64, high: f64) -> f64 {
        low + (high - low) * self.random_sample()
    }
}
