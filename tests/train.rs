//! `vsn train`: a short PPO run on 2x2 mazes learns (success rises from near the random
//! policy's to most episodes); the same config and seed give byte-identical checkpoints and
//! updates tables on 1 and 2 threads; a run stopped and resumed equals one that ran through;
//! bad configurations are one-line errors.
#![cfg(feature = "train")]

mod common;

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use vsn::train::read_updates;

fn vsn(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_vsn")).args(args).output().unwrap()
}

fn tmp(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("vsn-train-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    dir
}

const CONFIG: &str = r#"
seed = 3
selection = "egreedy-sample"
features = "pool:8x6"
n_stack = 4
hidden = 64
envs = 8
steps_per_update = 1000
updates = UPDATES
checkpoint_every = 2

[task]
size = 2
max_steps = 96

[epsilon]
start = 1.0
decay = 0.6
floor = 0.05

[ppo]
epochs = 4
minibatch = 256
actor_lr = 3e-4
critic_lr = 1e-3
entropy = 0.01
"#;

fn config(dir: &Path, updates: usize) -> PathBuf {
    std::fs::create_dir_all(dir).unwrap();
    let path = dir.join("config.toml");
    std::fs::write(&path, CONFIG.replace("UPDATES", &updates.to_string())).unwrap();
    path
}

fn train(cfg: &Path, out: &Path, extra: &[&str]) {
    let o = vsn(&[&["train", "--config", cfg.to_str().unwrap(), "--out", out.to_str().unwrap()], extra].concat());
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
}

#[test]
fn a_short_run_learns_the_2x2_task() {
    let dir = tmp("learn");
    let cfg = config(&dir, 8);
    train(&cfg, &dir.join("run"), &[]);
    let rows = read_updates(&dir.join("run/updates.parquet")).unwrap();
    assert_eq!(rows.len(), 8);
    // Update 0 acts uniformly at random (ε = 1); the last two act mostly on the policy.
    let first = &rows[0];
    let late = |f: fn(&vsn::train::UpdateRow) -> f64| (f(&rows[6]) + f(&rows[7])) / 2.0;
    assert_eq!((first.epsilon, first.exploratory), (1.0, 1.0));
    assert!(first.success < 0.45, "starts at the random agent's rate: {}", first.success);
    assert!(late(|r| r.success) >= first.success + 0.3, "learns to succeed: {rows:?}");
    assert!(late(|r| r.steps_per_episode) < 0.75 * first.steps_per_episode, "and to be quicker: {rows:?}");
    assert!(rows.windows(2).all(|w| w[1].epsilon <= w[0].epsilon) && rows[1].epsilon == 0.6, "ε decays per update");
    for u in [2, 4, 6, 8] {
        assert!(dir.join(format!("run/checkpoints/update-{u:06}.safetensors")).is_file());
    }
    // On the vsn-s2 test mazes the trained policy beats the random agent, and its evaluation
    // is the same on 1 and 2 threads.
    let eval = |args: &[&str]| -> serde_json::Value {
        let o = vsn(&[&["eval", "--testset", "vsn-s2", "--max-steps", "96", "--json", "--per-episode"], args].concat());
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        serde_json::from_slice(&o.stdout).unwrap()
    };
    let run = dir.join("run");
    let trained = eval(&["--checkpoint", run.to_str().unwrap(), "--mode", "egreedy:0.2", "--threads", "2"]);
    let random = eval(&["--agent", "random"]);
    let success = |v: &serde_json::Value| v["success"]["mean"].as_f64().unwrap();
    assert!(success(&trained) >= success(&random) + 0.2, "{} vs random {}", success(&trained), success(&random));
    let again = eval(&["--checkpoint", run.to_str().unwrap(), "--mode", "egreedy:0.2", "--threads", "1"]);
    assert_eq!(trained, again);
    let ckpt = run.join("checkpoints/update-000004.safetensors");
    let earlier = eval(&["--checkpoint", ckpt.to_str().unwrap(), "--mode", "argmax"]);
    assert!(earlier["agent"].as_str().unwrap().contains("update-000004"));
}

#[test]
fn training_is_the_same_on_one_and_two_threads_and_when_resumed() {
    let dir = tmp("same");
    let cfg = config(&dir, 4);
    let (one, two, cut) = (dir.join("one"), dir.join("two"), dir.join("cut"));
    train(&cfg, &one, &["--threads", "1"]);
    train(&cfg, &two, &["--threads", "2"]);
    train(&cfg, &cut, &["--threads", "2", "--stop-after", "2"]);
    assert_eq!(read_updates(&cut.join("updates.parquet")).unwrap().len(), 2);
    let o = vsn(&["train", "--resume", cut.to_str().unwrap(), "--threads", "1"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    for name in [
        "updates.parquet",
        "checkpoints/update-000002.safetensors",
        "checkpoints/update-000004.safetensors",
        "checkpoints/update-000004.json",
    ] {
        let bytes = std::fs::read(one.join(name)).unwrap();
        assert_eq!(bytes, std::fs::read(two.join(name)).unwrap(), "{name}: 1 vs 2 threads");
        assert_eq!(bytes, std::fs::read(cut.join(name)).unwrap(), "{name}: resumed vs straight");
    }
}

#[test]
fn bad_training_configurations_are_one_line_errors() {
    let dir = tmp("bad");
    std::fs::create_dir_all(&dir).unwrap();
    let out = dir.join("run");
    for (text, needles) in [
        ("seed = 1\nupdates = 1\ncolour = 3\n[task]\nsize = 2\n", &["colour"][..]),
        ("seed = 1\nupdates = 1\nselection = \"greedy\"\n[task]\nsize = 2\n", &["greedy", "accepted"][..]),
        ("seed = 1\nupdates = 1\n[task]\nsize = 40\n", &["task.size", "accepted"][..]),
        ("seed = 1\nupdates = 1\nfeatures = \"clip\"\n[task]\nsize = 2\n", &["features", "pool:COLSxROWS"][..]),
        ("seed = \n", &["config.toml"][..]),
    ] {
        let cfg = dir.join("config.toml");
        std::fs::write(&cfg, text).unwrap();
        let o = vsn(&["train", "--config", cfg.to_str().unwrap(), "--out", out.to_str().unwrap()]);
        common::assert_one_line_error(&o, needles);
        assert!(!out.exists(), "a refused configuration writes nothing");
    }
    common::assert_one_line_error(&vsn(&["train", "--resume", dir.join("none").to_str().unwrap()]), &["train.json"]);
}

#[test]
fn every_shipped_config_parses() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("configs");
    let mut names: Vec<_> = std::fs::read_dir(&dir).unwrap().map(|e| e.unwrap().path()).collect();
    names.sort();
    assert!(names.len() >= 6);
    for path in names {
        let text = std::fs::read_to_string(&path).unwrap();
        let config = vsn::train::TrainConfig::from_toml(&text, &path.display().to_string())
            .unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        assert!(config.updates > 0);
    }
}

#[test]
fn the_golden_s3_policy_reproduces_its_table_rows() {
    // goldens/s3-cpu: configs/s3-cpu.toml after 40 updates (tools/update_training_golden.sh).
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let golden: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(root.join("goldens/s3-cpu-paper-s3.json")).unwrap()).unwrap();
    let run = root.join("goldens/s3-cpu");
    for mode in ["egreedy:0.2", "argmax", "sample"] {
        let o = vsn(&[
            "eval",
            "--checkpoint",
            run.to_str().unwrap(),
            "--testset",
            "paper-s3",
            "--mode",
            mode,
            "--json",
            "--per-episode",
        ]);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let got: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
        for key in ["success", "spe", "reward", "spl", "dtg", "per_episode", "fingerprint"] {
            assert_eq!(got[key], golden[mode][key], "{mode}: {key}");
        }
    }
    assert!(golden["egreedy:0.2"]["success"]["mean"].as_f64().unwrap() >= 0.75, "the paper's 0.75 on paper-s3");
}
