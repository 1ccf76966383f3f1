//! Results over training seeds: sweeps (`vsn train --seeds`, on one machine or in shards as a
//! cluster runs them), tables over seeds (IQM and a stratified bootstrap interval) and paired
//! comparisons (`vsn compare`).

mod common;

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

const ROOT: &str = env!("CARGO_MANIFEST_DIR");

fn vsn(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_vsn")).args(args).current_dir(ROOT).output().expect("vsn runs")
}

fn ok(args: &[&str]) -> String {
    let o = vsn(args);
    assert!(o.status.success(), "{args:?}: {}", String::from_utf8_lossy(&o.stderr));
    String::from_utf8(o.stdout).unwrap()
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

fn tmp(name: &str) -> PathBuf {
    let dir = common::scratch().join(format!("vsn-seeds-{name}"));
    let _ = std::fs::remove_dir_all(&dir);
    dir
}

/// `configs/tiny-s2.toml` with 3 updates.
fn short_config() -> PathBuf {
    let text = std::fs::read_to_string(Path::new(ROOT).join("configs/tiny-s2.toml")).unwrap();
    let path = common::scratch().join("vsn-seeds-tiny.toml");
    std::fs::write(&path, text.replace("\nupdates = 30\n", "\nupdates = 3\n")).unwrap();
    path
}

/// Every file below `dir` with its bytes, by relative path.
fn tree(dir: &Path) -> Vec<(PathBuf, Vec<u8>)> {
    common::tree(dir)
}

#[test]
fn a_sweep_in_shards_is_the_sweep_of_one_machine_byte_for_byte() {
    let config = short_config();
    let (one, shards) = (tmp("one-machine"), tmp("shards"));
    ok(&["train", "--config", s(&config), "--seeds", "0..3", "--out", s(&one), "--threads", "2"]);
    // Shard 1 of 2 first, stopped after an update and resumed, as a rescheduled task does.
    ok(&[
        "train",
        "--config",
        s(&config),
        "--seeds",
        "0..3",
        "--shard",
        "1/2",
        "--out",
        s(&shards),
        "--stop-after",
        "1",
    ]);
    ok(&["train", "--config", s(&config), "--seeds", "0..3", "--shard", "1/2", "--out", s(&shards), "--threads", "1"]);
    ok(&["train", "--config", s(&config), "--seeds", "0..3", "--shard", "0/2", "--out", s(&shards)]);
    assert_eq!(tree(&one), tree(&shards));
    let runs: Vec<String> =
        std::fs::read_dir(&one).unwrap().map(|e| e.unwrap().file_name().into_string().unwrap()).collect();
    assert_eq!(runs.len(), 3, "{runs:?}");
    for k in 0..3 {
        let run = one.join(format!("seed-{k}"));
        assert_eq!(vsn(&["verify", s(&run)]).status.code(), Some(0), "each seed is an ordinary run");
        let train: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(run.join("train.json")).unwrap()).unwrap();
        assert_eq!(train["config"]["seed"], k, "seed-{k} trains with seed {k}");
    }
    // A complete sweep is left as it is; bad seed lists and shards are one-line errors.
    assert!(ok(&["train", "--config", s(&config), "--seeds", "0..3", "--out", s(&one)]).contains("nothing to resume"));
    assert_eq!(tree(&one), tree(&shards));
    for (seeds, needle) in [("3..1", "names no seeds"), ("0,0", "names no seeds"), ("x", "names no seeds")] {
        common::assert_one_line_error(
            &vsn(&["train", "--config", s(&config), "--seeds", seeds, "--out", s(&tmp("bad"))]),
            &[needle],
        );
    }
    common::assert_one_line_error(
        &vsn(&["train", "--config", s(&config), "--seeds", "0..2", "--shard", "0/3", "--out", s(&tmp("bad"))]),
        &["--shard", "more shards than seeds"],
    );

    // The table over the sweep: one row per seed, then one over the seeds, the same bytes on 1
    // and 2 threads.
    let runs: Vec<String> = (0..3).map(|k| s(&one.join(format!("seed-{k}"))).to_string()).collect();
    let mut args: Vec<&str> = vec!["table"];
    args.extend(runs.iter().map(String::as_str));
    let text = ok(&args);
    assert!(text.contains("Over training seeds"), "{text}");
    let sweep = one.file_name().unwrap().to_str().unwrap();
    assert!(text.lines().any(|l| l.starts_with(&format!("| {sweep} | egreedy:0.2 | 3 × 100 |"))), "{text}");
    args.extend(["--threads", "1"]);
    assert_eq!(ok(&args), text, "the same bytes on 1 thread");
    args.push("--json");
    let json = ok(&args);
    let group: serde_json::Value = serde_json::from_str(json.lines().last().unwrap()).unwrap();
    assert_eq!(group["seeds"], serde_json::json!([0, 1, 2]));
    let success = &group["success"];
    let per_seed: Vec<f64> = success["per_seed"].as_array().unwrap().iter().map(|v| v.as_f64().unwrap()).collect();
    assert_eq!(success["iqm"].as_f64().unwrap(), vsn::stats::iqm(&per_seed));
    assert!(success["low"].as_f64().unwrap() <= success["iqm"].as_f64().unwrap());
    assert!(success["iqm"].as_f64().unwrap() <= success["high"].as_f64().unwrap());

    // Under several evaluation seeds: a row per evaluation seed (the first one's the plain
    // table's), each training seed's score their mean, and the spread they make alone.
    let mut several = vec!["table", runs[0].as_str(), runs[1].as_str(), "--mode", "sample", "--json"];
    let plain = ok(&several);
    several.extend(["--eval-seeds", "2"]);
    let lines: Vec<serde_json::Value> =
        ok(&several).lines().map(|l| serde_json::from_str(l).unwrap()).collect::<Vec<_>>();
    assert_eq!(lines.len(), 5, "two rows per run, one over seeds");
    let first: serde_json::Value = serde_json::from_str(plain.lines().next().unwrap()).unwrap();
    assert_eq!(lines[0], first, "evaluation seed 0 is the plain table's row");
    assert_eq!((lines[0]["seed"].as_u64(), lines[1]["seed"].as_u64()), (Some(0), Some(1)));
    let group = &lines[4];
    assert_eq!((&group["seeds"], &group["eval_seeds"]), (&serde_json::json!([0, 1]), &serde_json::json!([0, 1])));
    for k in 0..2 {
        let (a, b) =
            (lines[2 * k]["success"]["mean"].as_f64().unwrap(), lines[2 * k + 1]["success"]["mean"].as_f64().unwrap());
        assert_eq!(group["success"]["per_seed"][k].as_f64().unwrap(), (a + b) / 2.0);
    }
    assert!(group["eval_spread"]["success"].as_f64().unwrap() >= 0.0, "{group}");
    common::assert_one_line_error(&vsn(&["table", &runs[0], "--eval-seeds", "0"]), &["--eval-seeds", "1 to 100"]);

    // The report over the sweep and its recorded evaluations: the same row over seeds as the
    // table's, each seed's score, a performance profile and one learning-curve band, the same
    // bytes twice.
    let evaluations = tmp("report-evaluations");
    let mut table = vec!["table"];
    table.extend(runs.iter().map(String::as_str));
    table.extend(["--out", s(&evaluations)]);
    let tabled = ok(&table);
    let row = tabled.lines().find(|l| l.starts_with(&format!("| {sweep} |"))).unwrap();
    let iqm_interval = row.split(" | ").nth(3).unwrap().to_string();
    let reports = [tmp("report-a"), tmp("report-b")];
    for out in &reports {
        let mut report = vec!["report"];
        report.extend(runs.iter().map(String::as_str));
        let evals: Vec<String> = (0..3).map(|k| s(&evaluations.join(format!("seed-{k}"))).to_string()).collect();
        report.extend(evals.iter().map(String::as_str));
        report.extend(["--out", s(out)]);
        ok(&report);
    }
    assert_eq!(tree(&reports[0]), tree(&reports[1]), "a report is a pure function of its runs");
    let html = std::fs::read_to_string(reports[0].join("index.html")).unwrap();
    assert!(html.contains("<h2>Over training seeds</h2>"), "{html}");
    assert!(html.contains(&format!("<td>3 × 100</td><td>{iqm_interval}</td>")), "the table's interval: {iqm_interval}");
    for file in ["seeds-success.svg", "profile-success.svg"] {
        assert!(html.contains(&format!("src=\"{file}\"")) && reports[0].join(file).is_file(), "{file}");
    }
    let curve = std::fs::read_to_string(reports[0].join("learning-success.svg")).unwrap();
    assert!(curve.contains(&format!("{sweep} (IQM of 3 seeds, 95 % band)")), "one band for the sweep");
    for d in reports.iter().chain([&evaluations]) {
        let _ = std::fs::remove_dir_all(d);
    }
    for d in [&one, &shards] {
        let _ = std::fs::remove_dir_all(d);
    }
}

