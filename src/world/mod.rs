//! The maze world: layouts from the reference's recursive-backtracker DFS, the scene they
//! describe (rooms, collision walls, the goal box), geodesic distances and named test sets.

mod geodesic;
mod maze;
mod scene;
mod stream;
mod testset;

pub use geodesic::GeodesicField;
pub use maze::{Cell, MazeLayout, generate_layout};
pub use scene::{
    AGENT_RADIUS, BOX_SIZE, GAP_SIZE, GoalBox, ROOM_SIZE, Rect, Scene, Solid, SolidKind, WALL_HEIGHT, WallSegment,
};
pub use stream::{MazeSpec, MazeStream, Profile};
pub use testset::{MAX_SIZE, MAX_STREAM_MAZES, MIN_SIZE, MazeSource, TESTSET_MAZES, TestSet, TestSetName};

use thiserror::Error;

/// Errors of the world stage: names and sizes a user can get wrong.
#[derive(Debug, Error, PartialEq, Eq)]
pub enum WorldError {
    /// A profile name that is not `paper` or `vsn`.
    #[error("unknown profile '{0}' (accepted: paper, vsn)")]
    UnknownProfile(String),
    /// A test-set name that does not parse as `PROFILE-sSIZE`.
    #[error(
        "unknown test set '{0}' (accepted: PROFILE-sSIZE with PROFILE paper or vsn, e.g. paper-s3, paper-s5, vsn-s3)"
    )]
    UnknownTestSet(String),
    /// A maze size outside the supported range.
    #[error("maze size {0} is out of range (accepted: {MIN_SIZE} to {MAX_SIZE} rooms per side)")]
    SizeOutOfRange(usize),
    /// A maze index past the end of a test set.
    #[error("maze {index} is out of range for test set '{testset}' (accepted: 0 to {last})")]
    MazeOutOfRange {
        /// The test set's name.
        testset: String,
        /// The index asked for.
        index: usize,
        /// The last valid index.
        last: usize,
    },
    /// A maze stream asked of a test set whose mazes are not a seeded stream.
    #[error(
        "'{0}' cannot be a maze stream (accepted: vsn-sSIZE, e.g. vsn-s5; paper-sN names the paper's 100 test mazes, use it as a test set)"
    )]
    NotAStream(String),
}
