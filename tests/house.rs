//! The indoor world and task: house test sets (regeneration, validity), geodesics against an
//! exact visibility graph, motion without sliding, the triangle renderer's determinism,
//! view points against the instance view, the random agent's evaluation and the CLI's errors.

mod common;

use std::process::{Command, Output};
use std::sync::Arc;

use vsn::eval::{Evaluation, evaluate};
use vsn::house::{
    AGENT_RADIUS, Category, EPISODES_PER_HOUSE, GEODESIC_BAND, GOAL_CATEGORIES, HOUSES_PER_SET, House, HouseSet,
    HouseSetName, HouseWorld, NavGrid, ONE_HOUSE_EPISODES, Obb, Room, RoomType, Wall, segment_hits_obb,
    streamed_episode,
};
use vsn::objectnav::{HouseEnv, IndoorAction, ObjectNavConfig, StopRule};
use vsn::task::ObjectNav;
use vsn::task::house::{HouseAgent, HouseRunConfig, HouseSource};

/// The run configuration of `agent` on house-chair's episodes under `task`.
fn house_run(agent: &HouseAgent, seed: u64, task: ObjectNavConfig) -> HouseRunConfig {
    HouseRunConfig {
        testset: "house-chair".into(),
        agent: agent.name().into(),
        seed,
        task,
        episodes: 100,
        shard: None,
        stream: false,
        episodes_per_file: 1,
        images: false,
        image_compression: None,
        policy: None,
        external: None,
    }
}

/// `agent` on every episode of house-chair.
fn evaluated(agent: HouseAgent, seed: u64, task: ObjectNavConfig) -> Evaluation<ObjectNav> {
    evaluate::<ObjectNav>(&house_run(&agent, seed, task), Some(agent), &|| {}).unwrap()
}
use vsn::render::{IndoorRenderer, Mesh, house_mesh, rasterize};
use vsn::seed::{Draws, SeedTree};
use vsn::sim::{CONTACT_GAP, IndoorCollision};

/// The fingerprints docs/objectnav.md lists; they change only on purpose.
const HOUSE_CHAIR: &str = "d2cd50df6cf8dea3b1ff14e5e9847c41c9e5ae000e4e34a5bb2a88396f7a7462";
const HOUSE_MULTI: &str = "976d314bd5ff9e9f75c4680de76ee48228ba63e456f6e614cfd0501a4d29501b";
const HOUSE_ONE: &str = "775de255b78b7e6b507f87c2bc6f3a21f74ee26efbdf02e591162ce357795973";
/// Golden pixels (`vsn house render --episode 15 --hash`, then with `--actions` "3 3 1": look
/// up twice, turn left), made in release; .ci/run checks them in the debug profile too.
const EPISODE_15_START: &str = "c7d5f8e9b9d48b6292ef344f1a437a587de3ac98d82be883d4995be31c2743d0";
const EPISODE_15_LOOKING_UP: &str = "e6f45381871e92f30cb22e8602cdeeab47566ed99409ed93698c6c4019a54759";

fn pool(threads: usize) -> rayon::ThreadPool {
    rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap()
}

#[test]
fn house_test_sets_regenerate_bit_identically_on_any_thread_count() {
    for (name, pinned) in
        [(HouseSetName::Chair, HOUSE_CHAIR), (HouseSetName::Multi, HOUSE_MULTI), (HouseSetName::One, HOUSE_ONE)]
    {
        let one = pool(1).install(|| HouseSet::generate(name));
        let two = pool(2).install(|| HouseSet::generate(name));
        assert_eq!(one.fingerprint(), two.fingerprint());
        assert_eq!(
            one.fingerprint(),
            pinned,
            "{} changed: update docs/objectnav.md's fingerprint on purpose",
            name.name()
        );
        assert_eq!(one.episodes.len(), name.episodes());
        assert_eq!(HouseSource::capacity_of(name, false), name.episodes(), "a set's size, known without generating it");
    }
    assert_eq!(HouseSetName::Chair.episodes(), HOUSES_PER_SET * EPISODES_PER_HOUSE);
    assert_eq!(HouseSetName::One.episodes(), ONE_HOUSE_EPISODES);
}

