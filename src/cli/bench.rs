//! `vsn bench`: environment throughput (wall-clock timing; nothing timed here is hashed).

#[cfg(feature = "train")]
mod training;

use std::fmt::Write;
use std::process::ExitCode;
use std::time::Instant;

use anyhow::Context;
use serde_json::json;
use vsn::agent::{Agent, RandomAgent, View};
use vsn::agent::{Encoder, EncoderOptions};
use vsn::env::{Action, Autoreset, GymEnv, GymVecEnv, MazeConfig, MazeEnv, VecEnv};
use vsn::record::{Run, RunConfig, episode_file, read_steps, record};
use vsn::render::RenderSettings;
use vsn::seed::{Draws, SeedTree};
use vsn::task::Maze;
use vsn::task::house::HouseGym;
use vsn::task::maze::Simulation;
use vsn::world::TestSetName;

/// Arguments of `vsn bench`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Environment steps to time per measurement.
    #[arg(long, default_value_t = 200_000)]
    steps: usize,
    /// Environment steps with rendering to time per measurement.
    #[arg(long, default_value_t = 3_000)]
    render_steps: usize,
    /// Episodes per recording-overhead measurement.
    #[arg(long, default_value_t = 4)]
    record_episodes: usize,
    /// Episodes of the dataset measurement: a random agent on a vsn-s5 maze stream, 100
    /// episodes to a file, no observations (what a 10,000-episode dataset run records).
    #[arg(long, default_value_t = 200)]
    dataset_episodes: usize,
    /// Also benchmark this ONNX encoder (e.g. a CLIP RN50 export, or
    /// tools/make_resnet50_encoder.py's random ResNet-50); the built-in one is always measured.
    #[arg(long)]
    encoder: Option<std::path::PathBuf>,
    /// Skip the encoder measurements.
    #[arg(long)]
    no_encoder: bool,
    /// Test set whose mazes the environments cycle through.
    #[arg(long, default_value = "paper-s3")]
    testset: String,
    /// Measure training alone (the FMA peak and the training figures).
    #[arg(long)]
    only_training: bool,
    /// Print JSON.
    #[arg(long)]
    json: bool,
}

pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    let testset = TestSetName::parse(&args.testset).context("--testset")?;
    for (flag, value) in [("--steps", args.steps), ("--render-steps", args.render_steps)] {
        if value == 0 {
            anyhow::bail!("{flag}: 0 measures nothing (accepted: at least 1)");
        }
    }
    if !(1..=100_000).contains(&args.dataset_episodes) {
        anyhow::bail!("--dataset-episodes: {} is out of range (accepted: 1 to 100000)", args.dataset_episodes);
    }
    if !(1..=vsn::world::TESTSET_MAZES).contains(&args.record_episodes) {
        anyhow::bail!(
            "--record-episodes: {} is out of range (accepted: 1 to {})",
            args.record_episodes,
            vsn::world::TESTSET_MAZES
        );
    }
    let threads = rayon::current_num_threads();
    if args.only_training {
        return only_training(threads, args.json);
    }
    let config = MazeConfig::paper(testset.size);
    let single = single_thread(&config, testset, args.steps)?;
    let observed = |w, h| MazeConfig { observation: Some(RenderSettings::sized(w, h)), ..config.clone() };
    let r80 = single_thread(&observed(80, 60), testset, args.render_steps)?;
    let r224 = single_thread(&observed(224, 224), testset, args.render_steps)?;
    let one_and_all = |c: &MazeConfig, steps| -> anyhow::Result<[f64; 2]> {
        Ok([lockstep(c, testset, steps, 1)?, lockstep(c, testset, steps, threads)?])
    };
    let [serial, parallel] = one_and_all(&config, args.steps)?;
    let [r80_serial, r80_all] = one_and_all(&observed(80, 60), args.render_steps)?;
    let [r224_serial, r224_all] = one_and_all(&observed(224, 224), args.render_steps)?;
    let [vector1, vector_all] =
        [vector_env(testset, args.render_steps, 1)?, vector_env(testset, args.render_steps, threads)?];
    let walk = random_walk(&config, testset, args.render_steps)?;
    let (frames80, frames224) = (renderer_throughput(&walk, (80, 60)), renderer_throughput(&walk, (224, 224)));
    let simd = vsn::render::simd_paths();
    let (speedup80, speedup224) = (simd_speedup(&walk, (80, 60)), simd_speedup(&walk, (224, 224)));
    let recording = recording_overhead(testset, args.record_episodes)?;
    let dataset = dataset_recording(args.dataset_episodes)?;
    #[cfg(feature = "train")]
    let training = training::measure(threads)?;
    let house = super::throughput::house(args.render_steps)?;
    let (house_steps, house_frames) = (house.steps_per_s, house.frames_per_s);
    let house_vector = house_vector_env(args.render_steps)?;
    let preprocess = preprocess_throughput();
    let pipeline = if args.no_encoder { None } else { Some(pipeline_throughput(testset, args.render_steps)?) };
    let mut encoders = Vec::new();
    if !args.no_encoder {
        encoders.push(("builtin", encoder_throughput(Encoder::builtin(EncoderOptions::default())?, 64)?));
        if let Some(path) = &args.encoder {
            encoders.push(("file", encoder_throughput(Encoder::load(path, EncoderOptions::default())?, 16)?));
        }
    }
    if args.json {
        let mut doc = json!({
            "testset": testset.name(),
            "steps": args.steps,
            "env_steps_per_s": single,
            "env_steps_per_s_all_threads": parallel,
            "render_steps": args.render_steps,
            "render_80x60_steps_per_s": r80,
            "render_224x224_steps_per_s": r224,
            "render_80x60_steps_per_s_all_threads": r80_all,
            "render_224x224_steps_per_s_all_threads": r224_all,
            "render_80x60_frames_per_s": frames80,
            "render_224x224_frames_per_s": frames224,
            "supersample": RenderSettings::default().supersample,
            "record_episodes": args.record_episodes,
            "simulate_no_observe_steps_per_s": recording[0],
            "record_no_observe_steps_per_s": recording[1],
            "simulate_80x60_steps_per_s": recording[2],
            "record_80x60_steps_per_s": recording[3],
            "record_80x60_images_steps_per_s": recording[4],
            "verify_80x60_images_steps_per_s": recording[5],
            "verify_mb_per_s": recording[6],
            "dataset_episodes": args.dataset_episodes,
            "dataset_record_episodes_per_s": dataset[0],
            "dataset_record_steps_per_s": dataset[1],
            "dataset_bytes_per_episode": dataset[2],
            "dataset_verify_episodes_per_s": dataset[3],
            "preprocess_frames_per_s": preprocess,
            "pipeline_steps_per_s": pipeline.as_ref().map(|p| p.steps_per_s),
            "pipeline_shares": pipeline.as_ref().map(|p| json!({
                "sim_and_render": p.shares[0], "preprocess": p.shares[1], "encode": p.shares[2],
            })),
            "pipeline_frame_cache_hits": pipeline.as_ref().map(|p| p.frame_hits),
            "pipeline_embedding_cache_hits": pipeline.as_ref().map(|p| p.embedding_hits),
            "threads": threads,
            "encoders": encoders.iter().map(|(name, e)| json!({
                "encoder": name, "sha256": e.sha256, "dim": e.dim,
                "images_per_s_batch1": e.batch1, "images_per_s_batch16": e.batch16,
                "raw_ort_images_per_s_batch16": e.raw16, "pipeline_overhead": e.raw16 / e.batch16 - 1.0,
            })).collect::<Vec<_>>(),
        });
        for (key, value) in [
            ("env_steps_per_s_lockstep_1_thread", serial),
            ("render_80x60_steps_per_s_lockstep_1_thread", r80_serial),
            ("render_224x224_steps_per_s_lockstep_1_thread", r224_serial),
            ("vector_env_80x60_steps_per_s_1_thread", vector1),
            ("vector_env_80x60_steps_per_s_all_threads", vector_all),
        ] {
            doc[key] = json!(value);
        }
        doc["house_224x224_steps_per_s"] = json!(house_steps);
        doc["house_224x224_frames_per_s"] = json!(house_frames);
        doc["house_224x224_avx512_speedup"] = json!(house.paths.avx512);
        doc["house_224x224_simd_speedup"] = json!(house.paths.widest);
        doc["house_224x224_room_culling_speedup"] = json!(house.room_culling_speedup);
        doc["house_vector_env_224x224_steps_per_s_1_thread"] = json!(house_vector);
        doc["render_simd"] = json!(simd);
        doc["render_80x60_simd_speedup"] = json!(speedup80.widest);
        doc["render_224x224_simd_speedup"] = json!(speedup224.widest);
        #[cfg(feature = "train")]
        training.add_to(&mut doc);
        super::emit(&format!("{doc}\n"))?;
    } else {
        let mut out = String::new();
        writeln!(
            out,
            "environment steps per second ({}, random actions, resets and episode metrics included)",
            testset.name()
        )?;
        writeln!(
            out,
            "{:<28}{:>14}{:>22}{:>22}",
            "",
            "1 env",
            "lockstep, 1 thread",
            format!("lockstep, {threads} threads")
        )?;
        for (label, one, serial, all) in [
            ("no rendering", Some(single), serial, parallel),
            ("rendering 80x60", Some(r80), r80_serial, r80_all),
            ("rendering 224x224", Some(r224), r224_serial, r224_all),
            ("Python's vector env, 80x60", None, vector1, vector_all),
        ] {
            let one = one.map_or_else(|| "-".to_string(), |v| format!("{v:.0}"));
            writeln!(out, "{label:<28}{one:>14}{serial:>22.0}{all:>22.0}")?;
        }
        writeln!(
            out,
            "(lockstep: {LOCKSTEP_ENVS_PER_THREAD} envs a thread, at least {LOCKSTEP_ROUNDS} rounds, steps timed alone; the vector env steps into one numpy-shaped buffer)"
        )?;
        writeln!(
            out,
            "(env steps reuse the frame of a pose seen in the last {} steps; the renderer alone, every frame drawn: {frames80:.0} frames/s at 80x60, {frames224:.0} at 224x224, 1 thread)",
            vsn::env::RECENT_FRAMES
        )?;
        let ratio = |r: Option<f64>| r.map_or_else(|| "-".to_string(), |r| format!("{r:.2}x"));
        match (speedup80.widest, speedup224.widest) {
            (Some(a), Some(b)) => writeln!(
                out,
                "maze renderer SIMD paths: {simd}, {b:.2}x as fast as the four-lane paths at 224x224 and {a:.2}x at 80x60 (the same pixels; each frame drawn both ways in turn)"
            )?,
            _ => writeln!(out, "maze renderer SIMD paths: {simd}")?,
        }
        writeln!(
            out,
            "houses (house-chair, 224x224, 1 thread): {house_steps:.0} env steps/s with a frame each, {house_frames:.0} frames/s for the triangle renderer alone; the Python package's vector env of {HOUSE_VECTOR_ENVS} (streams of seeds 0 to {}) {house_vector:.0} steps/s",
            HOUSE_VECTOR_ENVS - 1
        )?;
        writeln!(
            out,
            "house rasteriser paths ({simd}): AVX-512 {} as fast as AVX2, the widest {} as fast as the baseline; drawing only the rooms in sight {:.2}x as fast as every triangle (the same pixels; each frame drawn each way in turn)",
            ratio(house.paths.avx512),
            ratio(house.paths.widest),
            house.room_culling_speedup
        )?;
        writeln!(out, "recording ({} episodes, all threads), steps per second", args.record_episodes)?;
        for (label, v) in [
            ("simulate, no observations", recording[0]),
            ("record, no observations", recording[1]),
            ("simulate, 80x60 observations", recording[2]),
            ("record, 80x60 observations", recording[3]),
            ("record, 80x60 with images", recording[4]),
            ("verify, 80x60 with images", recording[5]),
        ] {
            writeln!(out, "{label:<32}{v:>14.0}")?;
        }
        writeln!(out, "verify reads {:.0} MB/s (every file hashed, every table, log and image decoded)", recording[6])?;
        writeln!(
            out,
            "dataset (vsn-s5 maze stream, {} episodes, 100 to a file, no observations, all threads): records {:.0} episodes/s ({:.0} steps/s), {:.0} kB per episode on disk, verifies {:.0} episodes/s",
            args.dataset_episodes,
            dataset[0],
            dataset[1],
            dataset[2] / 1e3,
            dataset[3]
        )?;
        #[cfg(feature = "train")]
        training.write(&mut out)?;
        writeln!(out, "CLIP preprocessing 80x60 -> 224x224 (1 thread): {preprocess:.0} frames/s")?;
        if let Some(p) = &pipeline {
            writeln!(
                out,
                "pipeline (sim + 80x60 frame + preprocessing + builtin encoder, {threads} threads, batches of {}): {:.0} steps/s; time: sim+render {:.0}%, preprocess {:.0}%, encode {:.0}%; frames reused {:.0}%, embeddings reused {:.0}%",
                vsn::agent::CHUNK,
                p.steps_per_s,
                100.0 * p.shares[0],
                100.0 * p.shares[1],
                100.0 * p.shares[2],
                100.0 * p.frame_hits,
                100.0 * p.embedding_hits
            )?;
        }
        for (name, e) in &encoders {
            writeln!(
                out,
                "encoder {name} ({}-d, 1 thread): {:.0} images/s at batch 1, {:.0} at batch 16; raw ONNX Runtime {:.0} (pipeline overhead {:+.1}%)",
                e.dim,
                e.batch1,
                e.batch16,
                e.raw16,
                100.0 * (e.raw16 / e.batch16 - 1.0)
            )?;
        }
        super::emit(&out)?;
    }
    Ok(ExitCode::SUCCESS)
}

