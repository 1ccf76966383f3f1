//! `vsn export rerun` (the `rerun` feature): the `.rrd` read back with Rerun's own decoder has
//! the expected entities, row counts, timelines and ids; a second export decodes to the same
//! content; bad requests and damaged runs get one-line errors.
#![cfg(feature = "rerun")]

mod common;

use std::path::Path;
use std::process::Command;

use vsn::export::read_rrd;
use vsn::record::{Manifest, episode_file, read_steps};

fn vsn(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_vsn")).args(args).output().unwrap()
}

#[test]
fn rerun_export_reads_back_with_every_entity_and_row() {
    let tmp = common::scratch().join(format!("vsn-rerun-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&tmp);
    std::fs::create_dir_all(&tmp).unwrap();
    let run = tmp.join("run");
    common::record_small_run(&run, "4", "30");
    let out = tmp.join("run.rrd");
    let o = vsn(&["export", "rerun", run.to_str().unwrap(), "--out", out.to_str().unwrap()]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let summary = read_rrd(&out).unwrap();
    let manifest = Manifest::<vsn::record::RunConfig>::load(&run.join("manifest.json")).unwrap();
    let hash = manifest.content_hash.clone().unwrap();
    assert_eq!(summary.recording_id, hash);
    assert_eq!(summary.application_id, format!("vsn-{}", &hash[..12]));
    assert_eq!(summary.timelines, ["episode", "frame", "step"], "no wall-clock timeline");
    let steps: usize = (0..3).map(|k| read_steps(&episode_file(&run, "steps", k)).unwrap().len()).sum();
    let mut expected = std::collections::BTreeMap::new();
    for entity in ["world", "run/manifest"] {
        expected.insert(format!("/{entity}"), 1);
    }
    for entity in ["world/maze", "world/trajectory", "map"] {
        expected.insert(format!("/{entity}"), 3);
    }
    for entity in ["episodes/success", "episodes/length", "episodes/spl", "episodes/return", "episodes/dtg"] {
        expected.insert(format!("/{entity}"), 3);
    }
    for entity in ["world/agent", "ego", "metrics/reward", "metrics/return", "metrics/distance", "metrics/action"] {
        expected.insert(format!("/{entity}"), steps);
    }
    assert_eq!(summary.rows, expected);

    // Deterministic content: a second export decodes to the same recording (ids included;
    // Rerun's footer is not byte-stable, so the bytes are not compared).
    let again = tmp.join("again.rrd");
    let o = vsn(&["export", "rerun", run.to_str().unwrap(), "--out", again.to_str().unwrap()]);
    assert!(o.status.success());
    assert_eq!(read_rrd(&again).unwrap(), summary);

    // One episode only.
    let one = tmp.join("one.rrd");
    let o = vsn(&["export", "rerun", run.to_str().unwrap(), "--episode", "1", "--out", one.to_str().unwrap()]);
    assert!(o.status.success());
    let ep1 = read_steps(&episode_file(&run, "steps", 1)).unwrap().len();
    let s = read_rrd(&one).unwrap();
    assert_eq!((s.rows["/ego"], s.rows["/world/maze"], s.rows["/world"]), (ep1, 1, 1));

    // Refused: an existing file, an episode the run lacks, a damaged run; a file that is not
    // an RRD does not read.
    let o = vsn(&["export", "rerun", run.to_str().unwrap(), "--out", out.to_str().unwrap()]);
    common::assert_one_line_error(&o, &["already exists"]);
    let o = vsn(&["export", "rerun", run.to_str().unwrap(), "--episode", "7", "--out", "x.rrd"]);
    common::assert_one_line_error(&o, &["episode 7", "accepted: 0..3"]);
    let bytes = std::fs::read(&out).unwrap();
    std::fs::write(&again, &bytes[..bytes.len() / 2]).unwrap();
    assert!(read_rrd(&again).is_err(), "a truncated .rrd must not read back as complete");
    std::fs::write(&again, b"not rerun").unwrap();
    assert!(read_rrd(&again).is_err());
    std::fs::remove_file(episode_file(&run, "steps", 2)).unwrap();
    let o = vsn(&["export", "rerun", run.to_str().unwrap(), "--out", tmp.join("x.rrd").to_str().unwrap()]);
    common::assert_damaged_run_error(&o, &["damaged", "steps/episode-000002.parquet"]);
    assert!(!Path::new(&tmp.join("x.rrd")).exists(), "nothing is left behind");
    let _ = std::fs::remove_dir_all(&tmp);
}

#[test]
fn a_house_run_exports_with_its_house_view_points_and_views() {
    let tmp = common::scratch().join(format!("vsn-rerun-house-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&tmp);
    std::fs::create_dir_all(&tmp).unwrap();
    let run = tmp.join("run");
    let args = ["eval", "--testset", "house-chair", "--agent", "follower", "--max-steps", "30", "--out"];
    let o = vsn(&[&args[..], &[run.to_str().unwrap()]].concat());
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let manifest = Manifest::<vsn::task::house::HouseRunConfig>::load(&run.join("manifest.json")).unwrap();
    let lengths: Vec<usize> =
        vsn::record::read_committed_rows(&run, &manifest).unwrap().iter().map(|e| e.length as usize + 1).collect();
    let out = tmp.join("house.rrd");
    let export = |out: &Path| {
        vsn(&[
            "export",
            "rerun",
            run.to_str().unwrap(),
            "--episode",
            "3",
            "--episode",
            "7",
            "--out",
            out.to_str().unwrap(),
        ])
    };
    let o = export(&out);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let summary = read_rrd(&out).unwrap();
    assert_eq!(Some(summary.recording_id.clone()), manifest.content_hash);
    assert_eq!(summary.timelines, ["episode", "frame", "step"]);
    let steps = lengths[3] + lengths[7];
    let mut expected = std::collections::BTreeMap::new();
    for entity in ["world", "run/manifest"] {
        expected.insert(format!("/{entity}"), 1);
    }
    for entity in ["world/house", "world/view_points", "world/trajectory", "map"] {
        expected.insert(format!("/{entity}"), 2);
    }
    for measure in [
        "length",
        "return",
        "success",
        "oracle_success",
        "spl",
        "soft_spl",
        "spl_oracle",
        "dtg",
        "path_length",
        "geodesic",
        "collisions",
    ] {
        expected.insert(format!("/episodes/{measure}"), 2);
    }
    for entity in
        ["world/agent", "ego", "metrics/reward", "metrics/return", "metrics/dtg", "metrics/pitch", "metrics/action"]
    {
        expected.insert(format!("/{entity}"), steps);
    }
    assert_eq!(summary.rows, expected);
    let again = tmp.join("again.rrd");
    assert!(export(&again).status.success());
    assert_eq!(read_rrd(&again).unwrap(), summary);
    let o = vsn(&["export", "rerun", run.to_str().unwrap(), "--episode", "100", "--out", "x.rrd"]);
    common::assert_one_line_error(&o, &["episode 100", "accepted: 0..100"]);
    let table = run.join("steps/episode-000000.parquet");
    let mut bytes = std::fs::read(&table).unwrap();
    let at = bytes.len() / 2;
    bytes[at] ^= 0x40;
    std::fs::write(&table, bytes).unwrap();
    let refused = tmp.join("refused.rrd");
    common::assert_damaged_run_error(&export(&refused), &["damaged"]);
    assert!(!refused.exists(), "nothing is left behind");
    let _ = std::fs::remove_dir_all(&tmp);
}
