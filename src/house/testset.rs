//! Named house test sets of episodes (start pose, goal category, the geodesic start distance in
//! the paper's band), fingerprinted like the maze test sets: `house-chair` and `house-multi`
//! ([`HOUSES_PER_SET`] houses, [`EPISODES_PER_HOUSE`] episodes in each), and `house-one` (the
//! paper's one-scene protocol: [`ONE_HOUSE_EPISODES`] episodes from random starts in one house).
//!
//! House `k` of every set is the first valid draw below `houses/k/attempt/A` (A = 0, 1, ...)
//! of the seed tree with root 0; the episodes of a set are drawn below `episodes/NAME/k`, so
//! the sets share their houses (`house-one`'s house is house 0 of the others).

use std::sync::{Arc, OnceLock};

use rayon::prelude::*;

use super::furnish::{Category, GOAL_CATEGORIES, furnish};
use super::nav::NavGrid;
use super::plan::{House, generate_plan};
use super::viewpoints::GoalSet;
use super::{AGENT_RADIUS, HouseError};
use crate::hash::{CanonicalHasher, hex};
use crate::seed::{Draws, SeedTree};

/// Houses in every set.
pub const HOUSES_PER_SET: usize = 20;
/// Episodes per house.
pub const EPISODES_PER_HOUSE: usize = 5;
/// Episodes of `house-one`, all in its one house (the paper's 100 test episodes).
pub const ONE_HOUSE_EPISODES: usize = 100;
/// Geodesic start distances of episodes, in metres: the range of pyRIL's one-scene chair set
/// (3.00–6.84 m, `paper-benchmark.md` B8).
pub const GEODESIC_BAND: (f64, f64) = (3.0, 6.84);
/// The smallest share of the free cells the main component must hold.
const MIN_MAIN_SHARE: f64 = 0.9;
/// The fewest chairs (with view points) a house must have.
const MIN_CHAIRS: usize = 2;
/// Start draws per episode before its category is given up.
const START_TRIES: usize = 20_000;
/// Categories drawn for an episode (each with [`START_TRIES`] start draws) before its house is
/// given up for the next valid one: a house can pass the validity rules and still have no start
/// that the band and Habitat's acceptance test let through (episode 7,357 of the `house-chair`
/// stream of seed 0 had none and searched forever).
const EPISODE_ROUNDS: usize = 16;

/// A named house test set.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum HouseSetName {
    /// Find a chair (pyRIL's `one_scene_chair`).
    Chair,
    /// Find one of the six goal categories present in the house (pyRIL's `one_scene_full`).
    Multi,
    /// Find a chair in one house from random starts, where training plays too (the paper's
    /// Table III protocol in one HM3D scene).
    One,
}

impl HouseSetName {
    /// Parses `house-chair`, `house-multi` or `house-one`.
    pub fn parse(name: &str) -> Result<Self, HouseError> {
        match name {
            "house-chair" => Ok(HouseSetName::Chair),
            "house-multi" => Ok(HouseSetName::Multi),
            "house-one" => Ok(HouseSetName::One),
            _ => Err(HouseError::UnknownTestSet(name.to_string())),
        }
    }

    /// Whether a name is meant as a house test set (starts with `house-`).
    pub fn is_house_name(name: &str) -> bool {
        name.starts_with("house-")
    }

    /// The canonical name.
    pub fn name(self) -> &'static str {
        match self {
            HouseSetName::Chair => "house-chair",
            HouseSetName::Multi => "house-multi",
            HouseSetName::One => "house-one",
        }
    }

    /// Its houses and the episodes in each.
    pub fn shape(self) -> (usize, usize) {
        match self {
            HouseSetName::Chair | HouseSetName::Multi => (HOUSES_PER_SET, EPISODES_PER_HOUSE),
            HouseSetName::One => (1, ONE_HOUSE_EPISODES),
        }
    }

    /// Its episodes, known without generating it.
    pub fn episodes(self) -> usize {
        let (houses, per_house) = self.shape();
        houses * per_house
    }
}

/// The seed-tree node of house `index` of the test sets.
pub fn house_node(index: usize) -> SeedTree {
    SeedTree::new(0).child("houses").index(index as u64)
}

