//! Throughput measurements that more than one command reports (`vsn bench`, `vsn house bench`).

use vsn::house::{HouseSet, HouseSetName};
use vsn::objectnav::{HouseEnv, IndoorAction, ObjectNavConfig};
use vsn::render::IndoorRenderer;

/// What [`house`] measures.
pub struct HouseThroughput {
    /// Env steps with a 224x224 frame each, per second.
    pub steps_per_s: f64,
    /// Frames per second of the renderer alone.
    pub frames_per_s: f64,
    /// How many times as fast the rasteriser is on AVX-512 as on AVX2 (`None`: no AVX-512).
    pub avx512_speedup: Option<f64>,
    /// How many times as fast it is on its widest path as on the baseline (`None`: no wider path).
    pub simd_speedup: Option<f64>,
}

/// One thread, wall clock: env steps with a 224x224 frame each (random actions over
/// house-chair's episodes in turn, each env made when its episode starts), then the renderer
/// alone over the poses of that walk, then each of those frames on every SIMD path in turn (so
/// all paths see the same moment of a shared machine).
pub fn house(steps: usize) -> anyhow::Result<HouseThroughput> {
    use vsn::render::{force_no_avx512, force_portable, simd_paths};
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
    let frames_per_s = poses.len() as f64 / clock.elapsed().as_secs_f64();
    let has = [simd_paths() == "avx512+avx2", simd_paths() != "four-lane"];
    let mut seconds = [0.0; 3];
    for &(house, position, yaw, pitch) in &poses {
        for ((no_avx512, portable), time) in [(false, false), (true, false), (true, true)].into_iter().zip(&mut seconds)
        {
            force_no_avx512(no_avx512);
            force_portable(portable);
            let clock = std::time::Instant::now();
            std::hint::black_box(renderers[house].render(position, yaw, pitch, [224, 224]));
            *time += clock.elapsed().as_secs_f64();
        }
    }
    force_no_avx512(false);
    force_portable(false);
    Ok(HouseThroughput {
        steps_per_s,
        frames_per_s,
        avx512_speedup: has[0].then(|| seconds[1] / seconds[0]),
        simd_speedup: has[1].then(|| seconds[2] / seconds[0]),
    })
}
