//! `vsn compare A B`: two evaluations on the same seeded test episodes, compared pair by pair
//! (an exact McNemar test on successes, paired bootstrap intervals on the success, SPL and
//! steps differences) and, when each side is a group of training seeds, across seeds (the
//! probability of improvement with its interval); one line says what the data can tell.

use std::fmt::Write;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::Context;
use vsn::eval::Evaluation;
use vsn::record::open_run;
use vsn::stats::{Comparison, DEFAULT_RESAMPLES, Scores};

/// Arguments of `vsn compare`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// A: an evaluation (`vsn eval --json --per-episode` output, a golden's evaluation file
    /// goldens/NAME-TESTSET.json, a recorded run such as `vsn eval --out`'s), or a folder of
    /// them, one per training seed.
    a: PathBuf,
    /// B, as A.
    b: PathBuf,
    /// The mode to read from a golden's evaluation file (it holds one row per mode).
    #[arg(long, default_value = "egreedy:0.2")]
    mode: String,
    /// Bootstrap resamples of each interval.
    #[arg(long, default_value_t = DEFAULT_RESAMPLES)]
    resamples: usize,
    /// Root seed of the resampling (the same seed gives the same bytes).
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Print JSON.
    #[arg(long)]
    json: bool,
}

/// The evaluations `path` holds: one, or a folder's (its entries in name order).
fn side(path: &Path, mode: &str) -> anyhow::Result<Vec<Scores>> {
    if path.is_dir() && !path.join("manifest.json").is_file() && !vsn::record::is_training_run(path) {
        let mut entries: Vec<PathBuf> = std::fs::read_dir(path)
            .with_context(|| format!("reading '{}'", path.display()))?
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| p.join("manifest.json").is_file() || p.extension().is_some_and(|e| e == "json"))
            .collect();
        entries.sort();
        if entries.is_empty() {
            anyhow::bail!(
                "{}: holds no evaluation (accepted: eval JSON files, golden evaluation files or recorded runs, one per seed)",
                path.display()
            );
        }
        return entries.iter().map(|p| one(p, mode)).collect();
    }
    Ok(vec![one(path, mode)?])
}

/// The one evaluation at `path`.
fn one(path: &Path, mode: &str) -> anyhow::Result<Scores> {
    let name = path.display().to_string();
    let row = if path.is_file() {
        let text = std::fs::read_to_string(path).with_context(|| format!("reading '{name}'"))?;
        let doc: serde_json::Value =
            serde_json::from_str(&text).map_err(|e| anyhow::anyhow!("{name}: not JSON ({e})"))?;
        if doc.get("per_episode").is_some() {
            doc
        } else if let Some(row) = doc.get(mode) {
            row.clone()
        } else {
            let modes: Vec<&str> = doc.as_object().map_or(Vec::new(), |m| m.keys().map(String::as_str).collect());
            anyhow::bail!("{name}: no row for --mode {mode} (accepted: {})", modes.join(", "));
        }
    } else {
        vsn::on_run!(open_run(path)?, run => Evaluation::of_run(&run)?.table_row(true), dir => anyhow::bail!(
            "{} is a training run: evaluate it first (vsn eval --checkpoint {} --json --per-episode > EVAL.json, or --out EVAL) and compare the evaluations",
            dir.display(),
            dir.display()
        ))
    };
    Scores::of_row(&name, &row).map_err(anyhow::Error::msg)
}

pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    if !(100..=1_000_000).contains(&args.resamples) {
        anyhow::bail!("--resamples: {} is out of range (accepted: 100 to 1000000)", args.resamples);
    }
    let (a, b) = (side(&args.a, &args.mode)?, side(&args.b, &args.mode)?);
    let seeds = vsn::seed::SeedTree::new(args.seed).child("compare");
    let c = Comparison::of(&a, &b, args.resamples, &seeds).map_err(anyhow::Error::msg)?;
    if args.json {
        let doc = serde_json::json!({"a": args.a.display().to_string(), "b": args.b.display().to_string(), "comparison": c, "verdict": c.verdict()});
        super::emit(&format!("{doc}\n"))?;
        return Ok(ExitCode::SUCCESS);
    }
    let mut out = String::new();
    let pct = 100.0 * c.confidence;
    writeln!(out, "{} · {} episodes paired · fingerprint {}", c.testset, c.episodes, c.fingerprint)?;
    writeln!(out, "  A {} ({} run{}): success {:.2}", args.a.display(), c.runs[0], plural(c.runs[0]), c.success[0])?;
    writeln!(out, "  B {} ({} run{}): success {:.2}", args.b.display(), c.runs[1], plural(c.runs[1]), c.success[1])?;
    writeln!(
        out,
        "  episodes only A solved {}, only B {}: exact McNemar p = {:.3e}",
        c.discordant[0], c.discordant[1], c.mcnemar_p
    )?;
    for (label, d) in
        [("success", c.success_difference), (c.spl_key.as_str(), c.spl_difference), ("steps", c.steps_difference)]
    {
        writeln!(
            out,
            "  A − B {label:<10} {:+.3} [{:+.3}, {:+.3}] ({pct:.0} % paired bootstrap)",
            d.value, d.low, d.high
        )?;
    }
    if let Some(p) = c.probability_of_improvement {
        writeln!(out, "  P(A > B) across seeds {:.2} [{:.2}, {:.2}]", p.value, p.low, p.high)?;
    }
    writeln!(out, "{}", c.verdict())?;
    super::emit(&out)?;
    Ok(ExitCode::SUCCESS)
}

fn plural(n: usize) -> &'static str {
    if n == 1 { "" } else { "s" }
}