/// `house-one` (Table III's protocol): 100 chair episodes from random starts in one house,
/// house 0 of the other sets; its stream (training's and `vsn record --mazes house-one`'s) draws
/// more starts in that house, none of them a test episode.
#[test]
fn house_one_is_one_house_with_random_starts_and_its_stream_stays_in_it() {
    let one = HouseSet::generate(HouseSetName::One);
    let chair = HouseSet::generate(HouseSetName::Chair);
    assert_eq!(one.houses.len(), 1);
    let hash = HouseSet::house_hash(&one.houses[0].house);
    assert_eq!(hash, HouseSet::house_hash(&chair.houses[0].house), "house 0 of house-chair");
    let world = &one.houses[0];
    let chairs = world.goal(Category::Chair).unwrap();
    for e in &one.episodes {
        assert_eq!((e.house, e.category), (0, Category::Chair));
        assert!((GEODESIC_BAND.0..=GEODESIC_BAND.1).contains(&e.geodesic), "{e:?}");
        assert_eq!(chairs.distance(&world.grid, e.start), e.geodesic);
    }
    let starts: std::collections::BTreeSet<_> =
        one.episodes.iter().map(|e| (e.start.map(f64::to_bits), e.yaw.to_bits())).collect();
    assert_eq!(starts.len(), one.episodes.len(), "every test episode starts somewhere else");
    let node = SeedTree::new(3).child("train").child("houses").index(1);
    let mut streamed = std::collections::BTreeSet::new();
    for k in 0..40 {
        let (w, e) = streamed_episode(&node, k, HouseSetName::One);
        assert!(Arc::ptr_eq(&w, &streamed_episode(&node, k, HouseSetName::One).0), "the house is built once");
        assert_eq!(HouseSet::house_hash(&w.house), hash);
        assert_eq!(streamed_episode(&node, k, HouseSetName::One).1, e, "a stream episode is a function of its seed");
        assert!((GEODESIC_BAND.0..=GEODESIC_BAND.1).contains(&e.geodesic) && e.category == Category::Chair);
        assert!(
            !starts.contains(&(e.start.map(f64::to_bits), e.yaw.to_bits())),
            "stream episode {k} is a test episode"
        );
        streamed.insert(e.start.map(f64::to_bits));
    }
    assert!(streamed.len() > 30, "random starts: {} of 40 distinct", streamed.len());
}

#[test]
fn every_house_and_episode_keeps_the_validity_rules() {
    let set = HouseSet::generate(HouseSetName::Multi);
    let mut categories = std::collections::BTreeSet::new();
    for world in &set.houses {
        let (free, main) = world.grid.counts();
        assert!(main as f64 >= 0.9 * free as f64);
        let chairs = world.goal(Category::Chair).unwrap();
        assert!(chairs.instances.len() >= 2);
        for goal in GOAL_CATEGORIES.iter().filter_map(|&c| world.goal(c)) {
            // Every view point is a main-component cell within 1 m of its own instance.
            for v in &goal.view_points {
                assert!(world.grid.is_main(v.cell));
                let object = &world.house.objects[v.instance as usize - 1];
                assert_eq!(object.category, goal.category);
                assert!(object.footprint.distance(v.position) <= 1.0);
            }
            for &i in &goal.instances {
                assert!(goal.view_points.iter().any(|v| v.instance == i), "instance {i} without view points");
            }
        }
    }
    let collision: Vec<IndoorCollision> =
        set.houses.iter().map(|w| IndoorCollision::new(&w.house, AGENT_RADIUS)).collect();
    for e in &set.episodes {
        categories.insert(e.category);
        let world = &set.houses[e.house];
        assert!((GEODESIC_BAND.0..=GEODESIC_BAND.1).contains(&e.geodesic), "{e:?}");
        assert!(world.grid.is_main(world.grid.cell_of(e.start).unwrap()));
        assert!(collision[e.house].clearance(e.start) > AGENT_RADIUS);
        // d0 for SPL is the distance at reset: the episode's geodesic distance, exactly.
        let env = HouseEnv::new(world.clone(), e.clone(), ObjectNavConfig::default()).unwrap();
        assert_eq!(env.result().geodesic, e.geodesic);
        assert_eq!(world.goal(e.category).unwrap().distance(&world.grid, e.start), e.geodesic);
    }
    assert!(categories.len() >= 5, "house-multi asks for {categories:?}");
}

