//! Throughput measurements that more than one command reports (`vsn bench`, `vsn house bench`).

use vsn::house::{HouseSet, HouseSetName};
use vsn::objectnav::{HouseEnv, IndoorAction, ObjectNavConfig};
use vsn::render::IndoorRenderer;

/// One thread, wall clock: env steps with a 224x224 frame each (random actions over
/// house-chair's episodes in turn, each env made when its episode starts), then the renderer
/// alone over the poses of that walk.
pub fn house(steps: usize) -> anyhow::Result<[f64; 2]> {
    use vsn::seed::Draws;
    let set = HouseSet::generate(HouseSetName::Chair);
    let config = ObjectNavConfig { observation: Some([224, 224]), ..ObjectNavConfig::default() };
    let mut draws = vsn::seed::SeedTree::new(0).child("bench").stream();
    let mut poses = Vec::with_capacity(steps);
    let clock = std::time::Instant::now();
    let (mut done, mut episode) = (0, 0);
    while done < steps {
        let e = set.episodes[episode % set.episodes.len()].clone();
        let house = e.house;
        let mut env = HouseEnv::new(set.houses[house].clone(), e, config)?;
        while !env.is_done() && done < steps {
            let s = env.step(IndoorAction::from_id(draws.randint(5) as usize, config.stop)?)?;
            poses.push((house, s.position, s.yaw, s.pitch));
            done += 1;
        }
        episode += 1;
    }
    let steps_per_s = steps as f64 / clock.elapsed().as_secs_f64();
    let renderers: Vec<IndoorRenderer> = set.houses.iter().map(|w| IndoorRenderer::new(&w.house)).collect();
    let clock = std::time::Instant::now();
    for &(house, position, yaw, pitch) in &poses {
        std::hint::black_box(renderers[house].render(position, yaw, pitch, [224, 224]));
    }
    Ok([steps_per_s, poses.len() as f64 / clock.elapsed().as_secs_f64()])
}
