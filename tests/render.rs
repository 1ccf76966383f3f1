//! Rendering: golden pixel hashes at fixed poses (made by `tools/update_render_goldens.sh`
//! with the release build, checked here with the test build), repeatability, and
//! observations inside the env and the vectorised runner.

mod common;

use serde_json::Value;
use vsn::env::{Action, MazeConfig, MazeEnv, VecEnv, parse_actions};
use vsn::hash::hex;
use vsn::render::{RenderSettings, Renderer, default_textures, force_portable, parse_size, render_top_down};
use vsn::sim::AgentPose;
use vsn::world::TestSetName;

fn play(testset: TestSetName, maze: usize, actions: &str) -> (MazeEnv, Vec<AgentPose>) {
    let mut env = MazeEnv::new(MazeConfig::paper(testset.size), testset.stream(maze)).unwrap();
    let mut poses = vec![env.reset().pose];
    for a in parse_actions(actions).unwrap() {
        poses.push(env.step(a).unwrap().pose);
    }
    (env, poses)
}

#[test]
fn golden_pixel_hashes_match() {
    let text = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/goldens/render.json")).unwrap();
    let cases: Vec<Value> = serde_json::from_str(&text).unwrap();
    assert!(cases.len() >= 5);
    for case in cases {
        let testset = TestSetName::parse(case["testset"].as_str().unwrap()).unwrap();
        let maze = case["maze"].as_u64().unwrap() as usize;
        let (env, poses) = play(testset, maze, case["actions"].as_str().unwrap());
        let scene = env.scene().unwrap();
        let image = if case["view"] == "top" {
            render_top_down(scene, &poses, 40.0)
        } else {
            let (w, h) = parse_size(case["size"].as_str().unwrap()).unwrap();
            let renderer = Renderer::new(scene, default_textures(), RenderSettings::sized(w, h));
            // On both SIMD paths where the CPU has AVX2 (elsewhere both are the four-lane one).
            let [fast, portable] = [false, true].map(|portable| {
                force_portable(portable);
                renderer.render(poses.last().unwrap())
            });
            force_portable(false);
            assert_eq!(fast, portable, "AVX2 and four-lane paths differ: {case}");
            fast
        };
        assert_eq!(hex(&image.sha256()), case["sha256"].as_str().unwrap(), "{case}");
    }
}

/// The top-down map of a long walk (paper-s5 maze 3, 300 steps) is the one drawn when every
/// pixel was tested against every segment of the trajectory and every wall (its hash taken from
/// that implementation; 180 maps of three test sets, two scales and five path lengths agreed
/// pixel for pixel with it when the segments began to test only the pixels near them).
#[test]
fn a_long_walks_top_down_map_keeps_its_pixels() {
    let actions: Vec<String> = (0..300u64).map(|i| ((i * i * 7 + i / 3) % 3).to_string()).collect();
    let testset = TestSetName::parse("paper-s5").unwrap();
    let mut env = MazeEnv::new(MazeConfig::paper(testset.size), testset.stream(3)).unwrap();
    let mut poses = vec![env.reset().pose];
    for a in parse_actions(&actions.join(" ")).unwrap() {
        let Some(outcome) = env.step(a) else { break };
        poses.push(outcome.pose);
    }
    assert_eq!(poses.len(), 301);
    let map = render_top_down(env.scene().unwrap(), &poses, 40.0);
    assert_eq!(hex(&map.sha256()), "e677aad8589ecc23cefdd4d5c59ee68f6fd828c8b064e62dc844801aaeb9b90b");
}

