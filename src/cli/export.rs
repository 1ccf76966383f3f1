//! `vsn export lerobot RUN --out DIR`, `vsn export minari RUN --out DIR` (the folder may also
//! follow the run, as these exports first took it), `vsn export rerun RUN --out FILE`: a run in
//! another tool's format;
//! `vsn export onnx CHECKPOINT --out FILE`: a trained policy as an ONNX model.

use std::path::PathBuf;
use std::process::ExitCode;

use super::interrupt;

/// Arguments of `vsn export`.
#[derive(Debug, clap::Args)]
pub struct Args {
    #[command(subcommand)]
    format: Format,
}

#[derive(Debug, clap::Subcommand)]
enum Format {
    /// A LeRobot v3.0 dataset (meta/, data/; images as PNG bytes in observation.images.ego).
    #[command(override_usage = "vsn export lerobot <RUN> --out <OUT>   (or: vsn export lerobot <RUN> <OUT>)")]
    Lerobot {
        /// The run directory (complete and intact).
        run: PathBuf,
        #[command(flatten)]
        out: DatasetOut,
    },
    /// A Minari dataset (data/metadata.json, data/K/part-0.parquet: observations from the
    /// stored images, actions, rewards, terminations, truncations, infos; the env spec that
    /// recover_environment() makes). The run must store images (vsn record --images). The
    /// folder is named by the dataset's id NAME-vN (e.g. paper-s3-v0): load it with
    /// MINARI_DATASETS_PATH set to its parent.
    #[command(override_usage = "vsn export minari <RUN> --out <OUT>   (or: vsn export minari <RUN> <OUT>)")]
    Minari {
        /// The run directory (complete and intact, recorded with --images).
        run: PathBuf,
        #[command(flatten)]
        out: DatasetOut,
    },
    /// A Rerun recording (.rrd): 3-D maze, agent and path, egocentric and top-down images,
    /// reward/return/distance/action series, on `step`, `frame` and `episode` timelines.
    Rerun {
        /// The run directory (complete and intact).
        run: PathBuf,
        /// The episodes to export (all when none is given).
        #[arg(long = "episode", value_name = "K")]
        episodes: Vec<usize>,
        /// The .rrd file to write (must not exist).
        #[arg(long)]
        out: PathBuf,
    },
    /// A trained policy (its features, frame stack, actor and critic) as an ONNX model under
    /// the contract `vsn eval --policy` reads: `vsn eval --policy FILE --mode M` plays what
    /// `vsn eval --checkpoint CHECKPOINT --mode M` plays.
    Onnx {
        /// A training run (its latest checkpoint) or one of its checkpoints/update-NNNNNN.safetensors.
        checkpoint: PathBuf,
        /// The .onnx file to write (must not exist).
        #[arg(long)]
        out: PathBuf,
    },
}

/// A dataset export's folder: `--out DIR`, as every command names what it writes, or given
/// after the run, as these exports first took it (one of the two).
#[derive(Debug, clap::Args)]
#[group(required = true, multiple = false)]
struct DatasetOut {
    /// The dataset folder to write (must not exist).
    #[arg(long = "out", value_name = "OUT")]
    out: Option<PathBuf>,
    /// The same folder, after the run (`vsn export FORMAT RUN OUT`).
    #[arg(value_name = "OUT")]
    after_run: Option<PathBuf>,
}

impl DatasetOut {
    /// The folder (clap requires one of the two).
    fn path(&self) -> PathBuf {
        self.out.clone().or_else(|| self.after_run.clone()).unwrap_or_default()
    }
}

pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    let out = match &args.format {
        Format::Lerobot { out, .. } | Format::Minari { out, .. } => out.path(),
        Format::Rerun { out, .. } | Format::Onnx { out, .. } => out.clone(),
    };
    interrupt::on_interrupt(interrupt::Kept::Output(out.clone()), None);
    match args.format {
        Format::Lerobot { run, .. } => {
            let bar = export_bar(&run, "export lerobot", &out);
            let (episodes, frames) = vsn::export::export_lerobot(&run, &out, &|| bar.inc(1))?;
            bar.finish_and_clear();
            super::emit(&format!(
                "wrote LeRobot {} dataset {}: {episodes} episodes, {frames} frames\n",
                vsn::export::LEROBOT_VERSION,
                out.display()
            ))?;
        }
        Format::Minari { run, .. } => {
            let bar = export_bar(&run, "export minari", &out);
            let done = vsn::export::export_minari(&run, &out, &|| bar.inc(1))?;
            bar.finish_and_clear();
            super::emit(&format!(
                "wrote Minari dataset {} (id {}, {} data, minari_version {}): {} episodes, {} steps, {} bytes\n",
                out.display(),
                done.dataset_id,
                vsn::export::MINARI_DATA_FORMAT,
                vsn::export::MINARI_VERSION,
                done.episodes,
                done.steps,
                done.bytes
            ))?;
        }
        Format::Rerun { run, episodes, out } => return rerun(&run, &episodes, &out),
        Format::Onnx { checkpoint, out } => return onnx(&checkpoint, &out),
    }
    Ok(ExitCode::SUCCESS)
}

/// The progress bar of an export of `run` into `out`: each committed episode verified, then
/// each read to be written (none where `run` is not a readable recorded run, which the export
/// then names).
fn export_bar(run: &std::path::Path, label: &str, out: &std::path::Path) -> indicatif::ProgressBar {
    let bar = super::progress::verified_then_read(&[run], label);
    interrupt::on_interrupt(interrupt::Kept::Output(out.to_path_buf()), Some(&bar));
    bar
}

#[cfg(feature = "rerun")]
fn rerun(run: &std::path::Path, episodes: &[usize], out: &std::path::Path) -> anyhow::Result<ExitCode> {
    let bar = export_bar(run, "export rerun", out);
    let done = vsn::export::export_rerun(run, episodes, out, &|| bar.inc(1))?;
    bar.finish_and_clear();
    super::emit(&format!(
        "wrote Rerun {} recording {}: {} episodes, {} steps, recording id {}\n",
        vsn::export::RERUN_VERSION,
        out.display(),
        done.episodes,
        done.steps,
        done.recording_id
    ))?;
    Ok(ExitCode::SUCCESS)
}

#[cfg(not(feature = "rerun"))]
fn rerun(_: &std::path::Path, _: &[usize], _: &std::path::Path) -> anyhow::Result<ExitCode> {
    anyhow::bail!(
        "this vsn was built without Rerun export; rebuild it with its default features (`cargo build --release`)"
    )
}

#[cfg(feature = "train")]
fn onnx(checkpoint: &std::path::Path, out: &std::path::Path) -> anyhow::Result<ExitCode> {
    let done = vsn::export::export_onnx(checkpoint, out)?;
    let [w, h] = done.observe;
    let goal = done.goal.map_or(String::new(), |g| format!(", goal float32 [N, {g}]"));
    super::emit(&format!(
        "wrote ONNX policy {} ({} bytes): obs uint8 [N, {h}, {w}, 3]{goal}, a stack of {} frames of {} features, probs [N, {}] and value\n",
        out.display(),
        done.bytes,
        done.n_stack,
        done.features,
        done.actions
    ))?;
    Ok(ExitCode::SUCCESS)
}

#[cfg(not(feature = "train"))]
fn onnx(_: &std::path::Path, _: &std::path::Path) -> anyhow::Result<ExitCode> {
    anyhow::bail!(
        "this vsn was built without the 'train' feature, which reads checkpoints; rebuild it with default features"
    )
}
