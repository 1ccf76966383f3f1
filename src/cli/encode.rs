//! `vsn encode`: embeddings of a rollout's observations or of image files, to Parquet.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Context;
use vsn::agent::{Encoder, EncoderOptions};
use vsn::env::{MazeConfig, MazeEnv, parse_actions};
use vsn::record::{EmbeddingRow, write_embeddings};
use vsn::render::{Image, RenderSettings};
use vsn::world::TestSetName;

/// Arguments of `vsn encode`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// ONNX encoder [default: the built-in tiny encoder, random weights, not CLIP].
    #[arg(long)]
    model: Option<PathBuf>,
    /// Test set of the rollout to encode.
    #[arg(long, requires = "maze", conflicts_with = "images")]
    testset: Option<String>,
    /// Test maze of the rollout.
    #[arg(long, requires = "testset")]
    maze: Option<usize>,
    /// Actions of the rollout (file of ids, `-` for stdin); without, only the first frame.
    #[arg(long, requires = "testset")]
    actions: Option<String>,
    /// Image files to encode instead of a rollout.
    #[arg(required_unless_present = "testset")]
    images: Vec<PathBuf>,
    /// Frames per inference batch.
    #[arg(long, default_value_t = 16)]
    batch: usize,
    /// Intra-op threads (more than 1 gives up bit-for-bit repeatability).
    #[arg(long, default_value_t = 1)]
    threads: usize,
    /// Output Parquet file.
    #[arg(long)]
    out: PathBuf,
}

pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    if !(1..=1024).contains(&args.batch) {
        anyhow::bail!("--batch: {} is out of range (accepted: 1 to 1024)", args.batch);
    }
    let frames: Vec<(String, Option<i64>, Image)> = match (&args.testset, args.maze) {
        (Some(name), Some(maze)) => {
            let testset = TestSetName::parse(name).context("--testset")?;
            testset.check_index(maze).context("--maze")?;
            let actions = match &args.actions {
                Some(src) => {
                    parse_actions(&super::read_input(src)?).with_context(|| format!("actions file '{src}'"))?
                }
                None => Vec::new(),
            };
            let config = MazeConfig { observation: Some(RenderSettings::default()), ..MazeConfig::paper(testset.size) };
            let mut env = MazeEnv::new(config, testset.stream(maze))?;
            env.reset();
            let source = format!("{}/maze/{maze}", testset.name());
            let mut frames = vec![(source.clone(), Some(0), env.observation().context("no observation")?.clone())];
            for a in actions {
                let Some(step) = env.step(a) else { break };
                frames.push((
                    source.clone(),
                    Some(step.step as i64),
                    env.observation().context("no observation")?.clone(),
                ));
            }
            frames
        }
        _ => args
            .images
            .iter()
            .map(|p| Ok((p.display().to_string(), None, Image::read_png(p)?)))
            .collect::<anyhow::Result<_>>()?,
    };
    let options = EncoderOptions { intra_threads: args.threads, deterministic: args.threads <= 1 };
    let mut encoder = match &args.model {
        Some(path) => Encoder::load(path, options)?,
        None => Encoder::builtin(options)?,
    };
    let mut rows = Vec::with_capacity(frames.len());
    for chunk in frames.chunks(args.batch) {
        let images: Vec<&Image> = chunk.iter().map(|(_, _, img)| img).collect();
        for ((source, step, img), embedding) in chunk.iter().zip(encoder.embed(&images)?) {
            rows.push(EmbeddingRow { source: source.clone(), step: *step, observation_hash: img.sha256(), embedding });
        }
    }
    write_embeddings(&args.out, &rows, encoder.dim())?;
    super::emit(&format!(
        "encoded {} frames into {} ({}-d, encoder sha256 {})\n",
        rows.len(),
        args.out.display(),
        encoder.dim(),
        encoder.sha256()
    ))?;
    Ok(ExitCode::SUCCESS)
}
