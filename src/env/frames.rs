//! An exact cache of the episode's most recent frames: the picture is a pure function of the
//! scene (fixed within an episode) and the pose's bits, so a pose seen again — a blocked move,
//! a turn undone, a look up then down — reuses its frame and its SHA-256 instead of rendering
//! and hashing it again. A random agent revisits about half of its poses within the last eight
//! (paper-s3, measured with `vsn rollout`). Maze envs key it by the pose's bits; house envs by
//! the position's and yaw's bits and the pitch step.

use std::sync::Arc;

/// Frames kept per env.
pub const RECENT_FRAMES: usize = 8;

/// The last [`RECENT_FRAMES`] frames (of type `F`) of one episode, by pose key `K`, with their
/// SHA-256 and hit counts.
#[derive(Debug)]
pub struct FrameCache<K, F> {
    entries: Vec<(K, Arc<F>, [u8; 32])>,
    next: usize,
    /// Frames answered from the cache, over the env's life.
    pub hits: u64,
    /// Frames rendered.
    pub misses: u64,
}

impl<K, F> Default for FrameCache<K, F> {
    fn default() -> Self {
        FrameCache { entries: Vec::with_capacity(RECENT_FRAMES), next: 0, hits: 0, misses: 0 }
    }
}

impl<K: PartialEq, F> FrameCache<K, F> {
    /// Forgets the frames (a new episode has a new scene); keeps the counts.
    pub fn clear(&mut self) {
        self.entries.clear();
        self.next = 0;
    }

    /// The frame at pose `key` and its SHA-256 (`hash` of it), rendered by `render` only when
    /// not cached (shared with the cache, not copied).
    pub fn frame(&mut self, key: K, render: impl FnOnce() -> F, hash: impl Fn(&F) -> [u8; 32]) -> (Arc<F>, [u8; 32]) {
        if let Some((_, frame, sum)) = self.entries.iter().find(|(k, _, _)| *k == key) {
            self.hits += 1;
            return (frame.clone(), *sum);
        }
        self.misses += 1;
        let frame = Arc::new(render());
        let sum = hash(&frame);
        let entry = (key, frame.clone(), sum);
        if self.entries.len() < RECENT_FRAMES {
            self.entries.push(entry);
        } else {
            self.entries[self.next] = entry;
        }
        self.next = (self.next + 1) % RECENT_FRAMES;
        (frame, sum)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_pose_seen_again_takes_its_frame_and_hash_from_the_cache() {
        let mut cache: FrameCache<u32, Vec<u8>> = FrameCache::default();
        let render = |k: u32| move || vec![k as u8; 4];
        let hash = |f: &Vec<u8>| [f[0]; 32];
        let (a, ha) = cache.frame(1, render(1), hash);
        let (b, hb) = cache.frame(1, || unreachable!("cached"), hash);
        assert!(Arc::ptr_eq(&a, &b) && ha == hb && (cache.hits, cache.misses) == (1, 1));
        // Past RECENT_FRAMES other poses, the first is rendered again, to the same frame.
        for k in 2..2 + RECENT_FRAMES as u32 {
            cache.frame(k, render(k), hash);
        }
        let (c, hc) = cache.frame(1, render(1), hash);
        assert!(!Arc::ptr_eq(&a, &c) && *a == *c && ha == hc && cache.misses == 2 + RECENT_FRAMES as u64);
        cache.clear();
        cache.frame(2, render(2), hash);
        assert_eq!(cache.hits, 1, "a cleared cache renders again");
    }
}
