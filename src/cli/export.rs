//! `vsn export lerobot RUN OUT`: a run in another tool's format.

use std::path::PathBuf;
use std::process::ExitCode;

/// Arguments of `vsn export`.
#[derive(Debug, clap::Args)]
pub struct Args {
    #[command(subcommand)]
    format: Format,
}

#[derive(Debug, clap::Subcommand)]
enum Format {
    /// A LeRobot v3.0 dataset (meta/, data/; images as PNG bytes in observation.images.ego).
    Lerobot {
        /// The run directory (complete and intact).
        run: PathBuf,
        /// The dataset folder to write (must not exist).
        out: PathBuf,
    },
}

pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    match args.format {
        Format::Lerobot { run, out } => {
            let (episodes, frames) = vsn::record::export_lerobot(&run, &out)?;
            super::emit(&format!(
                "wrote LeRobot {} dataset {}: {episodes} episodes, {frames} frames\n",
                vsn::record::LEROBOT_VERSION,
                out.display()
            ))?;
        }
    }
    Ok(ExitCode::SUCCESS)
}
