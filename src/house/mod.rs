//! The indoor world of the ObjectNav task: procedural houses (rooms, walls with doors,
//! furniture with categories and instance ids), their navigation grid and geodesic fields,
//! goal view points, and named test sets of houses and episodes.
//!
//! The flow inside the stage: [`plan`](generate_plan) (rooms, walls, doors) → furnish
//! (objects) → [`NavGrid`] (free space for the agent's centre) → [`GoalSet`]s (view points
//! and a geodesic field per goal category) → [`HouseSet`] (houses and episodes).

mod furnish;
mod geometry;
mod nav;
mod plan;
mod testset;
mod viewpoints;

pub use furnish::{Category, GOAL_CATEGORIES, Object};
pub use geometry::{Obb, segment_hits_obb};
pub use nav::{GRID_CELL, NavGrid};
pub use plan::{Door, House, Room, RoomType, Wall, generate_plan};
pub use testset::{
    EPISODES_PER_HOUSE, Episode, GEODESIC_BAND, HOUSES_PER_SET, HouseSet, HouseSetName, HouseWorld, ONE_HOUSE_EPISODES,
    house_node, nearest_instance, sample_start, streamed_episode,
};
pub use viewpoints::{GoalSet, MAX_VIEW_DISTANCE, ViewPoint};

use thiserror::Error;

/// The agent's radius in metres (Habitat's ObjectNav agent; the free space is grown by it).
pub const AGENT_RADIUS: f64 = 0.18;
/// The camera's height above the floor in metres (Habitat's ObjectNav sensor).
pub const CAMERA_HEIGHT: f64 = 0.88;

/// Errors of the indoor world: names and indices a user can get wrong.
#[derive(Debug, Error, PartialEq, Eq)]
pub enum HouseError {
    /// A house test-set name that is not known.
    #[error("unknown house test set '{0}' (accepted: house-chair, house-multi, house-one)")]
    UnknownTestSet(String),
    /// An episode index past the end of a test set.
    #[error("episode {index} is out of range for test set '{testset}' (accepted: 0 to {last})")]
    EpisodeOutOfRange {
        /// The test set's name.
        testset: String,
        /// The index asked for.
        index: usize,
        /// The last valid index.
        last: usize,
    },
    /// A category name that is not known.
    #[error("unknown category '{0}' (accepted: chair, bed, plant, toilet, tv_monitor, sofa)")]
    UnknownCategory(String),
}
