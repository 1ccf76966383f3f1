//! Sharded runs: shards recorded by several local processes, each taking its index from the
//! scheduler's variable as on a cluster (`deploy/run-shard.sh`: Slurm's SLURM_ARRAY_TASK_ID,
//! Kubernetes' JOB_COMPLETION_INDEX), merge into the run one process records: the same content
//! hash, byte-identical tables, the same golden; mismatched, duplicate or missing shards are
//! refused.

mod common;

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

const BIN: &str = env!("CARGO_BIN_EXE_vsn");
const FLAGS: [&str; 8] = ["--testset", "paper-s3", "--seed", "4", "--episodes", "10", "--observe", "24x18"];

fn vsn(args: &[&str]) -> Output {
    Command::new(BIN).args(args).output().unwrap()
}

fn tmp(name: &str) -> PathBuf {
    let dir = common::scratch().join(format!("vsn-shards-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    dir
}

fn content_hash(dir: &Path) -> String {
    let text = std::fs::read_to_string(dir.join("manifest.json")).unwrap();
    let doc: serde_json::Value = serde_json::from_str(&text).unwrap();
    doc["content_hash"].as_str().unwrap().to_string()
}

#[test]
fn four_shards_from_four_processes_merge_into_the_one_machine_run() {
    let full = tmp("full");
    let mut args = vec!["record", "--out", full.to_str().unwrap(), "--images"];
    args.extend(FLAGS);
    assert!(vsn(&args).status.success());

    let prefix = tmp("shard");
    let script = concat!(env!("CARGO_MANIFEST_DIR"), "/deploy/run-shard.sh");
    let children: Vec<_> = (0..4)
        .map(|k| {
            let mut c = Command::new("bash");
            c.arg(script).arg(prefix.to_str().unwrap()).arg("--images").args(FLAGS).env("VSN", BIN);
            // Two shards as Slurm array tasks, two as Kubernetes Indexed Job pods.
            if k < 2 {
                c.env("SLURM_ARRAY_TASK_ID", k.to_string()).env("SLURM_ARRAY_TASK_COUNT", "4");
            } else {
                c.env("JOB_COMPLETION_INDEX", k.to_string()).env("VSN_SHARDS", "4");
            }
            c.env_remove("VSN_SHARD_INDEX").spawn().unwrap()
        })
        .collect();
    for mut child in children {
        assert!(child.wait().unwrap().success());
    }
    let shard = |k: usize| PathBuf::from(format!("{}-{k}", prefix.display()));
    for k in 0..4 {
        assert_eq!(vsn(&["verify", shard(k).to_str().unwrap()]).status.code(), Some(0), "shard {k} verifies");
    }
    let merged = tmp("merged");
    let order = [2, 0, 3, 1].map(|k| shard(k).display().to_string());
    let mut args: Vec<&str> = vec!["merge", "--out", merged.to_str().unwrap()];
    args.extend(order.iter().map(String::as_str));
    let o = vsn(&args);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));

    assert_eq!(content_hash(&merged), content_hash(&full));
    for k in 0..10 {
        for table in ["steps", "episodes"] {
            let name = format!("{table}/episode-{k:06}.parquet");
            assert_eq!(std::fs::read(full.join(&name)).unwrap(), std::fs::read(merged.join(&name)).unwrap(), "{name}");
        }
    }
    assert_eq!(vsn(&["verify", merged.to_str().unwrap()]).status.code(), Some(0));
    assert_eq!(vsn(&["replay", merged.to_str().unwrap(), "--diff", full.to_str().unwrap()]).status.code(), Some(0));
    let golden = |dir: &Path| {
        let run = vsn::record::Run::<vsn::task::Maze>::open(dir).unwrap();
        serde_json::to_value(vsn::record::golden_of(&run).unwrap()).unwrap()
    };
    assert_eq!(golden(&merged), golden(&full));

    // Refused: a gap, a duplicate, a shard of another configuration, a run that is no shard.
    let (s0, s1, s3) = (shard(0).display().to_string(), shard(1).display().to_string(), shard(3).display().to_string());
    let out = tmp("refused");
    let o = out.to_str().unwrap();
    common::assert_one_line_error(&vsn(&["merge", &s0, &s1, &s3, "--out", o]), &["shard 2/4 is missing"]);
    common::assert_one_line_error(&vsn(&["merge", &s0, &s1, &s1, &s3, "--out", o]), &["shard 1/4 is given twice"]);
    let other = tmp("other-seed");
    let mut flags = FLAGS;
    flags[3] = "5"; // --seed 5
    let mut args = vec!["record", "--shard", "2/4", "--images", "--out", other.to_str().unwrap()];
    args.extend(flags);
    assert!(vsn(&args).status.success());
    common::assert_one_line_error(
        &vsn(&["merge", &s0, &s1, other.to_str().unwrap(), &s3, "--out", o]),
        &["another configuration"],
    );
    common::assert_one_line_error(&vsn(&["merge", full.to_str().unwrap(), "--out", o]), &["not a shard run"]);
    assert!(!out.exists(), "a refused merge writes nothing");
    common::assert_one_line_error(&vsn(&["record", "--shard", "4/4", "--out", o]), &["--shard", "K/N"]);
}
