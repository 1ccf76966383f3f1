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
    /// The rasteriser's SIMD paths against each other.
    pub paths: PathSpeedups,
    /// How many times as fast frames are drawn with the room test as with every triangle.
    pub room_culling_speedup: f64,
}

/// How many times as fast a renderer draws the same frames on its wider SIMD paths.
#[derive(Clone, Copy, Debug)]
pub struct PathSpeedups {
    /// AVX-512 against AVX2 (`None`: no AVX-512 here, or no AVX-512 path in the renderer).
    pub avx512: Option<f64>,
    /// The widest path against the baseline (`None`: no wider path here).
    pub widest: Option<f64>,
}

impl PathSpeedups {
    /// Draws each of `items` on every SIMD path this CPU has in turn (AVX-512 where the
    /// renderer has such a path, `with_avx512`; AVX2; the baseline), so that all paths see the
    /// same moment of a shared machine, and compares the paths' total times.
    pub fn measure<T>(items: &[T], with_avx512: bool, draw: impl FnMut(&T)) -> PathSpeedups {
        use vsn::render::{force_no_avx512, force_portable, simd_paths};
        let set = |(no_avx512, portable)| {
            force_no_avx512(no_avx512);
            force_portable(portable);
        };
        let has_avx2 = simd_paths() != "four-lane";
        if with_avx512 {
            let [widest, avx2, baseline] = alternate(items, [(false, false), (true, false), (true, true)], draw, set);
            let has_avx512 = simd_paths() == "avx512+avx2";
            PathSpeedups { avx512: has_avx512.then(|| avx2 / widest), widest: has_avx2.then(|| baseline / widest) }
        } else {
            let [widest, baseline] = alternate(items, [(false, false), (true, true)], draw, set);
            PathSpeedups { avx512: None, widest: has_avx2.then(|| baseline / widest) }
        }
    }
}

/// Seconds spent drawing `items` under each of `settings` (applied by `set`), each item drawn
/// under every setting in turn, so that all see the same moment of a shared machine; `set`
/// is given the first setting again at the end.
fn alternate<T, S: Copy, const N: usize>(
    items: &[T],
    settings: [S; N],
    mut draw: impl FnMut(&T),
    mut set: impl FnMut(S),
) -> [f64; N] {
    let mut seconds = [0.0; N];
    for item in items {
        for (&setting, time) in settings.iter().zip(&mut seconds) {
            set(setting);
            let clock = std::time::Instant::now();
            draw(item);
            *time += clock.elapsed().as_secs_f64();
        }
    }
    set(settings[0]);
    seconds
}

/// One thread, wall clock: env steps with a 224x224 frame each (random actions over
/// house-chair's episodes in turn, each env made when its episode starts), then the renderer
/// alone over the poses of that walk, then each of those frames on every SIMD path in turn (so
/// all paths see the same moment of a shared machine: [`PathSpeedups::measure`]), then with
/// and without the room test.
pub fn house(steps: usize) -> anyhow::Result<HouseThroughput> {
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
    let paths = PathSpeedups::measure(&poses, true, |&(house, position, yaw, pitch)| {
        std::hint::black_box(renderers[house].render(position, yaw, pitch, [224, 224]));
    });
    let [culled, whole] = alternate(
        &poses,
        [false, true],
        |&(house, position, yaw, pitch)| {
            std::hint::black_box(renderers[house].render(position, yaw, pitch, [224, 224]));
        },
        vsn::render::force_no_room_culling,
    );
    Ok(HouseThroughput { steps_per_s, frames_per_s, paths, room_culling_speedup: whole / culled })
}
