//! An exact cache of the episode's most recent frames: the picture is a pure function of the
//! scene (fixed within an episode) and the pose's bits, so a pose seen again — a blocked move,
//! a turn undone — reuses its frame instead of rendering it again. A random agent revisits
//! about half of its poses within the last eight (paper-s3, measured with `vsn rollout`).

use std::sync::Arc;

use crate::render::{Image, Renderer};
use crate::sim::AgentPose;

/// Frames kept per env.
pub const RECENT_FRAMES: usize = 8;

/// The last [`RECENT_FRAMES`] frames of one episode, by pose bits, with hit counts.
#[derive(Debug, Default)]
pub struct FrameCache {
    entries: Vec<([u64; 3], Arc<Image>, [u8; 32])>,
    next: usize,
    /// Frames answered from the cache, over the env's life.
    pub hits: u64,
    /// Frames rendered.
    pub misses: u64,
}

impl FrameCache {
    /// Forgets the frames (a new episode has a new scene); keeps the counts.
    pub fn clear(&mut self) {
        self.entries.clear();
        self.next = 0;
    }

    /// The frame at `pose` and its SHA-256, rendered only when not cached (shared with the
    /// cache, not copied).
    pub fn frame(&mut self, renderer: &Renderer, pose: &AgentPose) -> (Arc<Image>, [u8; 32]) {
        let key = [pose.x.to_bits(), pose.z.to_bits(), pose.dir.to_bits()];
        if let Some((_, image, hash)) = self.entries.iter().find(|(k, _, _)| *k == key) {
            self.hits += 1;
            return (image.clone(), *hash);
        }
        self.misses += 1;
        let image = Arc::new(renderer.render(pose));
        let hash = image.sha256();
        let entry = (key, image.clone(), hash);
        if self.entries.len() < RECENT_FRAMES {
            self.entries.push(entry);
        } else {
            self.entries[self.next] = entry;
        }
        self.next = (self.next + 1) % RECENT_FRAMES;
        (image, hash)
    }
}
