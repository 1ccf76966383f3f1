//! `vsn export lerobot`: a run with images and embeddings as a LeRobot v3.0 dataset, checked
//! with pyarrow (`tools/check_lerobot.py`; pyarrow from PyPI into target/python-venv when
//! python3 lacks it) and against the run's own tables: one frame per step taken, the action
//! taken there, what it led to.

mod common;

use std::path::Path;
use std::process::Command;

use vsn::record::{episode_file, read_steps};

/// `tools/check_lerobot.py`'s verdict on the dataset in `out` (it must pass): its summary.
fn check_with_pyarrow(out: &Path) -> serde_json::Value {
    let py = common::python_with(&["pyarrow"], &["duckdb==2.0.1", "pyarrow==26.0.1"]);
    let o = Command::new(py)
        .arg(Path::new(env!("CARGO_MANIFEST_DIR")).join("tools/check_lerobot.py"))
        .arg(out)
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success(), "{text}{}", String::from_utf8_lossy(&o.stderr));
    serde_json::from_str(text.trim()).unwrap()
}

#[test]
fn lerobot_export_has_the_v3_layout_and_the_run_s_steps() {
    let tmp = common::scratch().join(format!("vsn-lerobot-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&tmp);
    let (run, out) = (tmp.join("run"), tmp.join("dataset"));
    let vsn = |args: &[&str]| Command::new(env!("CARGO_BIN_EXE_vsn")).args(args).output().unwrap();
    common::record_small_run(&run, "0", "25");
    let o = vsn(&["export", "lerobot", run.to_str().unwrap(), out.to_str().unwrap()]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    for f in [
        "meta/info.json",
        "meta/stats.json",
        "meta/tasks.parquet",
        "meta/episodes/chunk-000/file-000.parquet",
        "data/chunk-000/file-000.parquet",
    ] {
        assert!(out.join(f).is_file(), "{f}");
    }
    let summary = check_with_pyarrow(&out);
    let steps: Vec<_> = (0..3).map(|k| read_steps(&episode_file(&run, "steps", k)).unwrap()).collect();
    let frames: usize = steps.iter().map(|s| s.len() - 1).sum();
    assert_eq!(summary["frames"], frames);
    assert_eq!(summary["episodes"], 3);
    let actions: Vec<i64> = steps[0][1..6].iter().map(|s| s.action.unwrap()).collect();
    assert_eq!(summary["actions"], serde_json::json!(actions), "frame t holds the action taken at step t");
    for feature in ["observation.images.ego", "observation.state", "observation.embedding", "action", "next.reward"] {
        assert!(summary["features"].as_array().unwrap().iter().any(|f| f == feature), "{feature}");
    }
    // The same bytes on one thread (the images' statistics are computed in parallel), the
    // folder named by --out as other commands name theirs; given both ways, it is refused.
    let single = tmp.join("dataset-1-thread");
    let o = Command::new(env!("CARGO_BIN_EXE_vsn"))
        .args(["export", "lerobot", run.to_str().unwrap(), "--out", single.to_str().unwrap()])
        .env("RAYON_NUM_THREADS", "1")
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(common::tree(&single), common::tree(&out), "the same dataset on 1 thread");
    let both = tmp.join("both");
    let o = vsn(&["export", "lerobot", run.to_str().unwrap(), both.to_str().unwrap(), "--out", both.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(!both.exists());
    // A second export into the same folder is refused, and so is a damaged run.
    let o = vsn(&["export", "lerobot", run.to_str().unwrap(), out.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2));
    // Never into the run itself (vsn verify would then find files that are not the run's).
    let inside = run.join("lerobot");
    common::assert_one_line_error(
        &vsn(&["export", "lerobot", run.to_str().unwrap(), inside.to_str().unwrap()]),
        &["is inside the run", "outside it"],
    );
    assert!(!inside.exists());
    std::fs::remove_file(episode_file(&run, "steps", 1)).unwrap();
    let o = vsn(&["export", "lerobot", run.to_str().unwrap(), tmp.join("again").to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(1), "a damaged run");
    assert!(String::from_utf8_lossy(&o.stderr).contains("steps/episode-000001.parquet"));
    let _ = std::fs::remove_dir_all(&tmp);
}

#[test]
fn a_house_run_exports_with_its_pose_pitch_tasks_and_images() {
    let tmp = common::scratch().join(format!("vsn-lerobot-house-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&tmp);
    let (run, out) = (tmp.join("run"), tmp.join("dataset"));
    let vsn = |args: &[&str]| Command::new(env!("CARGO_BIN_EXE_vsn")).args(args).output().unwrap();
    // A stream of house-multi: several goal categories, so several tasks.
    let args = ["record", "--mazes", "house-multi", "--episodes", "6", "--max-steps", "15"];
    let o = vsn(&[&args[..], &["--observe", "32x24", "--images", "--out", run.to_str().unwrap()]].concat());
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let o = vsn(&["export", "lerobot", run.to_str().unwrap(), out.to_str().unwrap()]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let summary = check_with_pyarrow(&out);
    let manifest = vsn::record::Manifest::<vsn::task::house::HouseRunConfig>::load(&run.join("manifest.json")).unwrap();
    let episodes: Vec<_> = vsn::record::read_committed(&run, &manifest).map(Result::unwrap).collect();
    let rows: Vec<_> = episodes.iter().map(|(steps, _)| steps).collect();
    assert_eq!(summary["frames"], rows.iter().map(|r| r.len() - 1).sum::<usize>());
    assert_eq!(summary["episodes"], 6);
    let actions: Vec<i64> = rows[0][1..6].iter().map(|r| r.action.unwrap()).collect();
    assert_eq!(summary["actions"], serde_json::json!(actions), "frame t holds the action taken at step t");
    let info: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("meta/info.json")).unwrap()).unwrap();
    assert_eq!(info["robot_type"], "vsn-house-agent");
    assert_eq!(info["features"]["observation.state"]["names"], serde_json::json!(["x", "z", "yaw", "pitch"]));
    assert_eq!(info["features"]["observation.images.ego"]["shape"], serde_json::json!([24, 32, 3]));
    let mut categories: Vec<&str> = episodes.iter().map(|(_, e)| e.category.as_str()).collect();
    categories.sort();
    categories.dedup();
    assert!(categories.len() > 1, "house-multi draws several categories: {categories:?}");
    assert_eq!(info["total_tasks"], categories.len());
    // The same dataset again, byte for byte.
    let again = tmp.join("again");
    assert!(vsn(&["export", "lerobot", run.to_str().unwrap(), again.to_str().unwrap()]).status.success());
    common::assert_same_tree(&out, &again);
    // A damaged house run is refused by name, and nothing is written.
    common::flip_middle_byte(&run.join("steps/part-000000.parquet"));
    let refused = tmp.join("refused");
    common::assert_damaged_run_error(
        &vsn(&["export", "lerobot", run.to_str().unwrap(), refused.to_str().unwrap()]),
        &["damaged", "steps/part-000000.parquet"],
    );
    assert!(!refused.exists());
    let _ = std::fs::remove_dir_all(&tmp);
}
