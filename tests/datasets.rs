//! Datasets beyond the test sets: `vsn record --mazes vsn-sN --episodes N` draws each maze
//! from the run's own seed tree and stores the run in parts of several episodes (tables and a
//! complete MCAP file per part). A part-stored run verifies, replays, resumes after a kill to
//! the same hash, opens in DuckDB, and 4 shards merge into the one-process run.

mod common;

use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};

use vsn::record::{Manifest, read_episodes};
use vsn::task::RunSettings;
use vsn::world::{MazeSource, TestSet};

const BIN: &str = env!("CARGO_BIN_EXE_vsn");
/// 40 episodes of 5x5 mazes, 8 to a file (5 parts), short episodes to keep the test quick.
const FLAGS: [&str; 11] = [
    "--mazes",
    "vsn-s5",
    "--seed",
    "11",
    "--episodes",
    "40",
    "--episodes-per-file",
    "8",
    "--max-steps",
    "40",
    "--no-observe",
];

fn vsn(args: &[&str]) -> Output {
    Command::new(BIN).args(args).output().unwrap()
}

fn tmp(name: &str) -> PathBuf {
    let dir = common::scratch().join(format!("vsn-datasets-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    dir
}

fn record(out: &Path, extra: &[&str]) -> Output {
    vsn(&[&["record", "--out", out.to_str().unwrap()], &FLAGS[..], extra].concat())
}

fn manifest(dir: &Path) -> Manifest<vsn::record::RunConfig> {
    Manifest::<vsn::record::RunConfig>::load(&dir.join("manifest.json")).unwrap()
}

#[test]
fn a_maze_stream_records_in_parts_that_verify_replay_and_open_in_duckdb() {
    let run = tmp("run");
    let o = record(&run, &[]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let m = manifest(&run);
    assert_eq!((m.config.maze_stream, m.config.episodes_per_file), (true, 8));
    let mut names: Vec<&str> = m.files.keys().map(String::as_str).collect();
    names.sort();
    let expected: Vec<String> = (0..5)
        .flat_map(|p| {
            [
                format!("episodes/part-{p:06}.parquet"),
                format!("log/part-{p:06}.mcap"),
                format!("steps/part-{p:06}.parquet"),
            ]
        })
        .collect();
    let mut expected: Vec<&str> = expected.iter().map(String::as_str).collect();
    expected.sort();
    assert_eq!(names, expected, "bounded files: 5 parts of 8 episodes");
    // Maze k is the first maze below SeedTree(11)/mazes/s5/k, regenerable alone; the manifest
    // lists those seeds after the agent's; the stream's mazes are not the vsn-s5 test set's.
    let source = MazeSource::Stream { size: 5, seed: 11 };
    let rows = read_episodes(&run.join("episodes/part-000002.parquet")).unwrap();
    assert_eq!(rows.iter().map(|r| r.episode_index).collect::<Vec<_>>(), (16..24).collect::<Vec<i64>>());
    assert_eq!(rows[3].layout_hash, TestSet::maze_hash(&source.stream(19).next_maze()));
    assert_eq!(m.derived_seeds.len(), 80);
    assert_eq!(m.derived_seeds[40 + 19].path, "/mazes/s5/19");
    assert_eq!(m.testset_fingerprint, source.fingerprint(40));
    let test_set = TestSet::generate(vsn::world::TestSetName::parse("vsn-s5").unwrap());
    assert_ne!(rows[3].layout_hash, TestSet::maze_hash(&test_set.mazes[19]));

    let o = vsn(&["verify", run.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(0), "{}", String::from_utf8_lossy(&o.stdout));
    let o = vsn(&["replay", run.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(0), "{}", String::from_utf8_lossy(&o.stdout));
    // The same flags give the same run, file by file.
    let again = tmp("again");
    assert!(record(&again, &["--threads", "1"]).status.success());
    for name in m.files.keys().filter(|n| n.ends_with(".parquet")) {
        assert_eq!(std::fs::read(run.join(name)).unwrap(), std::fs::read(again.join(name)).unwrap(), "{name}");
    }
    assert_eq!(manifest(&again).content_hash, m.content_hash);

    // DuckDB reads the parts as one table.
    let py = common::python_with(&["duckdb"], &["duckdb==2.0.1", "pyarrow==26.0.1"]);
    let query = format!(
        "import duckdb; print(duckdb.sql(\"select count(distinct episode_index), count(*) from read_parquet('{}/steps/*.parquet')\").fetchall())",
        run.display()
    );
    let o = Command::new(py).args(["-c", &query]).output().unwrap();
    let steps: i64 = (0..5)
        .map(|p| vsn::record::read_steps(&run.join(format!("steps/part-{p:06}.parquet"))).unwrap().len() as i64)
        .sum();
    assert_eq!(
        String::from_utf8_lossy(&o.stdout).trim(),
        format!("[(40, {steps})]"),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );

    // Damage is found and named; bad requests are one-line errors.
    let part = run.join("steps/part-000003.parquet");
    let bytes = std::fs::read(&part).unwrap();
    std::fs::write(&part, &bytes[..bytes.len() - 10]).unwrap();
    let o = vsn(&["verify", run.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&o.stdout).contains("steps/part-000003.parquet"));
    std::fs::remove_file(run.join("log/part-000001.mcap")).unwrap();
    let o = vsn(&["verify", run.to_str().unwrap()]);
    assert!(String::from_utf8_lossy(&o.stdout).contains("log/part-000001.mcap"));
    let bad = tmp("bad");
    let b = bad.to_str().unwrap();
    common::assert_one_line_error(
        &vsn(&["record", "--mazes", "paper-s5", "--episodes", "200", "--out", b]),
        &["paper-s5", "vsn-sSIZE"],
    );
    common::assert_one_line_error(
        &vsn(&["record", "--testset", "paper-s5", "--episodes", "200", "--out", b]),
        &["--episodes", "--mazes"],
    );
    common::assert_one_line_error(
        &vsn(&["record", "--mazes", "vsn-s5", "--episodes-per-file", "0", "--out", b]),
        &["--episodes-per-file"],
    );
    assert!(!bad.exists());
}

#[test]
fn a_killed_part_recording_resumes_to_the_same_hash() {
    let whole = tmp("whole");
    let flags = ["--max-steps", "300", "--episodes", "48", "--episodes-per-file", "6", "--threads", "1"];
    let run = |out: &Path| {
        let mut args = vec!["record", "--mazes", "vsn-s3", "--seed", "2", "--observe", "24x18", "--out"];
        args.push(out.to_str().unwrap());
        args.extend(flags);
        args.into_iter().map(str::to_string).collect::<Vec<_>>()
    };
    assert!(Command::new(BIN).args(run(&whole)).output().unwrap().status.success());
    let cut = tmp("cut");
    let mut child = Command::new(BIN).args(run(&cut)).stdout(Stdio::null()).stderr(Stdio::null()).spawn().unwrap();
    let committed =
        || Manifest::<vsn::record::RunConfig>::load(&cut.join("manifest.json")).map_or(0, |m| m.completed_episodes);
    let start = std::time::Instant::now();
    while committed() < 12 && start.elapsed() < std::time::Duration::from_secs(120) {
        std::thread::sleep(std::time::Duration::from_millis(5));
    }
    child.kill().unwrap();
    child.wait().unwrap();
    let done = committed();
    assert!(done % 6 == 0 && (12..48).contains(&done), "killed between parts ({done} of 48)");
    assert_eq!(vsn(&["verify", cut.to_str().unwrap()]).status.code(), Some(3), "intact, incomplete");
    let o = vsn(&["record", "--resume", cut.to_str().unwrap()]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(manifest(&cut).content_hash, manifest(&whole).content_hash);
    assert_eq!(vsn(&["verify", cut.to_str().unwrap()]).status.code(), Some(0));
    assert_eq!(vsn(&["replay", cut.to_str().unwrap(), "--diff", whole.to_str().unwrap()]).status.code(), Some(0));
}

#[test]
fn four_shards_of_a_part_stored_stream_merge_into_the_one_process_run() {
    let full = tmp("full");
    assert!(record(&full, &[]).status.success());
    let shards: Vec<PathBuf> = (0..4).map(|k| tmp(&format!("shard-{k}"))).collect();
    let children: Vec<_> = shards
        .iter()
        .enumerate()
        .map(|(k, dir)| {
            let shard = format!("{k}/4");
            Command::new(BIN)
                .args([&["record", "--shard", &shard, "--out", dir.to_str().unwrap()], &FLAGS[..]].concat())
                .stdout(Stdio::null())
                .spawn()
                .unwrap()
        })
        .collect();
    for mut child in children {
        assert!(child.wait().unwrap().success());
    }
    // Shards take whole parts: 5 parts over 4 shards.
    let ranges: Vec<_> = shards.iter().map(|d| manifest(d).config.episode_range()).collect();
    assert_eq!(ranges, [0..8, 8..16, 16..24, 24..40]);
    let merged = tmp("merged");
    let mut args = vec!["merge".to_string(), "--out".to_string(), merged.display().to_string()];
    args.extend([3, 1, 0, 2].map(|k| shards[k].display().to_string()));
    let o = Command::new(BIN).args(&args).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let (m, f) = (manifest(&merged), manifest(&full));
    assert_eq!(m.content_hash, f.content_hash);
    assert_eq!(m.config, f.config);
    for name in f.files.keys().filter(|n| n.ends_with(".parquet")) {
        assert_eq!(std::fs::read(full.join(name)).unwrap(), std::fs::read(merged.join(name)).unwrap(), "{name}");
    }
    assert_eq!(vsn(&["verify", merged.to_str().unwrap()]).status.code(), Some(0));
    assert_eq!(vsn(&["replay", merged.to_str().unwrap(), "--diff", full.to_str().unwrap()]).status.code(), Some(0));
}
