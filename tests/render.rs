//! Rendering: golden pixel hashes at fixed poses (made by `tools/update_render_goldens.sh`
//! with the release build, checked here with the test build), repeatability, and
//! observations inside the env and the vectorised runner.

use serde_json::Value;
use vsn::env::{Action, MazeConfig, MazeEnv, VecEnv, parse_actions};
use vsn::hash::hex;
use vsn::render::{RenderSettings, Renderer, default_textures, parse_size, render_top_down};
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
            Renderer::new(scene, default_textures(), RenderSettings::sized(w, h)).render(poses.last().unwrap())
        };
        assert_eq!(hex(&image.sha256()), case["sha256"].as_str().unwrap(), "{case}");
    }
}

#[test]
fn frames_look_like_the_maze() {
    let testset = TestSetName::parse("paper-s3").unwrap();
    // Maze 0, turned to face the open corridor south: ceiling above, floor below, walls at the sides.
    let (env, poses) = play(testset, 0, "1 1");
    let img = Renderer::new(env.scene().unwrap(), default_textures(), RenderSettings::sized(80, 60)).render(&poses[2]);
    let grey = |p: [u8; 3]| p[0].abs_diff(p[1]) < 20 && p[1].abs_diff(p[2]) < 20;
    assert!(grey(img.pixel(40, 2)), "ceiling is grey: {:?}", img.pixel(40, 2));
    let bottom: Vec<[u8; 3]> = (30..50).map(|x| img.pixel(x, 58)).collect();
    assert!(bottom.iter().any(|p| p[0] > 180) && bottom.iter().any(|p| p[0] < 70), "chequered floor");
    let left = img.pixel(3, 30);
    assert!(left[0] > left[2] + 40, "brick wall on the left: {left:?}");
    // The red box seen from next to it, looking down 30° (the camera's pitch).
    let mut env = MazeEnv::new(MazeConfig::paper(3), testset.stream(0)).unwrap();
    env.reset();
    let scene = env.scene().unwrap();
    let near_box = AgentPose { x: scene.goal.x - 1.6, z: scene.goal.z, dir: 0.0 };
    let settings = RenderSettings { pitch_deg: -30.0, ..RenderSettings::sized(80, 60) };
    let img = Renderer::new(scene, default_textures(), settings).render(&near_box);
    let p = img.pixel(40, 36);
    assert!(p[0] > 150 && p[1] < 40 && p[2] < 40, "box is red: {p:?}");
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