/// A valid house with its navigation grid and its goals, built once per category.
#[derive(Debug)]
pub struct HouseWorld {
    /// The house.
    pub house: House,
    /// Its free space for the agent.
    pub grid: NavGrid,
    /// The seed-tree attempt that gave the first valid house.
    pub attempt: u64,
    goals: [OnceLock<Option<GoalSet>>; GOAL_CATEGORIES.len()],
}

impl HouseWorld {
    /// The first valid house below `node` (see the module's rules).
    pub fn generate(node: &SeedTree) -> HouseWorld {
        HouseWorld::generate_from(node, 0)
    }

    /// The first valid house below `node` from attempt `first` on.
    fn generate_from(node: &SeedTree, first: u64) -> HouseWorld {
        (first..)
            .find_map(|attempt| {
                let n = node.child("attempt").index(attempt);
                let mut house = generate_plan(&n)?;
                furnish(&mut house, &mut n.child("furniture").stream());
                HouseWorld::checked(house, attempt)
            })
            .expect("an unbounded search ends with a valid house")
    }

    /// A house with its grid and goals, when it passes the validity rules: one main component
    /// with at least 90 % of the free cells, at least two chairs with view points, and starts
    /// in the geodesic band.
    pub fn checked(house: House, attempt: u64) -> Option<HouseWorld> {
        let grid = NavGrid::new(&house, AGENT_RADIUS);
        let (free, main) = grid.counts();
        if (main as f64) < MIN_MAIN_SHARE * free as f64 {
            return None;
        }
        let world = HouseWorld { house, grid, attempt, goals: Default::default() };
        let chairs = world.goal(Category::Chair)?;
        if chairs.instances.len() < MIN_CHAIRS || !world.reaches_band(chairs) {
            return None;
        }
        Some(world)
    }

    /// The goals of `category` (built on first use), or `None` when the house has no instance
    /// of it with a view point.
    pub fn goal(&self, category: Category) -> Option<&GoalSet> {
        let slot = &self.goals[category.goal_id()?];
        slot.get_or_init(|| GoalSet::new(&self.house, &self.grid, category)).as_ref()
    }

    /// Whether some main-component cell lies in the geodesic band of `goal`.
    fn reaches_band(&self, goal: &GoalSet) -> bool {
        self.grid.main_cells().iter().any(|&c| in_band(goal.field_at(&self.grid, c)))
    }
}

fn in_band(d: f64) -> bool {
    (GEODESIC_BAND.0..=GEODESIC_BAND.1).contains(&d)
}

/// One episode: where the agent starts and what it must find.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct Episode {
    /// The house's index in the set.
    pub house: usize,
    /// Start position (x, z), a free cell's centre.
    pub start: [f64; 2],
    /// Start yaw in radians.
    pub yaw: f64,
    /// The goal category.
    pub category: Category,
    /// Geodesic distance from the start to the nearest view point (SPL's d₀).
    pub geodesic: f64,
    /// Euclidean distance from the start to the nearest goal instance's centre.
    pub euclidean: f64,
    /// That instance's id.
    pub closest_goal: u32,
}

/// A generated house test set.
#[derive(Debug)]
pub struct HouseSet {
    /// Its name.
    pub name: HouseSetName,
    /// Its houses.
    pub houses: Vec<Arc<HouseWorld>>,
    /// Its episodes, house by house.
    pub episodes: Vec<Episode>,
}

impl HouseSet {
    /// Generates the named set (houses in parallel; the result does not depend on threads).
    pub fn generate(name: HouseSetName) -> HouseSet {
        let (houses, episodes): (Vec<Arc<HouseWorld>>, Vec<Vec<Episode>>) = (0..name.shape().0)
            .into_par_iter()
            .map(|k| {
                let (world, episodes) = house_with_episodes(&house_node(k), |world| sample_episodes(name, k, world));
                (Arc::new(world), episodes)
            })
            .unzip();
        HouseSet { name, houses, episodes: episodes.into_iter().flatten().collect() }
    }

    /// Episode `index`, or an error naming the valid range.
    pub fn episode(&self, index: usize) -> Result<&Episode, HouseError> {
        self.episodes.get(index).ok_or_else(|| HouseError::EpisodeOutOfRange {
            testset: self.name.name().to_string(),
            index,
            last: self.episodes.len() - 1,
        })
    }