/// A valid house can still have no start that the band and Habitat's acceptance test let
/// through: episode 7,357 of the `house-chair` stream of seed 0 is one (its first valid house),
/// and the draw searched forever. It is now played in the next valid house below its node.
#[test]
fn a_stream_episode_whose_house_has_no_start_moves_to_the_next_house() {
    let node = SeedTree::new(0).child("houses").child("house-chair");
    let first = HouseWorld::generate(&node.index(7357));
    let (world, episode) = streamed_episode(&node, 7357, HouseSetName::Chair);
    assert!(world.attempt > first.attempt, "episode 7357 is drawn in its first valid house");
    assert!((GEODESIC_BAND.0..=GEODESIC_BAND.1).contains(&episode.geodesic), "{episode:?}");
    assert_eq!(world.goal(Category::Chair).unwrap().distance(&world.grid, episode.start), episode.geodesic);
    // Its neighbours keep their first valid house.
    for k in [7356, 7358] {
        let (world, _) = streamed_episode(&node, k, HouseSetName::Chair);
        assert_eq!(world.attempt, HouseWorld::generate(&node.index(k)).attempt);
    }
}

/// A small hand-made house: two rooms side by side (4 m × 3 m each), a wall between them with
/// a 1 m door, and a table in the left room.
fn small_house() -> House {
    let t = 0.1;
    let wall = |min: [f64; 2], max: [f64; 2]| Wall { min, max };
    House {
        rooms: vec![
            Room { kind: RoomType::Living, min: [0.0, 0.0], max: [4.0, 3.0] },
            Room { kind: RoomType::Kitchen, min: [4.0, 0.0], max: [8.0, 3.0] },
        ],
        walls: vec![
            wall([-0.05, -0.05], [8.05, 0.05]),
            wall([-0.05, 2.95], [8.05, 3.05]),
            wall([-0.05, -0.05], [0.05, 3.05]),
            wall([7.95, -0.05], [8.05, 3.05]),
            wall([4.0 - t / 2.0, -0.05], [4.0 + t / 2.0, 1.6]),
            wall([4.0 - t / 2.0, 2.6], [4.0 + t / 2.0, 3.05]),
        ],
        doors: Vec::new(),
        objects: vec![vsn::house::Object {
            category: Category::Table,
            instance: 1,
            room: 0,
            footprint: Obb::aligned([1.5, 0.9], [2.7, 1.8]),
            height: 0.75,
            variant: 0,
        }],
        wall_thickness: t,
        wall_height: 2.5,
        extent: [8.0, 3.0],
    }
}

/// Shortest paths for a disc of `radius` among axis-aligned rectangles, by an exact method
/// of its own: a visibility graph over the vertices of 32-gons circumscribed about each
/// rectangle corner's rounded corner (so it is never shorter than the truth and at most
/// r·(1/cos(π/32) − 1) longer per bend), with exact segment-to-rectangle clearance tests.
fn visibility_graph_distance(obstacles: &[Obb], radius: f64, from: [f64; 2], to: [f64; 2]) -> f64 {
    let clear = |p: [f64; 2], q: [f64; 2]| obstacles.iter().all(|o| segment_distance_to_rect(p, q, o) >= radius);
    let ring = (radius + 1e-6) / (std::f64::consts::PI / 32.0).cos();
    let mut nodes = vec![from, to];
    for o in obstacles {
        for c in o.corners() {
            for k in 0..32 {
                let a = (k as f64 + 0.5) * std::f64::consts::TAU / 32.0;
                let p = [c[0] + ring * a.cos(), c[1] + ring * a.sin()];
                if obstacles.iter().all(|o| o.distance(p) >= radius) {
                    nodes.push(p);
                }
            }
        }
    }
    let n = nodes.len();
    let mut dist = vec![f64::INFINITY; n];
    let mut done = vec![false; n];
    dist[0] = 0.0;
    for _ in 0..n {
        let Some(u) = (0..n).filter(|&i| !done[i] && dist[i].is_finite()).min_by(|&a, &b| dist[a].total_cmp(&dist[b]))
        else {
            break;
        };
        done[u] = true;
        if u == 1 {
            break;
        }
        for v in 0..n {
            if !done[v] {
                let d = dist[u] + (nodes[u][0] - nodes[v][0]).hypot(nodes[u][1] - nodes[v][1]);
                if d < dist[v] && clear(nodes[u], nodes[v]) {
                    dist[v] = d;
                }
            }
        }
    }
    dist[1]
}

