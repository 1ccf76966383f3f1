//! Criterion benchmarks of the environment's hot paths, the maze renderer and the house
//! rasteriser (on each SIMD path the CPU has: the pixels are the same on all of them).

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

/// The house rasteriser at 224x224 from the first 16 test starts of `house-chair`, on each path
/// this CPU can take (`house_render_224x224_PATH`).
fn house_render(c: &mut Criterion) {
    use vsn::house::{HouseSet, HouseSetName};
    use vsn::render::{IndoorRenderer, force_no_avx512, force_portable, simd_paths};
    let set = HouseSet::generate(HouseSetName::Chair);
    let starts: Vec<_> = set.episodes.iter().take(16).map(|e| (e.house, e.start, e.yaw)).collect();
    let renderers: Vec<IndoorRenderer> = set.houses.iter().map(|w| IndoorRenderer::new(&w.house)).collect();
    for (no_avx512, portable) in [(false, false), (true, false), (true, true)] {
        force_no_avx512(no_avx512);
        force_portable(portable);
        let path = simd_paths();
        c.bench_function(&format!("house_render_224x224_{path}"), |b| {
            b.iter(|| {
                for &(house, start, yaw) in &starts {
                    std::hint::black_box(renderers[house].render(start, yaw, 0.0, [224, 224]));
                }
            })
        });
    }
    force_no_avx512(false);
    force_portable(false);
}

criterion_group!(benches, env_steps, geodesic, render, house_render);
criterion_main!(benches);