    /// SHA-256 of one house's canonical encoding (tag `vsn-house-v1`).
    pub fn house_hash(house: &House) -> String {
        let mut h = CanonicalHasher::new("vsn-house-v1");
        encode_house(&mut h, house);
        hex(&h.finish())
    }

    /// SHA-256 over the canonical encoding of every house and episode: tag `vsn-houseset-v1`,
    /// the name, the house count, each house (rooms, walls, doors, objects, thickness, height,
    /// extent as u64 codes and f64 bits), the episode count and each episode's fields, all
    /// little-endian.
    pub fn fingerprint(&self) -> String {
        let mut h = CanonicalHasher::new("vsn-houseset-v1");
        h.bytes(self.name.name().as_bytes()).u64(self.houses.len() as u64);
        for w in &self.houses {
            encode_house(&mut h, &w.house);
        }
        h.u64(self.episodes.len() as u64);
        for e in &self.episodes {
            h.u64(e.house as u64).f64(e.start[0]).f64(e.start[1]).f64(e.yaw).u64(e.category.code());
            h.f64(e.geodesic).f64(e.euclidean).u64(u64::from(e.closest_goal));
        }
        hex(&h.finish())
    }
}

fn encode_house(h: &mut CanonicalHasher, house: &House) {
    h.u64(house.rooms.len() as u64);
    for r in &house.rooms {
        h.u64(r.kind.code()).f64(r.min[0]).f64(r.min[1]).f64(r.max[0]).f64(r.max[1]);
    }
    h.u64(house.walls.len() as u64);
    for w in &house.walls {
        h.f64(w.min[0]).f64(w.min[1]).f64(w.max[0]).f64(w.max[1]);
    }
    h.u64(house.doors.len() as u64);
    for d in &house.doors {
        h.f64(d.center[0]).f64(d.center[1]).f64(d.width).bool(d.along_x).u64(d.rooms[0] as u64).u64(d.rooms[1] as u64);
    }
    h.u64(house.objects.len() as u64);
    for o in &house.objects {
        let f = &o.footprint;
        h.u64(o.category.code()).u64(u64::from(o.instance)).u64(o.room as u64);
        h.f64(f.center[0])
            .f64(f.center[1])
            .f64(f.yaw)
            .f64(f.half[0])
            .f64(f.half[1])
            .f64(o.height)
            .u64(u64::from(o.variant));
    }
    h.f64(house.wall_thickness).f64(house.wall_height).f64(house.extent[0]).f64(house.extent[1]);
}

/// The episodes of house `k` in set `name`: for each, a category (chair, or one of the house's
/// goal categories), then start cells drawn uniformly from the main component until the
/// geodesic distance is in the band and, for near-straight paths (geodesic / Euclidean < 1.05),
/// Habitat's acceptance test `p = 20·(ratio − 0.98)²` passes; yaw ~ U[0, 2π).
/// `None` when one of them finds no start (see [`draw_episode`]).
fn sample_episodes(name: HouseSetName, k: usize, world: &HouseWorld) -> Option<Vec<Episode>> {
    let mut rng = SeedTree::new(0).child("episodes").child(name.name()).index(k as u64).stream();
    let cells = world.grid.main_cells();
    (0..name.shape().1).map(|_| draw_episode(&mut rng, name, world, &cells, k)).collect()
}

/// The first valid house below `node` whose episodes `draw` finds, with them: the next valid
/// house (the next attempt below `node`) each time `draw` finds none in one.
fn house_with_episodes<E>(node: &SeedTree, draw: impl Fn(&HouseWorld) -> Option<E>) -> (HouseWorld, E) {
    let mut world = HouseWorld::generate(node);
    loop {
        if let Some(episodes) = draw(&world) {
            return (world, episodes);
        }
        world = HouseWorld::generate_from(node, world.attempt + 1);
    }
}