/// Distance between a segment and an axis-aligned rectangle.
fn segment_distance_to_rect(p: [f64; 2], q: [f64; 2], o: &Obb) -> f64 {
    if segment_hits_obb(p, q, o) {
        return 0.0;
    }
    let point_to_segment = |x: [f64; 2]| {
        let (dx, dz) = (q[0] - p[0], q[1] - p[1]);
        let len2 = dx * dx + dz * dz;
        let t = if len2 == 0.0 { 0.0 } else { (((x[0] - p[0]) * dx + (x[1] - p[1]) * dz) / len2).clamp(0.0, 1.0) };
        (x[0] - p[0] - t * dx).hypot(x[1] - p[1] - t * dz)
    };
    let corners = o.corners().map(point_to_segment).into_iter().fold(f64::INFINITY, f64::min);
    corners.min(o.distance(p)).min(o.distance(q))
}

#[test]
fn grid_geodesics_match_an_exact_visibility_graph() {
    let house = small_house();
    let grid = NavGrid::new(&house, AGENT_RADIUS);
    let obstacles: Vec<Obb> =
        house.walls.iter().map(|w| w.footprint()).chain(house.objects.iter().map(|o| o.footprint)).collect();
    let goal_cell = grid.cell_of([7.0, 0.6]).unwrap();
    let goal = grid.centre(goal_cell);
    let field = grid.field(&[goal_cell]);
    let mut worst: f64 = 0.0;
    let mut checked = 0;
    for (x, z) in
        [(0.6, 0.6), (0.6, 2.4), (2.1, 0.5), (2.1, 2.4), (3.5, 1.3), (1.0, 1.35), (5.0, 2.5), (6.5, 2.2), (3.0, 0.4)]
    {
        let p = grid.centre(grid.cell_of([x, z]).unwrap());
        if !grid.is_free(grid.cell_of(p).unwrap()) {
            continue;
        }
        let exact = visibility_graph_distance(&obstacles, AGENT_RADIUS, p, goal);
        let on_grid = grid.distance_at(&field, p);
        assert!(exact.is_finite() && on_grid.is_finite(), "({x}, {z})");
        // 16-neighbour moves: at most 2.7 % long on straight stretches, plus a few cells of
        // discretisation around the door's corners.
        let error = on_grid - exact;
        assert!(error > -0.12 && error < 0.03 * exact + 0.12, "({x}, {z}): grid {on_grid} exact {exact}");
        worst = worst.max(error.abs() / exact);
        checked += 1;
    }
    assert!(checked >= 8);
    eprintln!("worst relative difference {worst:.4} over {checked} points");
}

#[test]
fn forward_steps_stop_at_the_first_contact_without_sliding() {
    let house = small_house();
    let collision = IndoorCollision::new(&house, AGENT_RADIUS);
    // Facing the left outer wall (inner face x = 0.05) from 0.1 m beyond contact.
    let start = [0.05 + AGENT_RADIUS + 0.1, 0.5];
    let r = collision.step(start, std::f64::consts::PI, 0.25);
    assert!(r.collided);
    assert!((r.position[0] - (start[0] - 0.1 + CONTACT_GAP)).abs() < 1e-9, "{r:?}");
    assert_eq!(r.position[1], start[1]);
    // At 45° into the wall the agent stops on its heading: no sliding along the wall.
    let r = collision.step(start, 3.0 * std::f64::consts::FRAC_PI_4, 0.25);
    assert!(r.collided);
    let moved = (r.position[0] - start[0]).hypot(r.position[1] - start[1]);
    assert!((moved - (0.1 * std::f64::consts::SQRT_2 - CONTACT_GAP)).abs() < 1e-6, "{moved}");
    // An open step is taken whole.
    let r = collision.step([2.0, 2.5], 0.0, 0.25);
    assert!(!r.collided);
    assert_eq!(r.position, [2.25, 2.5]);
}

