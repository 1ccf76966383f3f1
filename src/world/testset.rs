//! Named test sets (`PROFILE-sSIZE`): the paper's "100 mazes" and their `vsn` counterparts.

use super::WorldError;
use super::stream::{MazeSpec, MazeStream, Profile};
use crate::hash::{CanonicalHasher, hex};
use crate::seed::SeedTree;

/// Smallest supported maze side, in rooms.
pub const MIN_SIZE: usize = 2;
/// Largest supported maze side, in rooms.
pub const MAX_SIZE: usize = 16;
/// Mazes in every test set, as in the paper.
pub const TESTSET_MAZES: usize = 100;
/// Root seed of the `vsn` test sets' seed tree.
const VSN_TESTSET_ROOT: u64 = 0;

/// A parsed test-set name.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct TestSetName {
    /// Which RNG profile draws the mazes.
    pub profile: Profile,
    /// Rooms per side.
    pub size: usize,
}

impl TestSetName {
    /// Parses `paper-s3`, `vsn-s5`, ...
    pub fn parse(name: &str) -> Result<Self, WorldError> {
        let unknown = || WorldError::UnknownTestSet(name.to_string());
        let (profile, size) = name.split_once('-').ok_or_else(unknown)?;
        let profile = Profile::parse(profile).map_err(|_| unknown())?;
        let digits = size.strip_prefix('s').or_else(|| size.strip_prefix('S')).ok_or_else(unknown)?;
        if digits.is_empty() || !digits.bytes().all(|b| b.is_ascii_digit()) {
            return Err(unknown());
        }
        let size: usize = digits.parse().map_err(|_| unknown())?;
        if !(MIN_SIZE..=MAX_SIZE).contains(&size) {
            return Err(WorldError::SizeOutOfRange(size));
        }
        Ok(TestSetName { profile, size })
    }

    /// Checks that `index` names one of the test set's mazes.
    pub fn check_index(&self, index: usize) -> Result<(), WorldError> {
        if index < TESTSET_MAZES {
            Ok(())
        } else {
            Err(WorldError::MazeOutOfRange { testset: self.name(), index, last: TESTSET_MAZES - 1 })
        }
    }

    /// The canonical name, e.g. `paper-s3`.
    pub fn name(&self) -> String {
        format!("{}-s{}", self.profile.name(), self.size)
    }

    /// The maze stream whose next maze is test maze `index`.
    ///
    /// `paper`: `PyMaze(seed=index)` after its constructor's reset (so the next maze is the
    /// 2nd drawn, as the reference evaluator sees it). `vsn`: stream `testset/sN/index`.
    pub fn stream(&self, index: usize) -> MazeStream {
        match self.profile {
            Profile::Paper => MazeStream::paper(self.size, self.size, index as u64),
            Profile::Vsn => MazeStream::vsn(
                self.size,
                self.size,
                SeedTree::new(VSN_TESTSET_ROOT).child("testset").child(&format!("s{}", self.size)).index(index as u64),
            ),
        }
    }
}

/// Most mazes a run's own maze stream hands out.
pub const MAX_STREAM_MAZES: usize = 10_000_000;

/// Where a run's mazes come from: a test set's 100, or the run's own seeded stream of any
/// length (datasets for imitation learning and offline RL).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum MazeSource {
    /// Test maze `k` of a named test set.
    TestSet(TestSetName),
    /// Maze `k` is the first maze of stream `SeedTree(seed)/mazes/sSIZE/k` (the `vsn` profile),
    /// so any episode regenerates alone; the paths differ from the test sets' (`testset/...`,
    /// root 0), so the stream's mazes are drawn independently of them.
    Stream {
        /// Rooms per side.
        size: usize,
        /// The run's root seed.
        seed: u64,
    },
}

impl MazeSource {
    /// A run's source: the test set `name`, or with `stream` the seeded stream of its size
    /// (only `vsn-sN` names: the `paper` profile's mazes are PyMaze seeds, whose first 100 are
    /// the paper's test set).
    pub fn new(name: &str, stream: bool, seed: u64) -> Result<Self, WorldError> {
        let parsed = TestSetName::parse(name)?;
        match (stream, parsed.profile) {
            (false, _) => Ok(MazeSource::TestSet(parsed)),
            (true, Profile::Vsn) => Ok(MazeSource::Stream { size: parsed.size, seed }),
            (true, Profile::Paper) => Err(WorldError::NotAStream(name.to_string())),
        }
    }