/// One env, one thread: episode metrics (SPL, DTG) and a new episode whenever one ends, as
/// the vectorised runner does.
fn single_thread(config: &MazeConfig, testset: TestSetName, steps: usize) -> anyhow::Result<f64> {
    let seeds = SeedTree::new(0).child("bench");
    let mut agent = RandomAgent::new(&seeds, 3);
    let mut env = MazeEnv::new(config.clone(), testset.stream(0))?;
    let start = Instant::now();
    let mut last = env.reset();
    for _ in 0..steps {
        if last.done {
            env.episode_result();
            last = env.reset();
        }
        if let Some(outcome) =
            env.step(Action::ALL[agent.act(&View { step: last.step, observation: None, goal: None })?.action])
        {
            last = outcome;
        }
    }
    Ok(steps as f64 / start.elapsed().as_secs_f64())
}

/// The scenes and poses of a random walk of `steps` steps through the test set's mazes.
type Walk = Vec<(vsn::world::Scene, Vec<vsn::sim::AgentPose>)>;

/// A random walk of `steps` steps through the test set's mazes, episode by episode.
fn random_walk(config: &MazeConfig, testset: TestSetName, steps: usize) -> anyhow::Result<Walk> {
    let seeds = SeedTree::new(0).child("bench");
    let mut agent = RandomAgent::new(&seeds, 3);
    let mut env = MazeEnv::new(config.clone(), testset.stream(0))?;
    let mut episodes: Walk = Vec::new();
    let mut last = env.reset();
    for _ in 0..steps {
        if last.done || episodes.is_empty() {
            if last.done {
                last = env.reset();
            }
            episodes.push((env.scene().context("no episode")?.clone(), vec![last.pose]));
        }
        if let Some(outcome) =
            env.step(Action::ALL[agent.act(&View { step: last.step, observation: None, goal: None })?.action])
        {
            last = outcome;
            if let Some((_, poses)) = episodes.last_mut() {
                poses.push(last.pose);
            }
        }
    }
    Ok(episodes)
}

