//! `vsn report RUN... --out DIR`: an HTML page over verified runs.

use std::path::PathBuf;
use std::process::ExitCode;

use vsn::report::{ReportOptions, write_report};

use super::{interrupt, progress};

/// Arguments of `vsn report`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Run directories (complete and intact), in the order the page lists them.
    #[arg(required = true)]
    runs: Vec<PathBuf>,
    /// The folder to write (index.html and the images it shows; must not exist).
    #[arg(long)]
    out: PathBuf,
    /// Trajectory figures per run: this many successes and this many failures.
    #[arg(long, default_value_t = 3)]
    trajectories: usize,
}

pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    if args.trajectories > 50 {
        anyhow::bail!("--trajectories: {} is out of range (accepted: 0 to 50)", args.trajectories);
    }
    let runs: Vec<&std::path::Path> = args.runs.iter().map(PathBuf::as_path).collect();
    let bar = progress::verified_then_read(&runs, "report");
    interrupt::on_interrupt(interrupt::Kept::Output(args.out.clone()), Some(&bar));
    let options = ReportOptions { trajectories: args.trajectories };
    let summary = write_report(&runs, &args.out, &options, &|| bar.inc(1))?;
    bar.finish_and_clear();
    super::emit(&format!(
        "wrote {}: {} run(s), {} images\n",
        args.out.join("index.html").display(),
        summary.runs,
        summary.files.len()
    ))?;
    Ok(ExitCode::SUCCESS)
}
