//! `SeedTree`: labelled, hashed derivation of every random stream from a run's root seed.

use rand_chacha::ChaCha20Rng;
use rand_core::{RngCore, SeedableRng};
use sha2::{Digest, Sha256};

use super::Draws;

/// A node of the seed tree: a root seed plus a path of labels and indices.
///
/// `seed = SHA-256("vsn-seed-v1" || "/" || root || "/" || label || "/" || index ...)`, with the
/// root and indices written as decimal strings. Two nodes with the same path give the same
/// stream on every machine; any change of root, label or index gives an unrelated one.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct SeedTree {
    root: u64,
    path: String,
}

impl SeedTree {
    /// The tree of a run with this root seed.
    pub fn new(root: u64) -> Self {
        SeedTree { root, path: String::new() }
    }

    /// The run's root seed.
    pub fn root(&self) -> u64 {
        self.root
    }

    /// The child node named `label`.
    pub fn child(&self, label: &str) -> Self {
        SeedTree { root: self.root, path: format!("{}/{label}", self.path) }
    }

    /// The child node with this index (an episode, an env, a maze).
    pub fn index(&self, i: u64) -> Self {
        self.child(&i.to_string())
    }

    /// The node's path below the root, e.g. `/agent/3`.
    pub fn path(&self) -> &str {
        &self.path
    }

    /// The 32-byte derived seed of this node.
    pub fn seed_bytes(&self) -> [u8; 32] {
        let mut h = Sha256::new();
        h.update(b"vsn-seed-v1/");
        h.update(self.root.to_string().as_bytes());
        h.update(self.path.as_bytes());
        h.finalize().into()
    }

    /// The derived seed as lowercase hex, as manifests list it.
    pub fn seed_hex(&self) -> String {
        crate::hash::hex(&self.seed_bytes())
    }

    /// A portable ChaCha20 stream seeded from this node.
    pub fn stream(&self) -> ChaChaStream {
        ChaChaStream(ChaCha20Rng::from_seed(self.seed_bytes()))
    }
}

/// A ChaCha20 stream derived from a [`SeedTree`] node.
#[derive(Clone, Debug)]
pub struct ChaChaStream(ChaCha20Rng);

impl Draws for ChaChaStream {
    fn next_u32(&mut self) -> u32 {
        self.0.next_u32()
    }
}
