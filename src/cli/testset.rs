//! `vsn testset NAME`: the mazes of a test set and its fingerprint.

use std::fmt::Write;
use std::process::ExitCode;

use anyhow::Context;
use serde_json::json;
use vsn::world::{TestSet, TestSetName};

/// Arguments of `vsn testset`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Test set: PROFILE-sSIZE (paper-s3, paper-s5, vsn-s3, ...), or a house test set
    /// (house-chair, house-multi).
    name: String,
    /// Print JSON: {"testset", "fingerprint", "mazes": [{"index", "edges", "box_yaw"}]}.
    #[arg(long)]
    json: bool,
}

pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    if vsn::house::HouseSetName::is_house_name(&args.name) {
        return super::house::testset(super::house::TestsetArgs { name: args.name, json: args.json });
    }
    let name = TestSetName::parse(&args.name).context("test set")?;
    let set = TestSet::generate(name);
    if args.json {
        let mazes: Vec<_> = set
            .mazes
            .iter()
            .enumerate()
            .map(|(index, m)| {
                let edges: Vec<_> =
                    m.layout.sorted_edges().into_iter().map(|(a, b)| [[a.row, a.col], [b.row, b.col]]).collect();
                json!({"index": index, "edges": edges, "box_yaw": m.box_yaw})
            })
            .collect();
        let doc = json!({"testset": name.name(), "fingerprint": set.fingerprint(), "mazes": mazes});
        super::emit(&format!("{doc}\n"))?;
    } else {
        let mut out = String::new();
        writeln!(out, "test set {} · {} mazes · fingerprint {}", name.name(), set.mazes.len(), set.fingerprint())?;
        writeln!(out, "{:>5}  {:>5}  {:>9}  edges (row,col)-(row,col)", "maze", "rooms", "box yaw")?;
        for (i, m) in set.mazes.iter().enumerate() {
            let edges: Vec<String> = m
                .layout
                .sorted_edges()
                .iter()
                .map(|(a, b)| format!("{},{}-{},{}", a.row, a.col, b.row, b.col))
                .collect();
            writeln!(out, "{i:>5}  {:>5}  {:>9.5}  {}", m.layout.solution_rooms(), m.box_yaw, edges.join(" "))?;
        }
        super::emit(&out)?;
    }
    Ok(ExitCode::SUCCESS)
}