#[test]
fn random_walks_never_enter_an_obstacle_and_pitch_is_clamped() {
    let set = HouseSet::generate(HouseSetName::Chair);
    for k in [0, 7, 33, 58, 91] {
        let e = set.episodes[k].clone();
        let world = set.houses[e.house].clone();
        let collision = IndoorCollision::new(&world.house, AGENT_RADIUS);
        let config = ObjectNavConfig { max_steps: 3000, stop: StopRule::Action, ..ObjectNavConfig::default() };
        let mut env = HouseEnv::new(world, e, config).unwrap();
        let mut draws = vsn::seed::SeedTree::new(5).index(k as u64).stream();
        let mut collided = 0;
        for _ in 0..2000 {
            // Mostly forward, no STOP: a long walk that meets walls and furniture.
            let id = [1, 1, 1, 2, 3, 4, 5][draws.randint(7) as usize];
            let s = env.step(IndoorAction::from_id(id, StopRule::Action).unwrap()).unwrap();
            collided += usize::from(s.collided);
            assert!(collision.clearance(s.position) >= AGENT_RADIUS - 1e-7, "{s:?}");
            assert!(s.pitch.abs() <= 60f64.to_radians() + 1e-12);
            assert!(s.dtg.is_finite(), "every reachable point projects onto the free space: {s:?}");
        }
        assert!(collided > 10, "the walk should meet obstacles ({collided})");
    }
    let e = set.episodes[0].clone();
    let mut env = HouseEnv::new(set.houses[e.house].clone(), e, ObjectNavConfig::default()).unwrap();
    for _ in 0..4 {
        env.step(IndoorAction::LookUp).unwrap();
    }
    assert_eq!(env.pitch(), 2.0 * 30f64.to_radians());
    assert!(IndoorAction::from_id(5, StopRule::Oracle).is_err());
    assert_eq!(IndoorAction::from_id(0, StopRule::Action).unwrap(), IndoorAction::Stop);
}

#[test]
fn frames_are_identical_on_any_thread_count_and_culling_changes_no_pixel() {
    let set = HouseSet::generate(HouseSetName::Chair);
    let world = &set.houses[3];
    let renderer = IndoorRenderer::new(&world.house);
    let poses: Vec<([f64; 2], f64, f64)> = set
        .episodes
        .iter()
        .filter(|e| e.house == 3)
        .flat_map(|e| [(e.start, e.yaw, 0.0), (e.start, e.yaw + 1.0, -0.5)])
        .collect();
    let draw = |threads: usize| -> Vec<[u8; 32]> {
        use rayon::prelude::*;
        pool(threads).install(|| {
            poses.par_iter().map(|&(p, y, t)| renderer.render(p, y, t, [224, 224]).image.sha256()).collect()
        })
    };
    assert_eq!(draw(1), draw(2));
    let e = set.episodes[15].clone();
    assert_eq!(e.house, 3);
    let config = ObjectNavConfig { observation: Some([224, 224]), ..ObjectNavConfig::default() };
    let mut env = HouseEnv::new(set.houses[3].clone(), e, config).unwrap();
    let hex = |env: &HouseEnv| vsn::hash::hex(&env.frame().unwrap().image.sha256());
    assert_eq!(hex(&env), EPISODE_15_START, "golden pixels changed: regenerate them on purpose");
    for id in [3, 3, 1] {
        env.step(IndoorAction::from_id(id, StopRule::Oracle).unwrap()).unwrap();
    }
    assert_eq!(hex(&env), EPISODE_15_LOOKING_UP);
    // Every box is closed, so back faces are hidden anyway: a two-sided mesh gives the same frame.
    let mut two_sided: Mesh = house_mesh(&world.house);
    for t in &mut two_sided.triangles {
        t.normal = [0.0; 3];
    }
    for &(p, yaw, pitch) in &poses {
        let camera = vsn::render::Camera {
            eye: [p[0], vsn::house::CAMERA_HEIGHT, p[1]],
            yaw,
            pitch,
            hfov_deg: vsn::render::HOUSE_HFOV_DEG,
            width: 96,
            height: 96,
        };
        assert_eq!(rasterize(&two_sided, &camera, [0, 0, 0]), rasterize(renderer.mesh(), &camera, [0, 0, 0]));
    }
}

