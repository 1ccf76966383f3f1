//! The analysis recipes of docs/analysis.md, run through DuckDB (the `duckdb` package from
//! PyPI, installed into target/python-venv when python3 lacks it) on the committed run
//! fixtures/runs/random-s3-seed2, checked against the same quantities computed from the tables
//! in Rust. The fixture itself must verify and replay, so it cannot go stale unnoticed.

mod common;

use std::path::{Path, PathBuf};
use std::process::Command;

use serde_json::Value;
use vsn::record::{episode_file, read_episodes, read_steps};

const ROOT: &str = env!("CARGO_MANIFEST_DIR");

fn run_dir() -> PathBuf {
    Path::new(ROOT).join("fixtures/runs/random-s3-seed2")
}

fn close(a: f64, b: f64) -> bool {
    (a - b).abs() <= 1e-9 * a.abs().max(b.abs()).max(1.0)
}

fn mean_std(v: &[f64]) -> (f64, f64) {
    let n = v.len() as f64;
    let mean = v.iter().sum::<f64>() / n;
    let var = v.iter().map(|x| (x - mean) * (x - mean)).sum::<f64>() / (n - 1.0);
    (mean, var.sqrt())
}

#[test]
fn analysis_recipes_give_what_the_tables_hold() {
    let run = run_dir();
    for cmd in ["verify", "replay"] {
        let o = Command::new(env!("CARGO_BIN_EXE_vsn")).arg(cmd).arg(&run).output().unwrap();
        assert_eq!(o.status.code(), Some(0), "the fixture run passes {cmd}: {}", String::from_utf8_lossy(&o.stdout));
    }
    let o = Command::new(common::python_with(&["duckdb"], &["duckdb==2.0.1"]))
        .arg(Path::new(ROOT).join("tools/run_recipes.py"))
        .arg(&run)
        .arg(Path::new(ROOT).join("docs/analysis.md"))
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let got: Value = serde_json::from_slice(&o.stdout).unwrap();
    let names: Vec<&String> = got.as_object().unwrap().keys().collect();
    assert_eq!(names.len(), 5, "every recipe ran: {names:?}");

    let episodes: Vec<_> = (0..6).flat_map(|k| read_episodes(&episode_file(&run, "episodes", k)).unwrap()).collect();
    let steps: Vec<Vec<_>> = (0..6).map(|k| read_steps(&episode_file(&run, "steps", k)).unwrap()).collect();
    let num = |v: &Value| v.as_f64().unwrap();

    for (row, e) in got["success_by_maze"].as_array().unwrap().iter().zip(&episodes) {
        assert_eq!(row[0], e.maze_index);
        assert_eq!(row[1], i64::from(e.success));
        assert_eq!(row[2], e.length);
        assert!(close(num(&row[3]), e.spl));
    }
    let t = &got["paper_table"][0];
    let col = |f: &dyn Fn(&vsn::record::EpisodeRow) -> f64| episodes.iter().map(f).collect::<Vec<f64>>();
    let (sr, sr_std) = mean_std(&col(&|e| f64::from(u8::from(e.success))));
    let (spe, spe_std) = mean_std(&col(&|e| e.length as f64));
    let (ret, ret_std) = mean_std(&col(&|e| e.episode_return));
    let (spl, _) = mean_std(&col(&|e| e.spl));
    let (dtg, _) = mean_std(&col(&|e| e.dtg));
    assert_eq!(t[0], 6);
    for (i, want) in [sr, sr_std, spe, spe_std, ret, ret_std, spl, dtg].into_iter().enumerate() {
        assert!(close(num(&t[i + 1]), want), "paper_table column {}: {} vs {want}", i + 1, t[i + 1]);
    }
    let all: Vec<_> = steps.iter().flatten().collect();
    for row in got["action_histogram"].as_array().unwrap() {
        let n = all.iter().filter(|s| s.action == row[0].as_i64()).count();
        assert_eq!(row[1], n as i64);
    }
    for (row, ep) in got["blocked_moves"].as_array().unwrap().iter().zip(&steps) {
        let blocked = ep.windows(2).filter(|w| w[1].action == Some(2) && w[1].pose[..2] == w[0].pose[..2]).count();
        assert_eq!(row[1], blocked as i64, "episode {}", row[0]);
    }
    for (row, ep) in got["first_within_3m"].as_array().unwrap().iter().zip(&steps) {
        let first = ep.iter().find(|s| s.distance < 3.0).map(|s| s.frame_index);
        assert_eq!(row[1].as_i64(), first, "episode {}", row[0]);
    }
}
