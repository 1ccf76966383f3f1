//! Criterion benchmarks of the environment's hot paths (no rendering).

use criterion::{Criterion, criterion_group, criterion_main};
use vsn::agent::{Agent, RandomAgent, View};
use vsn::env::{Action, MazeConfig, MazeEnv};
use vsn::render::{RenderSettings, Renderer, default_textures};
use vsn::seed::SeedTree;
use vsn::sim::AgentPose;
use vsn::world::{AGENT_RADIUS, GeodesicField, Scene, TestSet, TestSetName};

fn env_steps(c: &mut Criterion) {
    let testset = TestSetName::parse("paper-s3").unwrap();
    let mut env = MazeEnv::new(MazeConfig::paper(3), testset.stream(0)).unwrap();
    let mut agent = RandomAgent::new(&SeedTree::new(0).child("bench"), Action::ALL.len());
    let mut last = env.reset();
    c.bench_function("env_step_random_paper_s3", |b| {
        b.iter(|| {
            if last.done {
                last = env.reset();
            }
            let view = View { step: last.step, observation: None, goal: None };
            let choice = agent.act(&view).expect("the random agent always acts");
            if let Some(outcome) = env.step(Action::ALL[choice.action]) {
                last = outcome;
            }
        })
    });
    c.bench_function("env_reset_paper_s3", |b| b.iter(|| env.reset()));
}

fn geodesic(c: &mut Criterion) {
    let set = TestSet::generate(TestSetName::parse("paper-s5").unwrap());
    let scene = Scene::new(&set.mazes[0].layout, set.mazes[0].box_yaw);
    c.bench_function("geodesic_field_build_s5", |b| b.iter(|| GeodesicField::new(&scene, AGENT_RADIUS)));
    let field = GeodesicField::new(&scene, AGENT_RADIUS);
    c.bench_function("geodesic_query_s5", |b| b.iter(|| field.distance(scene.start)));
}

fn render(c: &mut Criterion) {
    let set = TestSet::generate(TestSetName::parse("paper-s3").unwrap());
    let scene = Scene::new(&set.mazes[0].layout, set.mazes[0].box_yaw);
    let pose = AgentPose { x: 1.5, z: 1.5, dir: -std::f64::consts::FRAC_PI_2 };
    for (w, h) in [(80, 60), (224, 224)] {
        let renderer = Renderer::new(&scene, default_textures(), RenderSettings::sized(w, h));
        c.bench_function(&format!("render_{w}x{h}"), |b| b.iter(|| renderer.render(&pose)));
    }
}

criterion_group!(benches, env_steps, geodesic, render);
criterion_main!(benches);