/// Frames per second of the renderer alone (no frame reuse) on one thread, over the walk's poses.
fn renderer_throughput(walk: &Walk, (w, h): (usize, usize)) -> f64 {
    let start = Instant::now();
    let mut frames = 0;
    for (scene, poses) in walk {
        let renderer = vsn::render::Renderer::new(scene, vsn::render::default_textures(), RenderSettings::sized(w, h));
        for pose in poses {
            std::hint::black_box(renderer.render(pose));
            frames += 1;
        }
    }
    frames as f64 / start.elapsed().as_secs_f64()
}

/// The maze renderer's SIMD paths against each other over the walk's poses at `w`x`h` (it
/// has AVX2 and four-lane paths: AVX-512 measured no faster on the 2-core AMD EPYC VMs, whose
/// cores split 512-bit operations in two; docs/speed.md).
fn simd_speedup(walk: &Walk, (w, h): (usize, usize)) -> super::throughput::PathSpeedups {
    let renderers: Vec<vsn::render::Renderer> = walk
        .iter()
        .map(|(scene, _)| {
            vsn::render::Renderer::new(scene, vsn::render::default_textures(), RenderSettings::sized(w, h))
        })
        .collect();
    let poses: Vec<(usize, vsn::sim::AgentPose)> =
        walk.iter().enumerate().flat_map(|(i, (_, poses))| poses.iter().map(move |&p| (i, p))).collect();
    super::throughput::PathSpeedups::measure(&poses, false, |(i, pose)| {
        std::hint::black_box(renderers[*i].render(pose));
    })
}