#[test]
fn view_points_see_their_object_in_the_instance_view() {
    let set = HouseSet::generate(HouseSetName::Chair);
    let (mut sampled, mut seen) = (0, 0);
    for world in set.houses.iter().take(6) {
        let renderer = IndoorRenderer::new(&world.house);
        let chairs = world.goal(Category::Chair).unwrap();
        for &instance in &chairs.instances {
            let points: Vec<_> = chairs.view_points.iter().filter(|v| v.instance == instance).collect();
            for v in [points[0], points[points.len() / 2], points[points.len() - 1]] {
                sampled += 1;
                let visible = [-30f64, 0.0, 30.0].iter().any(|&pitch| {
                    let f = renderer.render(v.position, v.yaw, pitch.to_radians(), [64, 64]);
                    f.instances.contains(&instance)
                });
                seen += usize::from(visible);
            }
        }
    }
    eprintln!("{seen} of {sampled} sampled view points see their chair");
    assert_eq!(seen, sampled, "every sampled view point sees its chair at some pitch");
}

#[test]
fn the_random_agent_evaluates_the_same_on_any_thread_count() {
    let config = ObjectNavConfig { observation: Some([32, 32]), max_steps: 60, ..ObjectNavConfig::default() };
    let random = || HouseAgent::parse("random").unwrap();
    let one = pool(1).install(|| evaluated(random(), 3, config));
    let two = pool(2).install(|| evaluated(random(), 3, config));
    assert_eq!(one.episodes, two.episodes);
    let other = pool(2).install(|| evaluated(random(), 4, config));
    assert_ne!(one.episodes[0].episode_hash, other.episodes[0].episode_hash);
    // Observations enter the hashes.
    let blind = ObjectNavConfig { observation: None, ..config };
    let unseen = pool(2).install(|| evaluated(random(), 3, blind));
    assert_eq!(one.summary(), unseen.summary());
    assert_ne!(one.episodes[0].episode_hash, unseen.episodes[0].episode_hash);
}

#[test]
fn the_oracle_stops_on_arrival_and_stop_is_judged_by_distance() {
    // Walk a view point's way: put an episode's start on a view point, so step 1 (a turn)
    // ends the oracle episode in success and STOP there succeeds too.
    let set = HouseSet::generate(HouseSetName::Chair);
    let e = set.episodes[0].clone();
    let world: Arc<HouseWorld> = set.houses[e.house].clone();
    let v = world.goal(Category::Chair).unwrap().view_points[0];
    let at_goal = vsn::house::Episode { start: v.position, geodesic: 0.0, ..e.clone() };
    let mut env = HouseEnv::new(world.clone(), at_goal.clone(), ObjectNavConfig::default()).unwrap();
    let s = env.step(IndoorAction::TurnLeft).unwrap();
    assert!(s.done && s.success && s.dtg == 0.0);
    assert!(env.step(IndoorAction::TurnLeft).is_err());
    let config = ObjectNavConfig { stop: StopRule::Action, ..ObjectNavConfig::default() };
    let mut env = HouseEnv::new(world.clone(), at_goal, config).unwrap();
    assert!(!env.step(IndoorAction::TurnLeft).unwrap().done);
    let s = env.step(IndoorAction::Stop).unwrap();
    assert!(s.done && s.success);
    // STOP far from the goal ends the episode as a failure.
    let mut env = HouseEnv::new(world, e, config).unwrap();
    let s = env.step(IndoorAction::Stop).unwrap();
    assert!(s.done && !s.success);
    assert_eq!(env.result().spl, 0.0);
}

fn vsn(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_vsn")).args(args).output().unwrap()
}