#[test]
fn frames_look_like_the_maze() {
    let testset = TestSetName::parse("paper-s3").unwrap();
    // Maze 0, turned to face the open corridor south: ceiling above, floor below, walls at the sides.
    let (env, poses) = play(testset, 0, "1 1");
    let img = Renderer::new(env.scene().unwrap(), default_textures(), RenderSettings::sized(80, 60)).render(&poses[2]);
    let grey = |p: [u8; 3]| p[0].abs_diff(p[1]) < 20 && p[1].abs_diff(p[2]) < 20;
    assert!(grey(img.pixel(40, 2)), "ceiling is grey: {:?}", img.pixel(40, 2));
    let bottom: Vec<[u8; 3]> = (0..80).map(|x| img.pixel(x, 59)).collect();
    assert!(bottom.iter().any(|p| p[0] > 150) && bottom.iter().any(|p| p[0] < 90), "chequered floor: {bottom:?}");
    let left = img.pixel(3, 30);
    assert!(left[0] > left[1] + 10 && left[0] > left[2] + 15, "brick wall on the left: {left:?}");
    // The red box seen from 1.2 m inside its room: its lit top fills the bottom rows.
    let mut env = MazeEnv::new(MazeConfig::paper(3), testset.stream(0)).unwrap();
    env.reset();
    let scene = env.scene().unwrap();
    let near_box = AgentPose { x: scene.goal.x - 1.2, z: scene.goal.z, dir: 0.0 };
    let img = Renderer::new(scene, default_textures(), RenderSettings::sized(80, 60)).render(&near_box);
    for y in [54, 56, 59] {
        assert_eq!(img.pixel(40, y), [255, 0, 0], "the box's top, fully lit, at row {y}");
    }
    assert!(img.pixel(40, 40)[1] > 40, "the wall behind the box is not red: {:?}", img.pixel(40, 40));
}

#[test]
fn rendering_is_repeatable_and_sized() {
    let testset = TestSetName::parse("paper-s5").unwrap();
    let (env, poses) = play(testset, 1, "2 2 0 2");
    let scene = env.scene().unwrap();
    for (w, h) in [(80, 60), (224, 224), (33, 17)] {
        let r = Renderer::new(scene, default_textures(), RenderSettings::sized(w, h));
        let (a, b) = (r.render(&poses[4]), r.render(&poses[4]));
        assert_eq!((a.width, a.height, a.rgb.len()), (w, h, w * h * 3));
        assert_eq!(a, b);
    }
}

fn observed_run(threads: usize) -> Vec<String> {
    let testset = TestSetName::parse("paper-s3").unwrap();
    let config = MazeConfig { observation: Some(RenderSettings::sized(32, 24)), ..MazeConfig::paper(3) };
    let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
    pool.install(|| {
        let envs = (0..4).map(|i| MazeEnv::new(config.clone(), testset.stream(i)).unwrap()).collect();
        let (mut runner, first) = VecEnv::new(envs);
        let mut log: Vec<String> = first.iter().map(|s| hex(&s.observation_hash.unwrap())).collect();
        for t in 0..40 {
            let actions: Vec<Action> = (0..4).map(|i| Action::ALL[(t * 7 + i) % 3]).collect();
            for s in runner.step(&actions) {
                log.push(hex(&s.outcome.observation_hash.expect("observations are on")));
            }
        }
        log
    })
}

#[test]
fn observations_are_part_of_steps_and_thread_independent() {
    let one = observed_run(1);
    assert_eq!(one, observed_run(3));
    let distinct: std::collections::BTreeSet<_> = one.iter().collect();
    assert!(distinct.len() > 10, "views change as the agents move");
}