#[test]
fn two_shipped_goldens_compare_episode_by_episode() {
    let (a, b) = ("goldens/table2-navigation-egreedy-paper-s5.json", "goldens/table2-distance-egreedy-paper-s5.json");
    let text = ok(&["compare", a, b]);
    assert!(text.contains("exact McNemar p = "), "{text}");
    assert!(text.contains("A − B success"), "{text}");
    assert!(text.trim_end().lines().last().unwrap().starts_with("A succeeds more often"), "{text}");
    assert_eq!(ok(&["compare", a, b]), text, "the same bytes twice");
    let doc: serde_json::Value = serde_json::from_str(&ok(&["compare", a, b, "--json"])).unwrap();
    let c = &doc["comparison"];
    let [only_a, only_b] = [c["discordant"][0].as_u64().unwrap(), c["discordant"][1].as_u64().unwrap()];
    assert_eq!(c["mcnemar_p"].as_f64().unwrap(), vsn::stats::mcnemar_exact(only_a, only_b));
    let (ra, rb) = (c["success"][0].as_f64().unwrap(), c["success"][1].as_f64().unwrap());
    assert!((ra - rb - (only_a as f64 - only_b as f64) / 100.0).abs() < 1e-12, "the pairs account for the rates");
    // A policy against itself: no episode differs, nothing to tell.
    let same = ok(&["compare", a, a]);
    assert!(same.contains("succeed on exactly the same episodes"), "{same}");
    // Another test set, another mode, and a training run are refused in one line.
    common::assert_one_line_error(&vsn(&["compare", a, "goldens/s3-cpu-paper-s3.json"]), &["the same test episodes"]);
    common::assert_one_line_error(
        &vsn(&["compare", a, b, "--mode", "greedy"]),
        &["no row for --mode greedy", "egreedy:0.2"],
    );
    common::assert_one_line_error(&vsn(&["compare", "goldens/s3-cpu", b]), &["is a training run", "evaluate it first"]);
}