/// Envs a thread in the lockstep measurements.
const LOCKSTEP_ENVS_PER_THREAD: usize = 64;
/// Fewest lockstep rounds timed.
const LOCKSTEP_ROUNDS: usize = 100;

/// Steps per second of [`LOCKSTEP_ENVS_PER_THREAD`] envs a thread in a [`VecEnv`] on `threads`
/// threads, stepped in lockstep with random actions (drawn before the clock starts); the envs
/// are made and reset before it too, so only steps (and the resets of ended episodes) count.
fn lockstep(config: &MazeConfig, testset: TestSetName, steps: usize, threads: usize) -> anyhow::Result<f64> {
    let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build()?;
    let n = LOCKSTEP_ENVS_PER_THREAD * threads;
    let rounds = steps.div_ceil(n).max(LOCKSTEP_ROUNDS);
    let envs = (0..n).map(|i| MazeEnv::new(config.clone(), testset.stream(i))).collect::<Result<Vec<_>, _>>()?;
    let mut rng = SeedTree::new(0).child("bench-vec").stream();
    let actions: Vec<Vec<Action>> =
        (0..rounds).map(|_| (0..n).map(|_| Action::ALL[rng.randint(3) as usize]).collect()).collect();
    pool.install(|| {
        let (mut runner, _) = VecEnv::new(envs);
        let start = Instant::now();
        for round in &actions {
            std::hint::black_box(runner.step(round));
        }
        Ok((rounds * n) as f64 / start.elapsed().as_secs_f64())
    })
}

/// Steps per second of the Python package's vector env ([`GymVecEnv`]: 80x60 frames written
/// into one buffer, next-step autoreset) with [`LOCKSTEP_ENVS_PER_THREAD`] envs a thread on
/// `threads` threads; made and reset before the clock starts.
fn vector_env(testset: TestSetName, steps: usize, threads: usize) -> anyhow::Result<f64> {
    let config = MazeConfig { observation: Some(RenderSettings::sized(80, 60)), ..MazeConfig::paper(testset.size) };
    let n = LOCKSTEP_ENVS_PER_THREAD * threads;
    let envs = (0..n).map(|_| GymEnv::new(testset, config.clone())).collect::<Result<Vec<_>, _>>()?;
    let mut vector = GymVecEnv::new(envs, Autoreset::NextStep, threads)?;
    let seeds: Vec<Option<u64>> = (0..n as u64).map(Some).collect();
    vector.reset(&seeds, None, None)?;
    let mut obs = vec![0u8; n * vector.frame_len()];
    let rounds = steps.div_ceil(n).max(LOCKSTEP_ROUNDS);
    let mut rng = SeedTree::new(0).child("bench-vector-env").stream();
    let actions: Vec<Vec<i64>> = (0..rounds).map(|_| (0..n).map(|_| rng.randint(3) as i64).collect()).collect();
    let start = Instant::now();
    for round in &actions {
        std::hint::black_box(vector.step(round, &mut obs)?);
    }
    Ok((rounds * n) as f64 / start.elapsed().as_secs_f64())
}

/// Envs of the house vector env measurement (as `benches/python/bench.py` makes them).
const HOUSE_VECTOR_ENVS: usize = 8;

