//! `vsn render`: PNGs of the agent's view or the top-down map, after optional actions.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Context;
use vsn::env::{MazeEnv, parse_actions};
use vsn::render::{MazeTextures, RenderSettings, Renderer, default_textures, parse_size, render_top_down};
use vsn::sim::AgentPose;

use super::common::TaskArgs;

/// Which picture to draw.
#[derive(Clone, Copy, Debug, clap::ValueEnum)]
enum View {
    /// The agent's egocentric RGB camera.
    Ego,
    /// The map from above, with the trajectory.
    Top,
}

/// Arguments of `vsn render`.
#[derive(Debug, clap::Args)]
pub struct Args {
    #[command(flatten)]
    task: TaskArgs,
    /// Index of the test maze.
    #[arg(long, default_value_t = 0)]
    maze: usize,
    /// Actions to play first (file of ids, `-` for stdin); the picture shows the final state.
    #[arg(long)]
    actions: Option<String>,
    /// Put the agent at X,Z facing DIR radians instead (after any actions), e.g. for figures.
    #[arg(long, value_name = "X,Z,DIR")]
    pose: Option<String>,
    /// ego: the agent's camera; top: the map.
    #[arg(long, value_enum, default_value = "ego")]
    view: View,
    /// Image size WIDTHxHEIGHT for the ego view [default: 80x60, the reference's observation]
    /// (the top view's size follows the maze and --scale).
    #[arg(long)]
    size: Option<String>,
    /// Anti-aliasing rays per pixel across (coverage down each ray is exact).
    #[arg(long, default_value_t = RenderSettings::default().supersample)]
    supersample: usize,
    /// Use Miniworld's own texture PNGs from this folder (an installed `miniworld` package's
    /// `textures/`) instead of the built-in procedural ones.
    #[arg(long, value_name = "DIR")]
    textures: Option<PathBuf>,
    /// Pixels per metre of the top view.
    #[arg(long, default_value_t = 40.0)]
    scale: f64,
    /// Output PNG.
    #[arg(long, required_unless_present_any = ["every_step", "hash"])]
    out: Option<PathBuf>,
    /// Print the SHA-256 of the final picture's pixels (as step hashes use it), as the only
    /// output (instead of the lines naming what was written).
    #[arg(long)]
    hash: bool,
    /// Write one PNG per step (step_0000.png, ...) into this folder instead.
    #[arg(long)]
    every_step: Option<PathBuf>,
}

pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    let (testset, config) = args.task.maze(&args.task.testset, "--testset")?;
    testset.check_index(args.maze).context("--maze")?;
    if args.size.is_some() && matches!(args.view, View::Top) {
        anyhow::bail!(
            "--size sets the ego view's image; the top view's size follows the maze and --scale (pixels per metre, default 40)"
        );
    }
    let (width, height) = parse_size(args.size.as_deref().unwrap_or("80x60")).context("--size")?;
    if !(1..=8).contains(&args.supersample) {
        anyhow::bail!("--supersample: {} is out of range (accepted: 1 to 8)", args.supersample);
    }
    if !(args.scale.is_finite() && args.scale > 0.0 && args.scale <= 400.0) {
        anyhow::bail!("--scale: {} is out of range (accepted: more than 0, at most 400 pixels per metre)", args.scale);
    }
    let actions = match &args.actions {
        Some(source) => {
            parse_actions(&super::read_input(source)?).with_context(|| format!("actions file '{source}'"))?
        }
        None => Vec::new(),
    };
    let mut env = MazeEnv::new(config, testset.stream(args.maze))?;
    let mut poses: Vec<AgentPose> = vec![env.reset().pose];
    for &action in &actions {
        match env.step(action) {
            Some(outcome) => poses.push(outcome.pose),
            None => break,
        }
    }
    let scene = env.scene().context("no episode")?.clone();
    if let Some(text) = &args.pose {
        let pose = parse_pose(text).with_context(|| format!("--pose '{text}'"))?;
        let [ex, ez] = scene.extent();
        if !((0.0..=ex).contains(&pose.x) && (0.0..=ez).contains(&pose.z)) {
            anyhow::bail!(
                "--pose '{text}': ({}, {}) is outside the maze (accepted: x in 0 to {ex}, z in 0 to {ez})",
                pose.x,
                pose.z
            );
        }
        poses.push(pose);
    }
    let settings = RenderSettings { supersample: args.supersample, ..RenderSettings::sized(width, height) };
    let textures = match &args.textures {
        Some(dir) => std::sync::Arc::new(MazeTextures::load_miniworld(dir).context("--textures")?),
        None => default_textures(),
    };
    let renderer = Renderer::new(&scene, textures, settings);
    let draw = |upto: usize| match args.view {
        View::Ego => renderer.render(&poses[upto]),
        View::Top => render_top_down(&scene, &poses[..=upto], args.scale),
    };
    if let Some(dir) = &args.every_step {
        std::fs::create_dir_all(dir).with_context(|| format!("creating '{}'", dir.display()))?;
        for i in 0..poses.len() {
            draw(i).write_png(&dir.join(format!("step_{i:04}.png")))?;
        }
        if !args.hash {
            super::emit(&format!("wrote {} pictures to {}\n", poses.len(), dir.display()))?;
        }
    }
    if args.out.is_some() || args.hash {
        let image = draw(poses.len() - 1);
        if let Some(out) = &args.out {
            image.write_png(out)?;
        }
        super::emit(&super::common::written(&image, args.out.as_deref(), args.hash))?;
    }
    Ok(ExitCode::SUCCESS)
}

fn parse_pose(text: &str) -> anyhow::Result<AgentPose> {
    let parts: Vec<f64> = text
        .split(',')
        .map(|p| p.trim().parse::<f64>().ok().filter(|v| v.is_finite()))
        .collect::<Option<_>>()
        .context("expected three finite numbers X,Z,DIR (metres, metres, radians)")?;
    match parts[..] {
        [x, z, dir] => Ok(AgentPose { x, z, dir }),
        _ => anyhow::bail!("expected three finite numbers X,Z,DIR (metres, metres, radians)"),
    }
}