#[test]
fn groups_of_seeds_compare_across_seeds() {
    let config = short_config();
    let sweep = tmp("compare-sweep");
    ok(&["train", "--config", s(&config), "--seeds", "0..4", "--out", s(&sweep)]);
    // Two groups: each seed's checkpoint under argmax and under the random agent's actions.
    let (greedy, random) = (tmp("compare-argmax"), tmp("compare-random"));
    for (dir, mode) in [(&greedy, "argmax"), (&random, "random")] {
        std::fs::create_dir_all(dir).unwrap();
        for k in 0..4 {
            let run = sweep.join(format!("seed-{k}"));
            let row = ok(&[
                "eval",
                "--checkpoint",
                s(&run),
                "--testset",
                "vsn-s2",
                "--mode",
                mode,
                "--json",
                "--per-episode",
            ]);
            std::fs::write(dir.join(format!("seed-{k}.json")), row).unwrap();
        }
    }
    let doc: serde_json::Value = serde_json::from_str(&ok(&["compare", s(&greedy), s(&random), "--json"])).unwrap();
    let c = &doc["comparison"];
    assert_eq!(c["runs"], serde_json::json!([4, 4]));
    let p = &c["probability_of_improvement"];
    assert!(
        p["low"].as_f64().unwrap() <= p["value"].as_f64().unwrap()
            && p["value"].as_f64().unwrap() <= p["high"].as_f64().unwrap()
    );
    assert!(doc["verdict"].as_str().unwrap().contains("over 4 × 4 runs"), "{doc}");
    for d in [&sweep, &greedy, &random] {
        let _ = std::fs::remove_dir_all(d);
    }
}