/// `--textures DIR`: Miniworld-style PNGs (any square size, power of two or not) replace the
/// procedural textures, the file's bottom row at the floor; a missing or non-square file is a
/// one-line error naming it.
#[test]
fn texture_folders_load_and_bad_ones_are_named() {
    use vsn::render::{Image, MINIWORLD_TEXTURES, MazeTextures};
    let dir = common::scratch().join(format!("vsn-textures-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    // Walls: green above half height, blue below (so the bottom row must map to the floor).
    let mut wall = Image::filled(512, 512, [0, 200, 0]);
    for y in 256..512 {
        for x in 0..512 {
            wall.rgb[(y * 512 + x) * 3..(y * 512 + x) * 3 + 3].copy_from_slice(&[0, 0, 200]);
        }
    }
    wall.write_png(&dir.join(MINIWORLD_TEXTURES[0])).unwrap();
    Image::filled(48, 48, [200, 200, 200]).write_png(&dir.join(MINIWORLD_TEXTURES[1])).unwrap();
    Image::filled(24, 24, [90, 90, 90]).write_png(&dir.join(MINIWORLD_TEXTURES[2])).unwrap();
    let textures = std::sync::Arc::new(MazeTextures::load_miniworld(&dir).unwrap());
    assert_eq!((textures.wall.size(), textures.wall.metres), (512, 1.0));
    let testset = TestSetName::parse("paper-s3").unwrap();
    let (env, poses) = play(testset, 0, "");
    let img = Renderer::new(env.scene().unwrap(), textures.clone(), RenderSettings::sized(80, 60)).render(&poses[0]);
    // Facing the wall 1.5 m away, one repetition per metre: row 40 sees it at 1.2 m (0.2 into a
    // repetition: the file's bottom half, blue), row 22 at 1.72 m (the top half, green).
    let (low, high) = (img.pixel(40, 40), img.pixel(40, 22));
    assert!(low[2] > 100 && low[1] < 30, "lower wall is the texture's bottom half: {low:?}");
    assert!(high[1] > 100 && high[2] < 30, "upper wall is the texture's top half: {high:?}");
    let (_, poses) = play(testset, 0, "1 1");
    let img = Renderer::new(env.scene().unwrap(), textures, RenderSettings::sized(80, 60)).render(&poses[2]);
    let floor = img.pixel(40, 59);
    assert!(floor[0] > 150 && floor[0].abs_diff(floor[2]) < 3, "grey floor down the corridor: {floor:?}");

    std::fs::remove_file(dir.join(MINIWORLD_TEXTURES[1])).unwrap();
    let err = MazeTextures::load_miniworld(&dir).unwrap_err().to_string();
    assert!(err.contains(MINIWORLD_TEXTURES[1]) && err.contains("no such texture"), "{err}");
    Image::filled(48, 40, [1, 2, 3]).write_png(&dir.join(MINIWORLD_TEXTURES[1])).unwrap();
    let err = MazeTextures::load_miniworld(&dir).unwrap_err().to_string();
    assert!(err.contains("48x40") && err.contains("square"), "{err}");
    std::fs::remove_dir_all(&dir).unwrap();
}

/// Lighting as Miniworld renders it: a directional light, so every surface of one orientation
/// is lit alike — the floor at full intensity, the ceiling and walls facing −x/−z at ambient.
#[test]
fn lighting_is_directional_as_the_reference_renders_it() {
    use vsn::render::{Image, MINIWORLD_TEXTURES, MazeTextures};
    let dir = common::scratch().join(format!("vsn-white-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    for name in MINIWORLD_TEXTURES {
        Image::filled(16, 16, [200, 200, 200]).write_png(&dir.join(name)).unwrap();
    }
    let textures = std::sync::Arc::new(MazeTextures::load_miniworld(&dir).unwrap());
    std::fs::remove_dir_all(&dir).unwrap();
    let testset = TestSetName::parse("paper-s3").unwrap();
    let (env, poses) = play(testset, 0, "1 1");
    let img = Renderer::new(env.scene().unwrap(), textures, RenderSettings::sized(80, 60)).render(&poses[2]);
    // Down the corridor (+z): the floor faces up (n·l = 0.93, clamped to 1), the ceiling down
    // (ambient only), the wall on the left faces −x (ambient only), the one on the right +x
    // (n·l = 0.265).
    assert_eq!(img.pixel(40, 59), [200, 200, 200], "floor: 200 × min(1, 0.65 + 0.7 · 0.927)");
    assert_eq!(img.pixel(40, 0), [130, 130, 130], "ceiling: 200 × 0.65");
    assert_eq!(img.pixel(2, 30), [130, 130, 130], "wall facing −x: 200 × 0.65");
    assert_eq!(img.pixel(77, 30), [167, 167, 167], "wall facing +x: 200 × (0.65 + 0.7 · 0.265)");
}

/// The env's recent-frame cache is exact: every observation equals a fresh render of its pose,
/// and revisited poses (blocked moves, turns undone) are taken from the cache.
#[test]
fn reused_frames_equal_fresh_renders() {
    let testset = TestSetName::parse("paper-s3").unwrap();
    let settings = RenderSettings::sized(40, 30);
    let config = MazeConfig { observation: Some(settings), ..MazeConfig::paper(3) };
    let mut env = MazeEnv::new(config, testset.stream(2)).unwrap();
    let first = env.reset();
    let renderer = Renderer::new(env.scene().unwrap(), default_textures(), settings);
    assert_eq!(env.observation().unwrap(), &renderer.render(&first.pose));
    for a in parse_actions("2 2 2 2 0 1 0 1 1 0 2 2 2 0 0 2 2 1 2 2").unwrap() {
        let Some(step) = env.step(a) else { break };
        let fresh = renderer.render(&step.pose);
        assert_eq!(env.observation().unwrap(), &fresh, "step {}", step.step);
        assert_eq!(step.observation_hash, Some(fresh.sha256()));
    }
    let (hits, misses) = env.frame_counts();
    assert!(hits >= 4 && misses >= 4, "turns undone and blocked moves reuse frames: {hits} hits, {misses} misses");
}
