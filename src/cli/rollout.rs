//! `vsn rollout`: one test maze played with given actions, one JSON line per step.

use std::process::ExitCode;

use anyhow::Context;
use serde_json::json;
use vsn::env::{MazeEnv, StepChain, StepOutcome, parse_actions};
use vsn::hash::hex;

use super::common::TaskArgs;

/// Arguments of `vsn rollout`.
#[derive(Debug, clap::Args)]
pub struct Args {
    #[command(flatten)]
    task: TaskArgs,
    /// Index of the test maze.
    #[arg(long)]
    maze: usize,
    /// File of action ids (0 turn_left, 1 turn_right, 2 move_forward), separated by
    /// whitespace or commas; `-` reads standard input.
    #[arg(long)]
    actions: String,
}

pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    let (testset, config) = args.task.maze(&args.task.testset, "--testset")?;
    testset.check_index(args.maze).context("--maze")?;
    let text = super::read_input(&args.actions)?;
    let actions = parse_actions(&text).with_context(|| format!("actions file '{}'", args.actions))?;
    let mut env = MazeEnv::new(config, testset.stream(args.maze))?;
    let mut last = env.reset();
    let mut chain = StepChain::default();
    let mut out = String::new();
    print_step(&mut out, &last, &mut chain);
    for (i, &action) in actions.iter().enumerate() {
        if last.done {
            eprintln!(
                "vsn: note: the episode ended at step {}; {} remaining actions ignored",
                last.step,
                actions.len() - i
            );
            break;
        }
        if let Some(outcome) = env.step(action) {
            last = outcome;
            print_step(&mut out, &last, &mut chain);
        }
    }
    super::emit(&out)?;
    Ok(ExitCode::SUCCESS)
}

/// One step's JSON line, with the chained state hash up to it (the hash `vsn eval` and the
/// Python env give for the same steps).
fn print_step(out: &mut String, s: &StepOutcome, chain: &mut StepChain) {
    chain.push(s);
    let line = json!({
        "step": s.step,
        "action": s.action.map(|a| a.id()),
        "x": s.pose.x,
        "z": s.pose.z,
        "dir": s.pose.dir,
        "reward": s.action.map(|_| s.reward),
        "done": s.done,
        "success": s.success,
        "reached": s.reached,
        "state_hash": hex(&chain.digest()),
    });
    out.push_str(&line.to_string());
    out.push('\n');
}
