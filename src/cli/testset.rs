//! `vsn testset NAME`: the mazes (or houses and episodes) of a test set and its fingerprint.

use std::fmt::Write;
use std::process::ExitCode;

use anyhow::Context;
use serde_json::json;
use vsn::house::{HouseSet, HouseSetName};
use vsn::world::{TestSet, TestSetName};

/// Arguments of `vsn testset`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Test set: PROFILE-sSIZE (paper-s3, paper-s5, vsn-s3, ...), or a house test set
    /// (house-chair, house-multi, house-one).
    name: String,
    /// Print JSON: {"testset", "fingerprint", "mazes": [{"index", "edges", "box_yaw"}]}.
    #[arg(long)]
    json: bool,
}

pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    if HouseSetName::is_house_name(&args.name) {
        return house_testset(args);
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

/// `vsn testset house-...`: the houses and episodes of a house test set.
fn house_testset(args: Args) -> anyhow::Result<ExitCode> {
    let name = HouseSetName::parse(&args.name).context("test set")?;
    let set = HouseSet::generate(name);
    if args.json {
        let houses: Vec<_> = set
            .houses
            .iter()
            .enumerate()
            .map(|(k, w)| {
                serde_json::json!({"index": k, "attempt": w.attempt, "hash": HouseSet::house_hash(&w.house), "house": w.house})
            })
            .collect();
        let doc = serde_json::json!({
            "testset": name.name(), "fingerprint": set.fingerprint(), "houses": houses, "episodes": set.episodes,
        });
        super::emit(&format!("{doc}\n"))?;
    } else {
        let mut out = String::new();
        writeln!(
            out,
            "test set {} · {} houses · {} episodes · fingerprint {}",
            name.name(),
            set.houses.len(),
            set.episodes.len(),
            set.fingerprint()
        )?;
        writeln!(out, "{:>5}  {:>5}  {:>13}  {:>7}  {:>6}  rooms", "house", "rooms", "size (m)", "objects", "chairs")?;
        for (k, w) in set.houses.iter().enumerate() {
            let h = &w.house;
            let chairs = h.objects.iter().filter(|o| o.category == vsn::house::Category::Chair).count();
            let rooms: Vec<&str> = h.rooms.iter().map(|r| r.kind.name()).collect();
            writeln!(
                out,
                "{k:>5}  {:>5}  {:>5.2} × {:>5.2}  {:>7}  {chairs:>6}  {}",
                h.rooms.len(),
                h.extent[0],
                h.extent[1],
                h.objects.len(),
                rooms.join(" ")
            )?;
        }
        writeln!(
            out,
            "{:>7}  {:>5}  {:>10}  {:>15}  {:>6}  {:>8}",
            "episode", "house", "category", "start (x, z)", "yaw", "geodesic"
        )?;
        for (i, e) in set.episodes.iter().enumerate() {
            writeln!(
                out,
                "{i:>7}  {:>5}  {:>10}  {:>6.3}, {:>6.3}  {:>6.3}  {:>8.3}",
                e.house,
                e.category.name(),
                e.start[0],
                e.start[1],
                e.yaw,
                e.geodesic
            )?;
        }
        super::emit(&out)?;
    }
    Ok(ExitCode::SUCCESS)
}