/// Steps per second of the Python package's house vector env ([`GymVecEnv`] of [`HouseGym`]:
/// 224x224 frames and goals into buffers, next-step autoreset) on one thread: envs reset with
/// seeds 0 to [`HOUSE_VECTOR_ENVS`] − 1 (each its stream of fresh houses), random actions.
fn house_vector_env(steps: usize) -> anyhow::Result<f64> {
    let name = vsn::house::HouseSetName::Chair;
    let task = vsn::objectnav::ObjectNavConfig { observation: Some([224, 224]), ..Default::default() };
    let set = std::sync::Arc::new(vsn::task::house::HouseSource::new(name, false, 0));
    let envs = (0..HOUSE_VECTOR_ENVS).map(|_| HouseGym::new(name, set.clone(), task)).collect::<Result<Vec<_>, _>>()?;
    let mut vector = GymVecEnv::new(envs, Autoreset::NextStep, 1)?;
    let seeds: Vec<Option<u64>> = (0..HOUSE_VECTOR_ENVS as u64).map(Some).collect();
    vector.reset(&seeds, None, None)?;
    let mut obs = vec![0u8; HOUSE_VECTOR_ENVS * vector.frame_len()];
    let rounds = steps.div_ceil(HOUSE_VECTOR_ENVS);
    let mut rng = SeedTree::new(0).child("bench-house-vector-env").stream();
    let actions: Vec<Vec<i64>> =
        (0..rounds).map(|_| (0..HOUSE_VECTOR_ENVS).map(|_| rng.randint(5) as i64).collect()).collect();
    let start = Instant::now();
    for round in &actions {
        std::hint::black_box(vector.step(round, &mut obs)?);
    }
    Ok((rounds * HOUSE_VECTOR_ENVS) as f64 / start.elapsed().as_secs_f64())
}

/// Steps per second of simulating episodes alone and of recording them (Parquet + MCAP), without
/// and with observations and stored images; then `vsn verify`'s speed on the last recording
/// (steps per second, MB per second).
fn recording_overhead(testset: TestSetName, episodes: usize) -> anyhow::Result<[f64; 7]> {
    let config = |observe: Option<[usize; 2]>, images| RunConfig {
        testset: testset.name(),
        agent: "random".to_string(),
        seed: 0,
        reward: "distance".to_string(),
        forward_step: 0.7,
        turn_step: 45.0,
        max_steps: vsn::env::default_max_steps(testset.size),
        observe,
        images,
        image_compression: images.then(vsn::render::ImageCompression::default),
        episodes,
        encoder: None,
        shard: None,
        maze_stream: false,
        episodes_per_file: 1,
        policy: None,
        external: None,
    };
    let scratch = std::env::temp_dir().join(format!("vsn-bench-{}", std::process::id()));
    let mut out = [0.0; 7];
    let cases = [
        (None, false, false),
        (None, false, true),
        (Some([80, 60]), false, false),
        (Some([80, 60]), false, true),
        (Some([80, 60]), true, true),
    ];
    for (slot, (observe, images, write)) in cases.into_iter().enumerate() {
        let cfg = config(observe, images);
        let start = Instant::now();
        let steps: usize = if write {
            let _ = std::fs::remove_dir_all(&scratch);
            record::<Maze>(&scratch, cfg.clone(), None, &|| {})?;
            (0..episodes)
                .map(|k| read_steps(&episode_file(&scratch, "steps", k)).map(|s| s.len()))
                .sum::<Result<_, _>>()?
        } else {
            use rayon::prelude::*;
            let simulation = Simulation::new(&cfg, None)?;
            (0..episodes).into_par_iter().map(|k| simulation.episode(k).map(|(s, _)| s.len())).sum::<Result<_, _>>()?
        };
        out[slot] = steps as f64 / start.elapsed().as_secs_f64();
    }
    // `vsn verify` on the last recording (80x60 with images): every byte hashed and decoded.
    let start = Instant::now();
    let report = vsn::record::verify_run(&Run::<Maze>::open(&scratch)?);
    let seconds = start.elapsed().as_secs_f64();
    anyhow::ensure!(report.ok(), "the benchmark's own recording does not verify: {:?}", report.problems.first());
    out[5] = report.steps as f64 / seconds;
    out[6] = report.bytes as f64 / 1e6 / seconds;
    let _ = std::fs::remove_dir_all(&scratch);
    Ok(out)
}