/// The cells kept over five training seeds in goldens/seeds: name, test set, the eval flags
/// its evaluations are under (a maze cell's reward).
const SEED_CELLS: [(&str, &str, &[&str]); 7] = [
    ("table1-s3", "paper-s3", &["--reward", "distance"]),
    ("table2-distance-egreedy", "paper-s5", &["--reward", "distance"]),
    ("table2-navigation-egreedy", "paper-s5", &["--reward", "navigation"]),
    ("table2-geodesic-egreedy", "paper-s5", &["--reward", "geodesic"]),
    ("table2-distance-none", "paper-s5", &["--reward", "distance"]),
    ("table2-navigation-none", "paper-s5", &["--reward", "navigation"]),
    ("table3-house-one", "house-one", &[]),
];

/// A golden evaluation file's row for `mode`.
fn golden_row(cell: &str, k: usize, testset: &str, mode: &str) -> serde_json::Value {
    let path = Path::new(ROOT).join(format!("goldens/seeds/{cell}/seed-{k}-{testset}.json"));
    let doc: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
    doc[mode].clone()
}

#[test]
fn every_seed_cell_reproduces_a_seed_and_its_row_over_seeds() {
    // goldens/seeds/over-seeds.json holds each cell's row over its five seeds as `vsn table
    // --json` printed it; it must be what the seeds' golden evaluations give, and one seed of
    // each cell must evaluate to its golden again.
    let text = std::fs::read_to_string(Path::new(ROOT).join("goldens/seeds/over-seeds.json")).unwrap();
    let rows: serde_json::Value = serde_json::from_str(&text).unwrap();
    for (cell, testset, flags) in SEED_CELLS {
        let row = &rows[cell];
        assert_eq!(row["seeds"], serde_json::json!([0, 1, 2, 3, 4]), "{cell}");
        let tree = vsn::stats::OverSeeds::tree(0);
        // The SPL the stop rule reports: `spl` in a maze, the oracle stop's `spl_oracle` in a house.
        let spl = golden_row(cell, 0, testset, "egreedy:0.2")["spl_shown"].as_str().unwrap().to_string();
        for (key, measure) in [("success", "success"), ("spl", spl.as_str()), ("spe", "spe")] {
            let per_seed: Vec<f64> = (0..5)
                .map(|k| golden_row(cell, k, testset, "egreedy:0.2")[measure]["mean"].as_f64().unwrap())
                .collect();
            let over = vsn::stats::OverSeeds::of(per_seed, vsn::stats::DEFAULT_RESAMPLES, &tree.child(measure));
            assert_eq!(serde_json::to_value(&over).unwrap(), row[key], "{cell} {key}");
        }
        let run = Path::new(ROOT).join(format!("goldens/seeds/{cell}/seed-1"));
        let eval = ["eval", "--checkpoint", s(&run), "--testset", testset, "--mode", "egreedy:0.2"];
        let got: serde_json::Value =
            serde_json::from_str(&ok(&[&eval[..], flags, &["--json", "--per-episode"]].concat())).unwrap();
        let golden = golden_row(cell, 1, testset, "egreedy:0.2");
        for key in ["success", "spe", spl.as_str(), "per_episode", "fingerprint"] {
            assert_eq!(got[key], golden[key], "{cell} seed 1: {key}");
        }
    }
}