    /// Rooms per side.
    pub fn size(&self) -> usize {
        match self {
            MazeSource::TestSet(t) => t.size,
            MazeSource::Stream { size, .. } => *size,
        }
    }

    /// How many mazes it holds.
    pub fn capacity(&self) -> usize {
        match self {
            MazeSource::TestSet(_) => TESTSET_MAZES,
            MazeSource::Stream { .. } => MAX_STREAM_MAZES,
        }
    }

    /// The seed-tree node maze `index` of a stream is drawn from (none for a test set's).
    pub fn maze_seed(&self, index: usize) -> Option<SeedTree> {
        match *self {
            MazeSource::TestSet(_) => None,
            MazeSource::Stream { size, seed } => Some(stream_node(seed, size, index)),
        }
    }

    /// The maze stream whose next maze is maze `index`.
    pub fn stream(&self, index: usize) -> MazeStream {
        match *self {
            MazeSource::TestSet(t) => t.stream(index),
            MazeSource::Stream { size, seed } => MazeStream::vsn(size, size, stream_node(seed, size, index)),
        }
    }

    /// The fingerprint a manifest records: a test set's ([`TestSet::fingerprint`]), or that
    /// of a stream's first `count` mazes (the same encoding).
    pub fn fingerprint(&self, count: usize) -> String {
        match self {
            MazeSource::TestSet(t) => TestSet::generate(*t).fingerprint(),
            MazeSource::Stream { size, .. } => {
                let name = TestSetName { profile: Profile::Vsn, size: *size };
                TestSet { name, mazes: (0..count).map(|k| self.stream(k).next_maze()).collect() }.fingerprint()
            }
        }
    }
}

/// Node `mazes/sSIZE/index` below a run's root seed: maze `index` of its stream is the first
/// maze drawn there (as test maze `index` of `vsn-sSIZE` is below `testset/sSIZE/index`).
fn stream_node(seed: u64, size: usize, index: usize) -> SeedTree {
    SeedTree::new(seed).child("mazes").child(&format!("s{size}")).index(index as u64)
}

/// A generated test set.
#[derive(Clone, Debug)]
pub struct TestSet {
    /// Its name.
    pub name: TestSetName,
    /// Its mazes, by index.
    pub mazes: Vec<MazeSpec>,
}

impl TestSet {
    /// Generates the named test set (100 mazes).
    pub fn generate(name: TestSetName) -> Self {
        let mazes = (0..TESTSET_MAZES).map(|i| name.stream(i).next_maze()).collect();
        TestSet { name, mazes }
    }

    /// Maze `index`, or an error naming the valid range.
    pub fn maze(&self, index: usize) -> Result<&MazeSpec, WorldError> {
        self.mazes.get(index).ok_or_else(|| WorldError::MazeOutOfRange {
            testset: self.name.name(),
            index,
            last: self.mazes.len() - 1,
        })
    }

    /// SHA-256 of one maze's canonical encoding (tag `vsn-maze-v1`, then the maze as in
    /// [`TestSet::fingerprint`]).
    pub fn maze_hash(maze: &MazeSpec) -> String {
        let mut h = CanonicalHasher::new("vsn-maze-v1");
        encode_maze(&mut h, maze);
        hex(&h.finish())
    }

    /// SHA-256 over the canonical encoding of every maze: tag `vsn-testset-v1`, the maze
    /// count, then per maze its rows, cols, edge count, each sorted edge as four u64
    /// (row, col, row, col) and the box yaw's f64 bits, all little-endian.
    pub fn fingerprint(&self) -> String {
        let mut h = CanonicalHasher::new("vsn-testset-v1");
        h.u64(self.mazes.len() as u64);
        for m in &self.mazes {
            encode_maze(&mut h, m);
        }
        hex(&h.finish())
    }
}

fn encode_maze(h: &mut CanonicalHasher, m: &MazeSpec) {
    let edges = m.layout.sorted_edges();
    h.u64(m.layout.rows as u64).u64(m.layout.cols as u64).u64(edges.len() as u64);
    for (a, b) in edges {
        h.u64(a.row as u64).u64(a.col as u64).u64(b.row as u64).u64(b.col as u64);
    }
    h.f64(m.box_yaw);
}