#[test]
fn the_cli_lists_evaluates_and_draws_houses() {
    let o = vsn(&["testset", "house-chair"]);
    assert!(o.status.success());
    assert!(String::from_utf8_lossy(&o.stdout).contains(HOUSE_CHAIR));
    let o = vsn(&["eval", "--testset", "house-chair", "--max-steps", "20", "--json", "--threads", "1"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let doc: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(doc["fingerprint"], HOUSE_CHAIR);
    assert_eq!(doc["episodes"], 100);
    let dir = common::scratch().join(format!("vsn-house-cli-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    for view in ["ego", "instances", "top"] {
        let out = dir.join(format!("{view}.png"));
        let o = vsn(&[
            "house",
            "render",
            "--episode",
            "3",
            "--view",
            view,
            "--actions",
            "-",
            "--out",
            out.to_str().unwrap(),
        ]);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        assert!(vsn::render::Image::read_png(&out).is_ok());
    }
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn bad_house_input_is_a_one_line_error() {
    common::assert_one_line_error(
        &vsn(&["testset", "house-sofa"]),
        &["unknown house test set 'house-sofa'", "house-chair"],
    );
    common::assert_one_line_error(&vsn(&["testset", "house-"]), &["unknown house test set"]);
    common::assert_one_line_error(&vsn(&["house", "render", "--episode", "100", "--hash"]), &["--episode", "0 to 99"]);
    let eval = |extra: &[&str]| vsn(&[&["eval", "--testset", "house-chair"][..], extra].concat());
    common::assert_one_line_error(&eval(&["--stop", "never"]), &["--stop", "oracle, action"]);
    common::assert_one_line_error(&eval(&["--success-distance=-1"]), &["success distance"]);
    common::assert_one_line_error(&eval(&["--agent", "ppo"]), &["--agent", "random, follower"]);
    common::assert_one_line_error(
        &vsn(&["render", "--testset", "house-chair", "--maze", "0", "--hash"]),
        &["vsn house"],
    );
    let dir = common::scratch().join(format!("vsn-house-bad-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let actions = dir.join("actions.txt");
    std::fs::write(&actions, "0 1 7").unwrap();
    common::assert_one_line_error(
        &vsn(&["house", "render", "--actions", actions.to_str().unwrap(), "--hash"]),
        &["actions file", "item 3", "0 to 4"],
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn the_shortest_path_follower_succeeds_everywhere_with_spl_near_one() {
    // The follower walks the geodesic field with the agent's own motion: success on every
    // episode and an SPL near 1 say that d0, DTG and the dynamics agree.
    let config = ObjectNavConfig { stop: StopRule::Action, ..ObjectNavConfig::default() };
    let report = evaluated(HouseAgent::Follower, 0, config);
    let summary = report.summary();
    assert_eq!(summary.get("success").unwrap().mean, 1.0);
    assert!(summary.get("spl").unwrap().mean > 0.97, "{:?}", summary.get("spl"));
    assert!(report.episodes.iter().all(|e| e.spl > 0.85), "every episode near the shortest path");
}

#[test]
fn recorded_house_evaluations_verify_replay_and_name_their_damage() {
    let dir = common::scratch().join(format!("vsn-house-run-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let run = |name: &str, threads: &str| {
        let out = dir.join(name);
        let o = vsn(&[
            "eval",
            "--testset",
            "house-chair",
            "--max-steps",
            "40",
            "--observe",
            "32x32",
            "--threads",
            threads,
            "--json",
            "--out",
            out.to_str().unwrap(),
        ]);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        out
    };
    let (one, two) = (run("one", "1"), run("two", "2"));
    // The same run on 1 and 2 threads.
    common::assert_same_run(&one, &two);
    let s = |p: &std::path::Path| p.to_str().unwrap().to_string();
    for cmd in ["verify", "replay"] {
        let o = vsn(&[cmd, &s(&one), "--json"]);
        assert!(o.status.success(), "{cmd}: {}", String::from_utf8_lossy(&o.stderr));
        assert_eq!(serde_json::from_slice::<serde_json::Value>(&o.stdout).unwrap()["ok"], true, "{cmd}");
    }
    // Two house runs compare step by step: identical.
    let o = vsn(&["replay", &s(&one), "--diff", &s(&two), "--json"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(serde_json::from_slice::<serde_json::Value>(&o.stdout).unwrap()["identical"], true);
    // A flipped byte in a table: verify and replay say which file, exit 1.
    common::flip_middle_byte(&two.join("steps/episode-000004.parquet"));
    for cmd in ["verify", "replay"] {
        let o = vsn(&[cmd, &s(&two)]);
        assert_eq!(o.status.code(), Some(1), "{cmd}");
        assert!(String::from_utf8_lossy(&o.stdout).contains("steps/episode-000004.parquet"), "{cmd}");
    }
    // Bad input: a manifest that is not JSON, another schema, an --out that holds a run.
    std::fs::write(one.join("manifest.json"), "{").unwrap();
    common::assert_one_line_error(&vsn(&["verify", &s(&one)]), &["manifest.json", "not valid JSON"]);
    std::fs::write(one.join("manifest.json"), r#"{"schema": "vsn.manifest/0"}"#).unwrap();
    common::assert_one_line_error(&vsn(&["replay", &s(&one)]), &["vsn.manifest/0", "vsn.manifest/2"]);
    common::assert_one_line_error(
        &vsn(&["eval", "--testset", "house-chair", "--max-steps", "5", "--out", &s(&two)]),
        &["already holds a run"],
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn the_house_rasteriser_gives_the_same_frames_on_every_simd_path() {
    // AVX-512, AVX2 and the baseline compile one rasteriser; each path this CPU has must give
    // the same pixels and instance ids (where a path is missing, the next one down runs twice).
    use vsn::render::{force_no_avx512, force_portable, simd_paths};
    let set = HouseSet::generate(HouseSetName::Chair);
    let renderers: Vec<IndoorRenderer> = set.houses.iter().map(|w| IndoorRenderer::new(&w.house)).collect();
    let mut ran = Vec::new();
    let frames: Vec<Vec<vsn::render::Frame>> = [(false, false), (true, false), (true, true)]
        .into_iter()
        .map(|(no_avx512, portable)| {
            force_no_avx512(no_avx512);
            force_portable(portable);
            ran.push(simd_paths());
            let frames = set
                .episodes
                .iter()
                .take(12)
                .flat_map(|e| {
                    let r = &renderers[e.house];
                    [(0.0, [224, 224]), (0.5, [64, 64]), (-0.5, [80, 60])]
                        .map(|(pitch, size)| r.render(e.start, e.yaw + pitch, pitch, size))
                })
                .collect();
            force_no_avx512(false);
            force_portable(false);
            frames
        })
        .collect();
    eprintln!("paths compared: {ran:?}");
    assert_eq!(frames[0], frames[1], "{} and {} differ", ran[0], ran[1]);
    assert_eq!(frames[1], frames[2], "{} and {} differ", ran[1], ran[2]);
    let seen = frames[0].iter().filter(|f| f.instances.iter().any(|&i| i != 0)).count();
    assert!(seen * 2 > frames[0].len(), "most views see an object: {seen} of {}", frames[0].len());
    assert!(frames[0].iter().all(|f| f.image.rgb.chunks(3).any(|p| p != &f.image.rgb[..3])), "no blank view");
}

#[test]
fn drawing_only_the_rooms_in_sight_leaves_every_frame_as_it_is() {
    // The room test leaves out the floors, ceilings, walls and furniture of rooms no line of
    // sight in the camera's view reaches; every frame must be the same bits as with every
    // triangle drawn, on random walks through the houses of two sets (through doors, close to
    // walls, looking up and down), at three image shapes.
    use vsn::render::force_no_room_culling;
    use vsn::seed::Draws;
    let config = ObjectNavConfig { observation: None, ..ObjectNavConfig::default() };
    let mut draws = vsn::seed::SeedTree::new(3).child("room-culling").stream();
    let (mut frames, mut culled, mut houses) = (0, 0, 0);
    for name in [HouseSetName::Chair, HouseSetName::Multi] {
        let set = HouseSet::generate(name);
        let renderers: Vec<IndoorRenderer> = set.houses.iter().map(|w| IndoorRenderer::new(&w.house)).collect();
        let mut seen_houses = std::collections::BTreeSet::new();
        for e in set.episodes.iter().take(30) {
            let r = &renderers[e.house];
            seen_houses.insert(e.house);
            let mut env = HouseEnv::new(set.houses[e.house].clone(), e.clone(), config).unwrap();
            let mut n = 0;
            while !env.is_done() && n < 150 {
                let s = env.step(IndoorAction::from_id(draws.randint(5) as usize, config.stop).unwrap()).unwrap();
                n += 1;
                let size = [[96, 72], [224, 224], [60, 90]][n % 3];
                let seen = r.render(s.position, s.yaw, s.pitch, size);
                force_no_room_culling(true);
                let all = r.render(s.position, s.yaw, s.pitch, size);
                force_no_room_culling(false);
                assert_eq!(seen, all, "house {} at {:?} yaw {} pitch {} {size:?}", e.house, s.position, s.yaw, s.pitch);
                frames += 1;
                culled += usize::from(r.drawn_triangles(s.position) < r.mesh().triangles.len());
            }
        }
        houses += seen_houses.len();
    }
    eprintln!("{frames} frames in {houses} houses, {culled} of them from where some rooms cannot be seen");
    assert!(frames > 3000 && culled * 2 > frames, "{culled} of {frames} frames left rooms out");
}
