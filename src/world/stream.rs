//! Where mazes come from: the `paper` profile's single MT19937 stream per seed (with the
//! reference's exact draw order) or the `vsn` profile's independent `SeedTree` streams.

use super::WorldError;
use super::maze::{MazeLayout, generate_layout};
use crate::seed::{Draws, RandomState, SeedTree, gym_np_random};

/// How the world draws its random numbers.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum Profile {
    /// The reference's RNG: gym-seeded MT19937, its exact draw order, and the domain
    /// randomisation draws that change nothing but consume numbers (at reset and every step).
    Paper,
    /// The same world rules with every maze drawn from its own `SeedTree` stream.
    Vsn,
}

impl Profile {
    /// Every profile, in listing order.
    pub const ALL: [Profile; 2] = [Profile::Paper, Profile::Vsn];

    /// The profile's name.
    pub fn name(self) -> &'static str {
        match self {
            Profile::Paper => "paper",
            Profile::Vsn => "vsn",
        }
    }

    /// Parses a profile name.
    pub fn parse(name: &str) -> Result<Self, WorldError> {
        Profile::ALL.into_iter().find(|p| p.name() == name).ok_or_else(|| WorldError::UnknownProfile(name.to_string()))
    }
}

/// One episode's maze: its layout and the goal box's yaw.
#[derive(Clone, Debug, PartialEq)]
pub struct MazeSpec {
    /// The layout.
    pub layout: MazeLayout,
    /// The box's yaw, in radians.
    pub box_yaw: f64,
}

/// Doubles the reference's domain randomisation draws at every `reset()` after the box yaw:
/// sky_color, light_pos, light_color, light_ambient (3 each), the box's obj_color_bias (3),
/// the agent's cam_height, cam_fwd_disp, cam_pitch, cam_fov_y (1 each).
const RESET_DR_DOUBLES: usize = 4 * 3 + 3 + 4;
/// Doubles drawn at every `step()`: forward_step, forward_drift, turn_step.
const STEP_DR_DOUBLES: usize = 3;

enum Source {
    Paper(RandomState),
    Vsn { tree: SeedTree, next: u64 },
}

/// A sequence of mazes of one size, as one environment instance would draw them.
pub struct MazeStream {
    rows: usize,
    cols: usize,
    source: Source,
}

impl MazeStream {
    /// The reference's stream for `PyMaze(seed=seed)`: the constructor's `reset()` has
    /// already drawn (and discarded) the first maze, so the next [`MazeStream::next_maze`]
    /// is the one `problem.test()` evaluates.
    pub fn paper(rows: usize, cols: usize, seed: u64) -> Self {
        let mut stream = MazeStream { rows, cols, source: Source::Paper(gym_np_random(seed)) };
        stream.next_maze();
        stream
    }

    /// A `vsn` stream: maze k is the first maze drawn from `tree/k`, so it does not depend on
    /// how long earlier episodes were.
    pub fn vsn(rows: usize, cols: usize, tree: SeedTree) -> Self {
        MazeStream { rows, cols, source: Source::Vsn { tree, next: 0 } }
    }

    /// Draws the next maze, with every draw the reference's `reset()` makes.
    pub fn next_maze(&mut self) -> MazeSpec {
        match &mut self.source {
            Source::Paper(rng) => {
                let spec = draw_maze(rng, self.rows, self.cols);
                for _ in 0..RESET_DR_DOUBLES {
                    rng.random_sample();
                }
                spec
            }
            Source::Vsn { tree, next } => {
                let mut rng = tree.index(*next).stream();
                *next += 1;
                draw_maze(&mut rng, self.rows, self.cols)
            }
        }
    }

    /// Consumes the draws the reference makes at every `step()` (none in the `vsn` profile).
    pub fn step_draws(&mut self) {
        if let Source::Paper(rng) = &mut self.source {
            for _ in 0..STEP_DR_DOUBLES {
                rng.random_sample();
            }
        }
    }
}

/// DFS layout, then the box's yaw `uniform(-π, π)` (the texture picks in between draw nothing).
fn draw_maze<R: Draws>(rng: &mut R, rows: usize, cols: usize) -> MazeSpec {
    let layout = generate_layout(rng, rows, cols);
    let box_yaw = rng.uniform(-std::f64::consts::PI, std::f64::consts::PI);
    MazeSpec { layout, box_yaw }
}