/// One episode of house `k` by the goal rule of `name` (see [`sample_episodes`]): a category,
/// then a start drawn from `cells` (the main component's), again until one is accepted; `None`
/// after [`EPISODE_ROUNDS`] categories without one.
fn draw_episode(
    rng: &mut impl Draws,
    name: HouseSetName,
    world: &HouseWorld,
    cells: &[[usize; 2]],
    k: usize,
) -> Option<Episode> {
    let present: Vec<Category> = match name {
        HouseSetName::Chair | HouseSetName::One => vec![Category::Chair],
        HouseSetName::Multi => {
            GOAL_CATEGORIES.into_iter().filter(|&c| world.goal(c).is_some_and(|g| world.reaches_band(g))).collect()
        }
    };
    let centre_of = |i: u32| world.house.objects[i as usize - 1].footprint.center;
    if present.is_empty() {
        return None;
    }
    (0..EPISODE_ROUNDS).find_map(|_| {
        let category = present[rng.randint(present.len() as u32) as usize];
        let goal = world.goal(category)?;
        sample_start(rng, &world.grid, cells, goal, &centre_of, GEODESIC_BAND, k)
    })
}

/// Episode `index` of a stream below `node` (a training env's, or a recorded stream's) by the
/// goal rule of `name`, drawn from `node/index/episode`. For `house-one`, a random start in its
/// one house (its `house` field is 0). Otherwise in a fresh house: house `node/index`, the first
/// valid draw below it as a test set's house is (or the next valid one when that has no start
/// to draw), and its `house` field is `index`.
pub fn streamed_episode(node: &SeedTree, index: u64, name: HouseSetName) -> (Arc<HouseWorld>, Episode) {
    let at = node.index(index);
    if name == HouseSetName::One {
        let world = one_house();
        let cells = world.grid.main_cells();
        let mut rng = at.child("episode").stream();
        // The house's 100 test episodes were drawn from these rules, so accepted starts exist
        // and each round of draws finds one unless all of its 320,000 draws miss them.
        let episode = std::iter::repeat_with(|| draw_episode(&mut rng, name, &world, &cells, 0))
            .find_map(|e| e)
            .expect("house-one has accepted starts");
        return (world, episode);
    }
    let (world, episode) = house_with_episodes(&at, |world| {
        let cells = world.grid.main_cells();
        draw_episode(&mut at.child("episode").stream(), name, world, &cells, index as usize)
    });
    (Arc::new(world), episode)
}

/// `house-one`'s house, generated once per process.
fn one_house() -> Arc<HouseWorld> {
    static HOUSE: OnceLock<Arc<HouseWorld>> = OnceLock::new();
    HOUSE.get_or_init(|| HouseSet::generate(HouseSetName::One).houses[0].clone()).clone()
}

/// The Euclidean distance from `p` to the nearest goal instance's centre, and that instance
/// (the first on a tie).
pub fn nearest_instance(goal: &GoalSet, centre_of: &dyn Fn(u32) -> [f64; 2], p: [f64; 2]) -> (f64, u32) {
    goal.instances
        .iter()
        .map(|&i| {
            let c = centre_of(i);
            let (dx, dz) = (c[0] - p[0], c[1] - p[1]);
            ((dx * dx + dz * dz).sqrt(), i)
        })
        .fold((f64::INFINITY, 0), |best, x| if x.0 < best.0 { x } else { best })
}

/// Draws one episode's start for `goal` on `grid` (see [`sample_episodes`]'s rules) from
/// `cells`, the grid's [`NavGrid::main_cells`] (listed once by the caller), with the geodesic
/// start distance in `band`; `centre_of` gives a goal instance's centre. `None` after
/// [`START_TRIES`] draws.
pub fn sample_start(
    rng: &mut impl Draws,
    grid: &NavGrid,
    cells: &[[usize; 2]],
    goal: &GoalSet,
    centre_of: &dyn Fn(u32) -> [f64; 2],
    band: (f64, f64),
    house: usize,
) -> Option<Episode> {
    if cells.is_empty() {
        return None;
    }
    for _ in 0..START_TRIES {
        let cell = cells[rng.randint(cells.len() as u32) as usize];
        let start = grid.centre(cell);
        let geodesic = goal.distance(grid, start);
        if !(band.0..=band.1).contains(&geodesic) {
            continue;
        }
        let (euclidean, closest_goal) = nearest_instance(goal, centre_of, start);
        let ratio = geodesic / euclidean;
        if ratio < 1.05 && rng.random_sample() > 20.0 * (ratio - 0.98) * (ratio - 0.98) {
            continue;
        }
        let yaw = rng.uniform(0.0, std::f64::consts::TAU);
        return Some(Episode { house, start, yaw, category: goal.category, geodesic, euclidean, closest_goal });
    }
    None
}