/// A dataset recording as `vsn record --mazes vsn-s5 --no-observe` makes it: episodes and
/// steps per second, bytes on disk per episode, and `vsn verify`'s episodes per second.
fn dataset_recording(episodes: usize) -> anyhow::Result<[f64; 4]> {
    let config = RunConfig {
        testset: "vsn-s5".to_string(),
        agent: "random".to_string(),
        seed: 0,
        reward: "distance".to_string(),
        forward_step: 0.7,
        turn_step: 45.0,
        max_steps: vsn::env::default_max_steps(5),
        observe: None,
        images: false,
        image_compression: None,
        episodes,
        encoder: None,
        shard: None,
        maze_stream: true,
        episodes_per_file: 100,
        policy: None,
        external: None,
    };
    let scratch = std::env::temp_dir().join(format!("vsn-bench-dataset-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&scratch);
    let start = Instant::now();
    let manifest = record::<Maze>(&scratch, config, None, &|| {})?;
    let recording = start.elapsed().as_secs_f64();
    let start = Instant::now();
    let report = vsn::record::verify_run(&Run::<Maze>::open(&scratch)?);
    let verifying = start.elapsed().as_secs_f64();
    anyhow::ensure!(report.ok(), "the benchmark's own dataset does not verify: {:?}", report.problems.first());
    let bytes: u64 = manifest.files.values().map(|f| f.size).sum::<u64>()
        + std::fs::metadata(scratch.join("manifest.json")).map_or(0, |m| m.len());
    let _ = std::fs::remove_dir_all(&scratch);
    let n = episodes as f64;
    Ok([n / recording, report.steps as f64 / recording, bytes as f64 / n, n / verifying])
}

/// `vsn bench --only-training`: the training section alone.
fn only_training(threads: usize, as_json: bool) -> anyhow::Result<ExitCode> {
    #[cfg(feature = "train")]
    {
        let training = training::measure(threads)?;
        if as_json {
            let mut doc = json!({ "threads": threads });
            training.add_to(&mut doc);
            super::emit(&format!("{doc}\n"))?;
        } else {
            let mut out = String::new();
            training.write(&mut out)?;
            super::emit(&out)?;
        }
        Ok(ExitCode::SUCCESS)
    }
    #[cfg(not(feature = "train"))]
    {
        let _ = (threads, as_json);
        anyhow::bail!("--only-training: this vsn was built without training (the `train` feature)")
    }
}

/// Frames per second of the planned CLIP preprocessing of 80x60 frames on one thread.
fn preprocess_throughput() -> f64 {
    let set = vsn::world::TestSet::generate(testset_s3());
    let scene = vsn::world::Scene::new(&set.mazes[0].layout, set.mazes[0].box_yaw);
    let renderer = vsn::render::Renderer::new(&scene, vsn::render::default_textures(), RenderSettings::default());
    let images: Vec<vsn::render::Image> =
        (0..64).map(|i| renderer.render(&vsn::sim::AgentPose { x: 1.5, z: 1.5, dir: 0.1 * i as f64 })).collect();
    let plan = vsn::agent::preprocess::ClipPreprocessor::new(80, 60);
    let start = Instant::now();
    let rounds = 8;
    for _ in 0..rounds {
        for img in &images {
            std::hint::black_box(plan.run(img));
        }
    }
    (rounds * images.len()) as f64 / start.elapsed().as_secs_f64()
}

/// The training-shaped observation path: 64 envs per thread stepped in lockstep with 80x60
/// observations (each env reusing its recent frames), every frame embedded by the built-in
/// encoder through an exact embedding cache (by observation hash), the frames not cached yet
/// preprocessed and encoded in batches over all threads.
struct PipelineFigures {
    steps_per_s: f64,
    /// Shares of the time: sim + render, preprocessing, encoding.
    shares: [f64; 3],
    /// Fractions of frames taken from the env's frame cache and from the embedding cache.
    frame_hits: f64,
    embedding_hits: f64,
}

fn pipeline_throughput(testset: TestSetName, steps: usize) -> anyhow::Result<PipelineFigures> {
    let threads = rayon::current_num_threads();
    let config = MazeConfig { observation: Some(RenderSettings::default()), ..MazeConfig::paper(testset.size) };
    let n = 64 * threads;
    let envs = (0..n).map(|i| MazeEnv::new(config.clone(), testset.stream(i))).collect::<Result<Vec<_>, _>>()?;
    let encoder = vsn::agent::BatchEncoder::new(|| Encoder::builtin(EncoderOptions::default()), threads, (80, 60))?;
    let mut cache = vsn::agent::EmbeddingCache::default();
    let mut rng = SeedTree::new(0).child("bench-pipeline").stream();
    let (mut runner, _) = VecEnv::new(envs);
    let spent = std::cell::Cell::new([0.0f64; 3]);
    let add = |k: usize, t: Instant| {
        let mut s = spent.get();
        s[k] += t.elapsed().as_secs_f64();
        spent.set(s);
    };
    let rounds = steps.div_ceil(n).max(2);
    for _ in 0..rounds {
        let actions: Vec<Action> = (0..n).map(|_| Action::ALL[rng.randint(3) as usize]).collect();
        let t0 = Instant::now();
        let stepped = runner.step(&actions);
        add(0, t0);
        let frames: Vec<([u8; 32], &vsn::render::Image)> = stepped
            .iter()
            .filter_map(|s| {
                let (outcome, image) = match (&s.reset, &s.reset_observation) {
                    (Some(first), Some(image)) => (first, image),
                    _ => (&s.outcome, s.observation.as_ref()?),
                };
                Some((outcome.observation_hash?, image))
            })
            .collect();
        let keyed: Vec<(&[u8; 32], &vsn::render::Image)> = frames.iter().map(|(h, img)| (h, *img)).collect();
        std::hint::black_box(cache.embed_with(&keyed, |todo| {
            let t1 = Instant::now();
            let tensors = encoder.preprocess(todo);
            add(1, t1);
            let t2 = Instant::now();
            let out = encoder.encode(&tensors);
            add(2, t2);
            out
        })?);
    }
    let spent = spent.get();
    let total: f64 = spent.iter().sum();
    let (hits, misses) = (0..runner.len()).map(|i| runner.frame_counts(i)).fold((0, 0), |a, b| (a.0 + b.0, a.1 + b.1));
    Ok(PipelineFigures {
        steps_per_s: (rounds * n) as f64 / total,
        shares: spent.map(|s| s / total),
        frame_hits: hits as f64 / (hits + misses).max(1) as f64,
        embedding_hits: cache.hit_rate(),
    })
}

/// Encoder throughput figures.
struct EncoderFigures {
    sha256: String,
    dim: usize,
    batch1: f64,
    batch16: f64,
    raw16: f64,
}

/// Images per second through the whole pipeline (preprocess + inference) at batch 1 and 16,
/// and through ONNX Runtime alone on already preprocessed tensors at batch 16.
fn encoder_throughput(mut encoder: Encoder, frames: usize) -> anyhow::Result<EncoderFigures> {
    let set = vsn::world::TestSet::generate(testset_s3());
    let scene = vsn::world::Scene::new(&set.mazes[0].layout, set.mazes[0].box_yaw);
    let renderer = vsn::render::Renderer::new(&scene, vsn::render::default_textures(), RenderSettings::default());
    let images: Vec<vsn::render::Image> =
        (0..frames).map(|i| renderer.render(&vsn::sim::AgentPose { x: 1.5, z: 1.5, dir: 0.1 * i as f64 })).collect();
    let refs: Vec<&vsn::render::Image> = images.iter().collect();
    encoder.embed(&refs[..1])?; // warm-up
    let start = Instant::now();
    for img in &refs {
        encoder.embed(&[img])?;
    }
    let batch1 = frames as f64 / start.elapsed().as_secs_f64();
    let start = Instant::now();
    for chunk in refs.chunks(16) {
        encoder.embed(chunk)?;
    }
    let batch16 = frames as f64 / start.elapsed().as_secs_f64();
    let tensors: Vec<Vec<f32>> = images.iter().map(vsn::agent::preprocess::clip_preprocess).collect();
    let start = Instant::now();
    for chunk in tensors.chunks(16) {
        encoder.embed_tensors(chunk)?;
    }
    let raw16 = frames as f64 / start.elapsed().as_secs_f64();
    Ok(EncoderFigures { sha256: encoder.sha256().to_string(), dim: encoder.dim(), batch1, batch16, raw16 })
}

fn testset_s3() -> TestSetName {
    TestSetName { profile: vsn::world::Profile::Paper, size: 3 }
}
