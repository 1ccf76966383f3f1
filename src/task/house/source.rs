//! Where a house run's episodes come from: a named test set's (`house-chair`, `house-multi`,
//! `house-one`), or a stream for datasets of any size (`vsn record --mazes house-chair`):
//! episode `k` drawn below `SeedTree(seed)/houses/NAME/k` by the goal rule of `NAME` as training
//! draws its episodes (below another root, so a stream never holds a training or test
//! episode): in a fresh house each, or for `house-one` from a random start in its house.

use std::sync::Arc;

use crate::hash::{CanonicalHasher, hex};
use crate::house::{Episode, HouseSet, HouseSetName, HouseWorld, streamed_episode};
use crate::seed::SeedTree;
use crate::task::RecordError;

/// The most episodes a stream run records (as a maze stream).
pub const MAX_STREAM_EPISODES: usize = crate::world::MAX_STREAM_MAZES;

/// The episodes of a house run.
pub enum HouseSource {
    /// A named test set.
    Set(HouseSet),
    /// Episodes below a seed-tree node, drawn by a set's goal rule.
    Stream {
        /// The goal rule's set.
        name: HouseSetName,
        /// `SeedTree(seed)/houses/NAME`.
        node: SeedTree,
    },
}

impl HouseSource {
    /// The episodes of the test set `name`, or with `stream` of the stream below root `seed`.
    pub fn new(name: HouseSetName, stream: bool, seed: u64) -> Self {
        if stream {
            HouseSource::Stream { name, node: SeedTree::new(seed).child("houses").child(name.name()) }
        } else {
            HouseSource::Set(HouseSet::generate(name))
        }
    }

    /// How many episodes it can hand out.
    pub fn capacity(&self) -> usize {
        match self {
            HouseSource::Set(set) => Self::capacity_of(set.name, false),
            HouseSource::Stream { name, .. } => Self::capacity_of(*name, true),
        }
    }

    /// How many episodes the test set `name` (or with `stream`, a stream) hands out, without
    /// generating it.
    pub fn capacity_of(name: HouseSetName, stream: bool) -> usize {
        if stream { MAX_STREAM_EPISODES } else { name.episodes() }
    }

    /// Episode `k` and its house.
    pub fn episode(&self, k: usize) -> Result<(Arc<HouseWorld>, Episode), RecordError> {
        match self {
            HouseSource::Set(set) => {
                let e = set.episodes.get(k).ok_or_else(|| {
                    RecordError::Input(format!("episode {k} is out of range (accepted: 0..{})", set.episodes.len()))
                })?;
                let world = set.houses.get(e.house).ok_or_else(|| {
                    RecordError::Input(format!("episode {k} names house {}, which the set lacks", e.house))
                })?;
                Ok((world.clone(), e.clone()))
            }
            HouseSource::Stream { name, node } => Ok(streamed_episode(node, k as u64, *name)),
        }
    }

    /// The fingerprint a run records: a test set's, or for a stream its rule, node and first
    /// house (which changes with the generator).
    pub fn fingerprint(&self) -> Result<String, RecordError> {
        match self {
            HouseSource::Set(set) => Ok(set.fingerprint()),
            HouseSource::Stream { name, node } => {
                let (first, _) = self.episode(0)?;
                let mut h = CanonicalHasher::new("vsn-house-stream-v1");
                h.bytes(name.name().as_bytes())
                    .bytes(&node.seed_bytes())
                    .bytes(HouseSet::house_hash(&first.house).as_bytes());
                Ok(hex(&h.finish()))
            }
        }
    }
}
