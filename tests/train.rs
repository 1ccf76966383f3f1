//! `vsn train`: a short PPO run on 2x2 mazes learns (success rises from near the random
//! policy's to most episodes) and `vsn replay` re-executes it exactly; the same config and seed
//! give byte-identical checkpoints, updates tables and step records on 1 and 2 threads; a run
//! stopped and resumed equals one that ran through; every step is recorded with the policy's
//! probabilities, value, ε and exploration; damaged and diverging records are named; bad
//! configurations are one-line errors.
#![cfg(feature = "train")]

mod common;

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use vsn::train::{read_steps, read_updates};

fn vsn(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_vsn")).args(args).output().unwrap()
}

fn tmp(name: &str) -> PathBuf {
    let dir = common::scratch().join(format!("vsn-train-{}-{name}", std::process::id()));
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
    config_with_seed(dir, updates, 3)
}

fn config_with_seed(dir: &Path, updates: usize, seed: u64) -> PathBuf {
    std::fs::create_dir_all(dir).unwrap();
    let path = dir.join(format!("config-{seed}.toml"));
    let text = CONFIG.replace("UPDATES", &updates.to_string()).replace("seed = 3", &format!("seed = {seed}"));
    std::fs::write(&path, text).unwrap();
    path
}

fn train(cfg: &Path, out: &Path, extra: &[&str]) {
    let o = vsn(&[&["train", "--config", cfg.to_str().unwrap(), "--out", out.to_str().unwrap()], extra].concat());
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
}

/// `cfg` trained into `dir/one` on 1 thread, `dir/two` on 2, and `dir/cut` stopped after 2
/// updates on 2 threads and resumed on 1: three runs that must be the same bytes.
fn train_three_ways(cfg: &Path, dir: &Path) -> (PathBuf, PathBuf, PathBuf) {
    let (one, two, cut) = (dir.join("one"), dir.join("two"), dir.join("cut"));
    train(cfg, &one, &["--threads", "1"]);
    train(cfg, &two, &["--threads", "2"]);
    train(cfg, &cut, &["--threads", "2", "--stop-after", "2"]);
    let o = vsn(&["train", "--resume", cut.to_str().unwrap(), "--threads", "1"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    (one, two, cut)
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
    // Recorded as a run (`--out`), the evaluation gives the same table, replays exactly, and
    // stores the policy's view of every step.
    let rec = dir.join("eval-run");
    let recorded =
        eval(&["--checkpoint", run.to_str().unwrap(), "--mode", "egreedy:0.2", "--out", rec.to_str().unwrap()]);
    assert_eq!(recorded, trained);
    let o = vsn(&["replay", rec.to_str().unwrap()]);
    assert!(o.status.success(), "{}{}", String::from_utf8_lossy(&o.stdout), String::from_utf8_lossy(&o.stderr));
    let steps = vsn::record::read_steps(&rec.join("steps/episode-000000.parquet")).unwrap();
    assert!(steps[0].policy.is_none() && steps[1..].iter().all(|s| s.policy.is_some()));
    for p in steps.iter().filter_map(|s| s.policy) {
        assert!((p.probs.iter().sum::<f32>() - 1.0).abs() < 1e-5 && p.epsilon == Some(0.2));
    }
    let mcap = std::fs::read(rec.join("run.mcap")).unwrap();
    let policy_messages =
        mcap::MessageStream::new(&mcap).unwrap().filter(|m| m.as_ref().unwrap().channel.topic == "/vsn/policy").count();
    assert_eq!(policy_messages, recorded_steps(&rec));
    // The Rerun export carries the policy's series.
    #[cfg(feature = "rerun")]
    {
        let rrd = dir.join("eval.rrd");
        let o = vsn(&["export", "rerun", rec.to_str().unwrap(), "--episode", "0", "--out", rrd.to_str().unwrap()]);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let rows = vsn::export::read_rrd(&rrd).unwrap().rows;
        for name in ["/policy/p_turn_left", "/policy/p_move_forward", "/policy/value", "/policy/exploratory"] {
            assert_eq!(rows.get(name), Some(&(steps.len() - 1)), "{name}: {rows:?}");
        }
    }
    // `vsn record` takes a policy too, here on a maze stream.
    let stream = dir.join("stream-run");
    let o = vsn(&[
        "record",
        "--checkpoint",
        run.to_str().unwrap(),
        "--mode",
        "argmax",
        "--mazes",
        "vsn-s2",
        "--episodes",
        "6",
        "--max-steps",
        "96",
        "--out",
        stream.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(vsn(&["replay", stream.to_str().unwrap()]).status.success());
    // A checkpoint replaced after recording is named, not replayed: its weights alone (they no
    // longer match the checkpoint's own record), or weights and record together (their
    // parameters are not the run's).
    let latest = run.join("checkpoints/update-000008.safetensors");
    let record = run.join("checkpoints/update-000008.json");
    let (saved, saved_record) = (std::fs::read(&latest).unwrap(), std::fs::read(&record).unwrap());
    std::fs::copy(run.join("checkpoints/update-000004.safetensors"), &latest).unwrap();
    common::assert_one_line_error(
        &vsn(&["replay", rec.to_str().unwrap()]),
        &["update-000008.safetensors", "replaced or damaged"],
    );
    std::fs::copy(run.join("checkpoints/update-000004.json"), &record).unwrap();
    common::assert_one_line_error(
        &vsn(&["replay", rec.to_str().unwrap()]),
        &["update-000008.safetensors", "parameters hash"],
    );
    std::fs::write(&latest, saved).unwrap();
    std::fs::write(&record, saved_record).unwrap();
    // The whole training re-executes to the same rows, steps and checkpoints.
    let o = vsn(&["replay", run.to_str().unwrap()]);
    assert!(o.status.success(), "{}{}", String::from_utf8_lossy(&o.stdout), String::from_utf8_lossy(&o.stderr));
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(text.contains("updates 0..8") && text.contains("every step of 8 updates"), "{text}");
    assert!(text.contains("checkpoints [2, 4, 6, 8]"), "{text}");
}

#[test]
fn every_training_step_is_recorded_checked_and_replayed_from_a_checkpoint() {
    let dir = tmp("record");
    let cfg = config(&dir, 4);
    let run = dir.join("run");
    train(&cfg, &run, &[]);
    let rows = read_updates(&run.join("updates.parquet")).unwrap();
    let mut before = 0;
    for (u, row) in rows.iter().enumerate() {
        let steps = read_steps(&run.join(format!("steps/update-{u:06}.parquet"))).unwrap();
        let acted: Vec<_> = steps.iter().filter(|s| s.action.is_some()).collect();
        // One row per env step plus each episode's step 0.
        assert_eq!(acted.len() as i64, row.env_steps - before, "update {u}");
        assert_eq!((steps.len() - acted.len()) as i64, row.episodes, "update {u}");
        before = row.env_steps;
        assert!(steps.iter().all(|s| s.update == u as i64));
        for s in &acted {
            let p = s.policy.unwrap();
            assert!((p.probs.iter().sum::<f32>() - 1.0).abs() < 1e-5 && p.probs.iter().all(|&x| x > 0.0), "{p:?}");
            assert!(p.value.is_finite());
            assert_eq!(p.epsilon, Some(row.epsilon));
        }
        assert!(steps.iter().all(|s| s.action.is_some() == s.policy.is_some()));
        let explored = acted.iter().filter(|s| s.policy.is_some_and(|p| p.exploratory)).count();
        assert_eq!(explored as f64 / acted.len() as f64, row.exploratory, "update {u}");
        assert!(steps.iter().filter(|s| s.done).count() as i64 == row.episodes);
        // The episodes table: one row per episode, each with its maze's hash and results.
        let file = std::fs::File::open(run.join(format!("episodes/update-{u:06}.parquet"))).unwrap();
        let batches: Vec<_> = parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder::try_new(file)
            .unwrap()
            .build()
            .unwrap()
            .map(Result::unwrap)
            .collect();
        let episodes: usize = batches.iter().map(|b| b.num_rows()).sum();
        assert_eq!(episodes as i64, row.episodes);
        let success = batches[0].column_by_name("success").unwrap();
        let success = success.as_any().downcast_ref::<arrow_array::BooleanArray>().unwrap();
        assert_eq!(success.true_count() as f64 / episodes as f64, row.success);
        let layout = batches[0].column_by_name("layout_hash").unwrap();
        let layout = layout.as_any().downcast_ref::<arrow_array::StringArray>().unwrap();
        assert!(layout.iter().all(|h| h.is_some_and(|h| h.len() == 64)));
        // The MCAP log holds the same steps and the update's row.
        let bytes = std::fs::read(run.join(format!("log/update-{u:06}.mcap"))).unwrap();
        let mut topics = std::collections::BTreeMap::<String, usize>::new();
        for m in mcap::MessageStream::new(&bytes).unwrap() {
            *topics.entry(m.unwrap().channel.topic.clone()).or_default() += 1;
        }
        assert_eq!(topics.get("/train/step"), Some(&steps.len()));
        assert_eq!(topics.get("/train/update"), Some(&1));
    }
    let ok = vsn(&["verify", run.to_str().unwrap()]);
    assert!(ok.status.success(), "{}", String::from_utf8_lossy(&ok.stdout));
    common::assert_one_line_error(
        &vsn(&["verify", run.to_str().unwrap(), "--no-decode"]),
        &["--no-decode applies to recorded runs", "is a training run"],
    );
    // Replayed from the checkpoint after 2 updates; a start without a checkpoint is refused.
    let o = vsn(&["replay", run.to_str().unwrap(), "--from-update", "2", "--json"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stdout));
    let report: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!((report["report"]["from"].as_u64(), report["report"]["to"].as_u64()), (Some(2), Some(4)));
    assert_eq!(report["report"]["updates_with_steps"], 2);
    common::assert_one_line_error(
        &vsn(&["replay", run.to_str().unwrap(), "--from-update", "1"]),
        &["no checkpoint after 1 updates", "accepted: 0, 2, 4"],
    );
    // Damage is named by verify and stops replay.
    let damaged = dir.join("damaged");
    common::copy_dir(&run, &damaged);
    let target = damaged.join("log/update-000003.mcap");
    let len = std::fs::metadata(&target).unwrap().len();
    std::fs::OpenOptions::new().write(true).open(&target).unwrap().set_len(len / 2).unwrap();
    for args in [&["verify"][..], &["replay"][..]] {
        let o = vsn(&[args, &[damaged.to_str().unwrap()]].concat());
        assert_eq!(o.status.code(), Some(1));
        let text = String::from_utf8_lossy(&o.stdout);
        assert!(
            text.contains("DAMAGED") && text.contains("log/update-000003.mcap") && text.contains("truncated"),
            "{text}"
        );
    }
    // Without its last checkpoint the run is intact but incomplete: replay checks what is there
    // and exits 3, as verify does. An update file missing after the last checkpoint (no sum
    // covers it yet) is damage, named by verify, by replay, and by replay without verify.
    let cut = dir.join("cut");
    common::copy_dir(&run, &cut);
    for ext in ["json", "safetensors"] {
        std::fs::remove_file(cut.join(format!("checkpoints/update-000004.{ext}"))).unwrap();
    }
    for args in [&["verify"][..], &["replay"][..]] {
        let o = vsn(&[args, &[cut.to_str().unwrap()]].concat());
        let text = String::from_utf8_lossy(&o.stdout);
        assert_eq!(o.status.code(), Some(3), "{args:?}: {text}");
        assert!(text.contains("incomplete: 2 of 4 updates") && text.contains("vsn train --resume"), "{text}");
    }
    let o = vsn(&["replay", cut.to_str().unwrap(), "--json"]);
    assert_eq!(o.status.code(), Some(3));
    let report: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!((report["ok"].as_bool(), report["complete"].as_bool()), (Some(true), Some(false)));
    for name in ["steps/update-000003.parquet", "log/update-000002.mcap", "episodes/update-000003.parquet"] {
        let holed = dir.join("holed");
        let _ = std::fs::remove_dir_all(&holed);
        common::copy_dir(&cut, &holed);
        std::fs::remove_file(holed.join(name)).unwrap();
        for args in [&["verify"][..], &["replay"][..]] {
            let o = vsn(&[args, &[holed.to_str().unwrap()]].concat());
            let text = String::from_utf8_lossy(&o.stdout);
            assert_eq!(o.status.code(), Some(1), "{args:?} {name}: {text}");
            assert!(text.contains("DAMAGED") && text.contains(name) && text.contains("missing"), "{text}");
        }
        let o = vsn(&["replay", holed.to_str().unwrap(), "--no-verify"]);
        let text = String::from_utf8_lossy(&o.stdout);
        assert_eq!(o.status.code(), Some(1), "{name}: {text}");
        assert!(text.contains(&format!("{name} is missing from the run")), "{text}");
    }
    // Another seed's records in place of this run's: verify names the sums, and replay without
    // the integrity check names the first step that differs.
    let other = dir.join("other");
    train(&config_with_seed(&dir, 4, 4), &other, &[]);
    let swapped = dir.join("swapped");
    common::copy_dir(&run, &swapped);
    std::fs::copy(other.join("steps/update-000001.parquet"), swapped.join("steps/update-000001.parquet")).unwrap();
    let o = vsn(&["verify", swapped.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(1));
    let o = vsn(&["replay", swapped.to_str().unwrap(), "--no-verify"]);
    assert_eq!(o.status.code(), Some(1));
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(text.starts_with("DIVERGED at update 1, row "), "{text}");
    // The Table II grid: each run's latest checkpoint on the test set under its own task, the
    // numbers `vsn eval --checkpoint` gives; with --out each evaluation is a recorded run.
    let grid = dir.join("grid");
    let o = vsn(&[
        "table",
        run.to_str().unwrap(),
        other.to_str().unwrap(),
        "--testset",
        "vsn-s2",
        "--json",
        "--out",
        grid.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let (rows, over_seeds): (Vec<serde_json::Value>, Vec<serde_json::Value>) = String::from_utf8_lossy(&o.stdout)
        .lines()
        .map(|l| serde_json::from_str::<serde_json::Value>(l).unwrap())
        .partition(|r| r.get("run").is_some());
    assert_eq!(rows.len(), 2);
    // The two runs differ only by their seed: one row over the seeds follows theirs.
    assert_eq!(over_seeds.len(), 1);
    assert_eq!(over_seeds[0]["seeds"].as_array().unwrap().len(), 2, "{}", over_seeds[0]);
    for (row, path) in rows.iter().zip([&run, &other]) {
        let o = vsn(&[
            "eval",
            "--checkpoint",
            path.to_str().unwrap(),
            "--testset",
            "vsn-s2",
            "--max-steps",
            "96",
            "--json",
        ]);
        let eval: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
        for key in ["success", "spe", "reward", "spl", "dtg", "fingerprint"] {
            assert_eq!(row[key], eval[key], "{key}");
        }
        assert_eq!(row["reward_function"], "distance");
        assert_eq!(row["env_steps"], read_updates(&path.join("updates.parquet")).unwrap()[3].env_steps);
        let name = path.file_name().unwrap().to_str().unwrap();
        assert!(vsn(&["verify", grid.join(name).to_str().unwrap()]).status.success());
    }
    let table = std::fs::read_to_string(grid.join("table.md")).unwrap();
    assert!(
        table.starts_with("| run | reward function | exploration | mode | success |") && table.contains("| other |")
    );
    common::assert_one_line_error(
        &vsn(&["table", run.to_str().unwrap(), "--testset", "paper-s3"]),
        &["2x2", "paper-s3"],
    );
    // An updates table that is not the one the checkpoints hashed.
    let rewritten = dir.join("rewritten");
    common::copy_dir(&run, &rewritten);
    std::fs::copy(other.join("updates.parquet"), rewritten.join("updates.parquet")).unwrap();
    let o = vsn(&["verify", rewritten.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&o.stdout).contains("rows before update 2 differ"));
}

/// Steps with an action in a recorded run (all its episodes).
fn recorded_steps(run: &Path) -> usize {
    let manifest = vsn::record::Manifest::<vsn::record::RunConfig>::load(&run.join("manifest.json")).unwrap();
    vsn::record::read_committed_rows(run, &manifest).unwrap().iter().map(|r| r.length as usize).sum()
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
        "episodes/update-000002.parquet",
        "steps/update-000000.parquet",
        "steps/update-000003.parquet",
        "log/update-000001.mcap",
        "log/update-000003.mcap",
    ] {
        let bytes = std::fs::read(one.join(name)).unwrap();
        assert_eq!(bytes, std::fs::read(two.join(name)).unwrap(), "{name}: 1 vs 2 threads");
        assert_eq!(bytes, std::fs::read(cut.join(name)).unwrap(), "{name}: resumed vs straight");
    }
}

#[test]
fn training_on_a_frozen_onnx_encoder_is_exact_on_any_thread_count() {
    // The paper's path (a frozen encoder's embeddings, e.g. an exported CLIP RN50), here with
    // the built-in ONNX encoder; and PPO's ratio on the ε-mixture that acted.
    common::onnx_runtime();
    let dir = tmp("encoder");
    std::fs::create_dir_all(&dir).unwrap();
    let text = CONFIG
        .replace("UPDATES", "2")
        .replace("features = \"pool:8x6\"", "features = \"encoder:builtin:tiny\"")
        .replace("entropy = 0.01", "entropy = 0.01\nratio = \"behaviour\"");
    let cfg = dir.join("config.toml");
    std::fs::write(&cfg, text).unwrap();
    let (one, two) = (dir.join("one"), dir.join("two"));
    train(&cfg, &one, &["--threads", "1"]);
    train(&cfg, &two, &["--threads", "2"]);
    for name in ["checkpoints/update-000002.safetensors", "steps/update-000001.parquet", "updates.parquet"] {
        assert_eq!(std::fs::read(one.join(name)).unwrap(), std::fs::read(two.join(name)).unwrap(), "{name}");
    }
    let manifest: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(one.join("train.json")).unwrap()).unwrap();
    assert_eq!(manifest["features_sha256"].as_str().map(str::len), Some(64));
    let o = vsn(&["replay", one.to_str().unwrap()]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stdout));
    let o = vsn(&["eval", "--checkpoint", one.to_str().unwrap(), "--testset", "vsn-s2", "--max-steps", "96"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let missing = dir.join("missing.toml");
    std::fs::write(&missing, CONFIG.replace("UPDATES", "1").replace("pool:8x6", "encoder:/nonexistent/clip.onnx"))
        .unwrap();
    common::assert_one_line_error(
        &vsn(&["train", "--config", missing.to_str().unwrap(), "--out", dir.join("none").to_str().unwrap()]),
        &["encoder:/nonexistent/clip.onnx", "no such model file"],
    );
}

#[test]
fn bad_training_configurations_are_one_line_errors() {
    let dir = tmp("bad");
    std::fs::create_dir_all(&dir).unwrap();
    let out = dir.join("run");
    let refused = |text: &str, needles: &[&str]| {
        let cfg = dir.join("config.toml");
        std::fs::write(&cfg, text).unwrap();
        let o = vsn(&["train", "--config", cfg.to_str().unwrap(), "--out", out.to_str().unwrap()]);
        common::assert_one_line_error(&o, needles);
        assert!(!out.exists(), "a refused configuration writes nothing");
    };
    for (text, needles) in [
        ("seed = 1\nupdates = 1\ncolour = 3\n[task]\nsize = 2\n", &["colour"][..]),
        ("seed = 1\nupdates = 1\nselection = \"greedy\"\n[task]\nsize = 2\n", &["greedy", "accepted"][..]),
        ("seed = 1\nupdates = 1\n[task]\nsize = 40\n", &["task.size", "accepted"][..]),
        ("seed = 1\nupdates = 1\nfeatures = \"clip\"\n[task]\nsize = 2\n", &["features", "pool:COLSxROWS"][..]),
        ("seed = \n", &["config.toml"][..]),
        (
            "seed = 1\nupdates = 1\nselection = \"egreedy\"\n[task]\nsize = 2\n[ppo]\nratio = \"behaviour\"\n",
            &["ppo.ratio", "egreedy-sample"][..],
        ),
        ("seed = 1\nupdates = 1\n[task]\nsize = 2\n[ppo]\nratio = \"greedy\"\n", &["ratio", "behaviour"][..]),
        (
            "seed = 1\nupdates = 1\n[task]\nsize = 2\n[ppo]\ntarget_kl = -0.5\n",
            &["ppo.target_kl = -0.5", "greater than 0"][..],
        ),
        ("seed = 1\nupdates = 1\n[task]\nsize = 2\n[ppo]\nanneal_lr = 1\n", &["anneal_lr", "bool"][..]),
    ] {
        refused(text, needles);
    }
    // Every numeric field is checked against its range; the error names the field, its line
    // (quoted) and what is accepted.
    let base = "seed = 1\nupdates = 1\n[task]\nsize = 2\n";
    for (section, line, needles) in [
        ("[ppo]", "actor_lr = -1e-4", &["ppo.actor_lr = -0.0001", "greater than 0"][..]),
        ("[ppo]", "critic_lr = 0.0", &["ppo.critic_lr = 0", "greater than 0"][..]),
        ("[ppo]", "clip = 1.5", &["ppo.clip = 1.5", "less than 1"][..]),
        ("[ppo]", "gamma = 0.0", &["ppo.gamma = 0", "at most 1"][..]),
        ("[ppo]", "lambda = 1.2", &["ppo.lambda = 1.2", "0 to 1"][..]),
        ("[ppo]", "entropy = nan", &["ppo.entropy = NaN", "0 to 1"][..]),
        ("[ppo]", "epochs = 0", &["ppo.epochs = 0", "1 to 1000"][..]),
        ("[ppo]", "minibatch = 0", &["ppo.minibatch = 0", "accepted: 1 to"][..]),
        ("[task]", "forward_step = -0.5", &["task.forward_step = -0.5", "greater than 0"][..]),
        ("[task]", "observe = [0, 60]", &["task.observe = [0, 60]", "each 1 to 4096"][..]),
    ] {
        let text = if section == "[task]" { format!("{base}{line}\n") } else { format!("{base}{section}\n{line}\n") };
        let at = format!("config.toml:{} ('{line}')", text.lines().position(|l| l == line).unwrap() + 1);
        refused(&text, &[&[at.as_str()][..], needles].concat());
    }
    for (line, needles) in [
        ("envs = 0", &["envs = 0", "1 to 2048"][..]),
        ("n_stack = 100", &["n_stack = 100"][..]),
        ("epsilon = { start = 2.0, decay = 0.9, floor = 0.1 }", &["epsilon.start = 2", "0 to 1"][..]),
    ] {
        refused(&format!("{line}\n{base}"), &[&["config.toml:1"][..], needles].concat());
    }
    common::assert_one_line_error(&vsn(&["train", "--resume", dir.join("none").to_str().unwrap()]), &["train.json"]);
}

/// A training run on a terminal shows its progress (updates, env steps, ETA); in a pipe it
/// prints its result alone. The terminal is a pseudo-terminal from util-linux's `script`.
#[test]
fn training_shows_progress_on_a_terminal_only() {
    let dir = tmp("progress");
    let cfg = common::tiny_training_config(&dir, 2, 10);
    let command = format!(
        "{} train --config {} --out {}",
        env!("CARGO_BIN_EXE_vsn"),
        cfg.display(),
        dir.join("on-terminal").display()
    );
    let o = Command::new("script").args(["-qefc", &command, "/dev/null"]).env_remove("CI").output().unwrap();
    let shown = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success(), "{shown}");
    assert!(shown.contains("train: update 1 of 2 running") && shown.contains("ETA"), "{shown}");
    assert!(shown.contains("trained 2 of 2 updates"), "{shown}");
    assert!(shown.contains("env steps/s, PPO") && shown.contains("% of the time"), "{shown}");
    // --json rows carry what each update cost (wall clock: shown, never written to the run).
    let o = vsn(&["train", "--config", cfg.to_str().unwrap(), "--out", dir.join("json").to_str().unwrap(), "--json"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let rows: Vec<serde_json::Value> =
        String::from_utf8_lossy(&o.stdout).lines().map(|l| serde_json::from_str(l).unwrap()).collect();
    assert_eq!(rows.len(), 2);
    for row in &rows {
        assert!(row["env_steps_per_s"].as_f64().unwrap() > 0.0, "{row}");
        let share = row["ppo_share"].as_f64().unwrap();
        assert!(share > 0.0 && share < 1.0, "{row}");
        assert!(row["success"].is_number() && row["approx_kl"].is_number(), "{row}");
    }
    let piped = Command::new(env!("CARGO_BIN_EXE_vsn"))
        .args(["train", "--config", cfg.to_str().unwrap(), "--out", dir.join("piped").to_str().unwrap()])
        .env_remove("CI")
        .output()
        .unwrap();
    assert!(piped.status.success());
    assert!(piped.stderr.is_empty(), "{}", String::from_utf8_lossy(&piped.stderr));
    assert!(String::from_utf8_lossy(&piped.stdout).starts_with("trained 2 of 2 updates"));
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
fn the_golden_policies_reproduce_their_table_rows() {
    // goldens/s3-cpu: configs/s3-cpu.toml after 40 updates; goldens/s5-cpu-geodesic:
    // configs/s5-cpu-geodesic.toml after 120 (tools/update_training_golden.sh). S5 checks the
    // paper's evaluator only, to keep the suite short; goldens/table2-navigation-egreedy is Table
    // II's navigation-reward, ε-greedy cell (configs/s5-cpu-navigation.toml after 120 updates).
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    /// A golden: its name, test set, eval flags, the modes checked, the paper's success.
    type Case<'a> = (&'a str, &'a str, &'a [&'a str], &'a [&'a str], f64);
    let cases: [Case; 3] = [
        ("s3-cpu", "paper-s3", &[], &["egreedy:0.2", "argmax", "sample"], 0.75),
        ("s5-cpu-geodesic", "paper-s5", &["--reward", "geodesic"], &["egreedy:0.2"], 0.18),
        ("table2-navigation-egreedy", "paper-s5", &["--reward", "navigation"], &["egreedy:0.2"], 0.09),
    ];
    for (name, testset, flags, modes, paper) in cases {
        let golden: serde_json::Value = serde_json::from_str(
            &std::fs::read_to_string(root.join(format!("goldens/{name}-{testset}.json"))).unwrap(),
        )
        .unwrap();
        let run = root.join("goldens").join(name);
        for mode in modes {
            let args = [&["eval", "--checkpoint", run.to_str().unwrap(), "--testset", testset, "--mode", mode], flags]
                .concat();
            let o = vsn(&[&args[..], &["--json", "--per-episode"]].concat());
            assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
            let got: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
            for key in ["success", "spe", "reward", "spl", "dtg", "per_episode", "fingerprint"] {
                assert_eq!(got[key], golden[mode][key], "{name} {mode}: {key}");
            }
        }
        let success = golden["egreedy:0.2"]["success"]["mean"].as_f64().unwrap();
        assert!(success >= paper, "{name}: {success} under the paper's {paper} on {testset}");
    }
}

/// A small house run: every episode in a fresh generated house, goals of several categories.
const HOUSE_CONFIG: &str = r#"
seed = 5
features = "pool:4x4"
n_stack = 2
hidden = 16
selection = "egreedy-sample"
envs = 3
steps_per_update = 120
updates = 4
checkpoint_every = 2

[house]
goals = "multi"
max_steps = 60
observe = [24, 24]

[ppo]
epochs = 2
minibatch = 64
"#;

#[test]
fn a_house_run_is_exact_on_any_thread_count_replays_and_evaluates() {
    let dir = tmp("house");
    std::fs::create_dir_all(&dir).unwrap();
    let cfg = dir.join("house.toml");
    std::fs::write(&cfg, HOUSE_CONFIG).unwrap();
    let (one, two, cut) = train_three_ways(&cfg, &dir);
    // candle's own thread count (RAYON_NUM_THREADS, which vsn sets when it is unset) changes
    // nothing either.
    let three = dir.join("three");
    let o = Command::new(env!("CARGO_BIN_EXE_vsn"))
        .env("RAYON_NUM_THREADS", "3")
        .args(["train", "--config", cfg.to_str().unwrap(), "--out", three.to_str().unwrap()])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    for name in ["checkpoints/update-000004.safetensors", "steps/update-000003.parquet"] {
        assert_eq!(std::fs::read(one.join(name)).unwrap(), std::fs::read(three.join(name)).unwrap(), "{name}");
    }
    for name in [
        "updates.parquet",
        "checkpoints/update-000004.safetensors",
        "checkpoints/update-000004.json",
        "steps/update-000001.parquet",
        "steps/update-000003.parquet",
        "log/update-000003.mcap",
        "episodes/update-000002.parquet",
    ] {
        let bytes = std::fs::read(one.join(name)).unwrap();
        assert_eq!(bytes, std::fs::read(two.join(name)).unwrap(), "{name}: 1 vs 2 threads");
        assert_eq!(bytes, std::fs::read(cut.join(name)).unwrap(), "{name}: resumed vs straight");
    }
    // The steps carry the 5 actions' probabilities and the camera's pitch; every episode is
    // in a house of its own.
    let steps = read_steps(&one.join("steps/update-000000.parquet")).unwrap();
    let acted: Vec<_> = steps.iter().filter(|s| s.action.is_some()).collect();
    assert!(acted.iter().all(|s| s.policy.unwrap().probs.len() == 5 && s.action.unwrap() < 5));
    assert!(steps.iter().all(|s| s.pitch.is_some_and(|p| p.abs() <= 60f64.to_radians() + 1e-12)));
    assert!(acted.iter().any(|s| s.action == Some(3)), "look up is played");
    let o = vsn(&["verify", one.to_str().unwrap()]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let o = vsn(&["replay", one.to_str().unwrap()]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(String::from_utf8_lossy(&o.stdout).contains("matches"));
    // The policy on the house test set, recorded and replayed; thread count does not matter.
    let run = one.to_str().unwrap();
    let eval = |threads: &str, out: &Path| {
        let o = vsn(&[
            "eval",
            "--checkpoint",
            run,
            "--testset",
            "house-multi",
            "--max-steps",
            "40",
            "--mode",
            "sample",
            "--threads",
            threads,
            "--json",
            "--per-episode",
            "--out",
            out.to_str().unwrap(),
        ]);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        serde_json::from_slice::<serde_json::Value>(&o.stdout).unwrap()
    };
    let (e1, e2) = (eval("1", &dir.join("eval-1")), eval("2", &dir.join("eval-2")));
    assert_eq!(e1["per_episode"], e2["per_episode"]);
    assert!(e1["agent"].as_str().unwrap().starts_with("policy "));
    let o = vsn(&["replay", dir.join("eval-1").to_str().unwrap()]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    // A house policy is refused where it cannot act, and a maze policy indoors.
    let maze = Path::new(env!("CARGO_MANIFEST_DIR")).join("goldens/s3-cpu");
    for (args, needles) in [
        (
            vec!["eval", "--checkpoint", run, "--testset", "vsn-s2"],
            &["trained on houses", "vsn eval --testset house-chair"][..],
        ),
        (vec!["table", run, maze.to_str().unwrap()], &["is a maze run", "a house run", "runs of one task"][..]),
        (
            vec!["eval", "--testset", "house-chair", "--checkpoint", run, "--stop", "action"],
            &["oracle stop rule", "--stop oracle"][..],
        ),
        (
            vec!["eval", "--testset", "house-chair", "--checkpoint", run, "--observe", "32x32"],
            &["24x24", "--observe 24x24"][..],
        ),
        (
            vec!["eval", "--testset", "house-chair", "--checkpoint", maze.to_str().unwrap()],
            &["trained on mazes", "[house]"][..],
        ),
        (vec!["eval", "--testset", "house-chair", "--checkpoint", run, "--mode", "greedy"], &["--mode", "greedy"][..]),
    ] {
        common::assert_one_line_error(&vsn(&args), needles);
    }
}

/// Table III's protocol in small: every training episode from a random start in `house-one`'s
/// house, exact on any thread count, and the policy evaluates on `house-one`.
#[test]
fn a_house_one_run_trains_in_the_test_house_exactly_on_any_thread_count() {
    let dir = tmp("house-one");
    std::fs::create_dir_all(&dir).unwrap();
    let cfg = dir.join("house-one.toml");
    // With house-one-cpu.toml's stabilisers: the KL early stop and the annealed learning rates,
    // whose rate at update u follows from u, so a resumed run equals one that ran through.
    let text = HOUSE_CONFIG
        .replace("goals = \"multi\"", "goals = \"chair\"\nhouses = \"one\"")
        .replace("minibatch = 64", "minibatch = 64\nactor_lr = 0.01\ntarget_kl = 0.001\nanneal_lr = true");
    std::fs::write(&cfg, &text).unwrap();
    let (one, two, cut) = train_three_ways(&cfg, &dir);
    for name in ["updates.parquet", "checkpoints/update-000004.safetensors", "steps/update-000003.parquet"] {
        let bytes = std::fs::read(one.join(name)).unwrap();
        assert_eq!(bytes, std::fs::read(two.join(name)).unwrap(), "{name}: 1 vs 2 threads");
        assert_eq!(bytes, std::fs::read(cut.join(name)).unwrap(), "{name}: resumed vs straight");
    }
    // Each stabiliser changes the run (neither is a no-op).
    for (option, off) in [("target_kl = 0.001", ""), ("anneal_lr = true", "anneal_lr = false")] {
        let plain = dir.join(format!("without-{}", &option[..6]));
        let cfg = dir.join(format!("without-{}.toml", &option[..6]));
        std::fs::write(&cfg, text.replace(option, off)).unwrap();
        train(&cfg, &plain, &[]);
        let name = "checkpoints/update-000004.safetensors";
        assert!(
            std::fs::read(one.join(name)).unwrap() != std::fs::read(plain.join(name)).unwrap(),
            "{option} is a no-op"
        );
    }
    let house = vsn::house::HouseSet::generate(vsn::house::HouseSetName::One);
    let hash = vsn::house::HouseSet::house_hash(&house.houses[0].house);
    let (mut episodes, mut starts) = (0, std::collections::BTreeSet::new());
    for u in 0..4 {
        let file = std::fs::File::open(one.join(format!("episodes/update-{u:06}.parquet"))).unwrap();
        for b in parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder::try_new(file).unwrap().build().unwrap()
        {
            let b = b.unwrap();
            let layout = b.column_by_name("layout_hash").unwrap();
            let layout = layout.as_any().downcast_ref::<arrow_array::StringArray>().unwrap();
            assert!(layout.iter().all(|h| h == Some(hash.as_str())), "update {u}: every episode in house-one's house");
            episodes += b.num_rows();
        }
        let steps = read_steps(&one.join(format!("steps/update-{u:06}.parquet"))).unwrap();
        starts.extend(steps.iter().filter(|s| s.action.is_none()).map(|s| s.pose.map(f64::to_bits)));
    }
    assert!(episodes > 6 && starts.len() == episodes, "{episodes} episodes from {} starts", starts.len());
    let o = vsn(&["replay", one.to_str().unwrap()]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    // Table III's rows: the policy under two modes on house-one (the run's default test set)
    // and the random agent, each the row `vsn eval` gives; the SPL shown is the oracle stop's.
    let o = vsn(&["table", one.to_str().unwrap(), "--mode", "egreedy:0.2", "--mode", "sample", "--random", "--json"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let rows: Vec<serde_json::Value> =
        String::from_utf8_lossy(&o.stdout).lines().map(|l| serde_json::from_str(l).unwrap()).collect();
    assert_eq!(rows.len(), 3);
    let run = one.to_str().unwrap();
    let agents = [
        &["--checkpoint", run, "--mode", "egreedy:0.2"][..],
        &["--checkpoint", run, "--mode", "sample"],
        &["--agent", "random"],
    ];
    for (row, who) in rows.iter().zip(agents) {
        let o = vsn(&[&["eval", "--testset", "house-one", "--max-steps", "60", "--json"][..], who].concat());
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let eval: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
        for key in ["success", "spe", "reward", "spl_oracle", "dtg", "fingerprint", "episodes"] {
            assert_eq!(row[key], eval[key], "{who:?}: {key}");
        }
        assert_eq!((row["testset"].as_str(), row["spl_shown"].as_str()), (Some("house-one"), Some("spl_oracle")));
        assert_eq!(row["fingerprint"].as_str(), Some(house.fingerprint().as_str()));
    }
}

#[test]
fn bad_house_training_configurations_are_one_line_errors() {
    let dir = tmp("house-bad");
    std::fs::create_dir_all(&dir).unwrap();
    let out = dir.join("run");
    let base = "seed = 1\nupdates = 1\n";
    for (text, needles) in [
        (format!("{base}[house]\ngoals = \"sofa\"\n"), &["house.goals = 'sofa'", "chair, multi"][..]),
        (format!("{base}[house]\nhouses = \"two\"\n"), &["house.houses = 'two'", "fresh, one"][..]),
        (
            format!("{base}[house]\nhouses = \"one\"\ngoals = \"multi\"\n"),
            &["goals = 'multi' with houses = 'one'", "goals = 'chair'"][..],
        ),
        (format!("{base}[house]\nstop = \"never\"\n"), &["house.stop", "oracle, action"][..]),
        (format!("{base}[house]\nmax_steps = 0\n"), &["house.max_steps = 0", "1 to 100000"][..]),
        (format!("{base}[house]\nobserve = [0, 8]\n"), &["house.observe = [0, 8]", "each 1 to 4096"][..]),
        (format!("{base}[house]\nsuccess_distance = -1.0\n"), &["house.success_distance = -1"][..]),
        (format!("{base}[house]\n[task]\nsize = 2\n"), &["both [task]", "one of them"][..]),
        (base.to_string(), &["no task", "[house]"][..]),
    ] {
        let cfg = dir.join("config.toml");
        std::fs::write(&cfg, &text).unwrap();
        let o = vsn(&["train", "--config", cfg.to_str().unwrap(), "--out", out.to_str().unwrap()]);
        common::assert_one_line_error(&o, needles);
        assert!(!out.exists(), "a refused configuration writes nothing");
    }
}

/// The success `goldens/house-one-cpu` must reach under `egreedy:0.2` on `house-one`: the paper's.
const HOUSE_ONE_FLOOR: f64 = 0.96;

#[test]
fn the_golden_house_policies_reproduce_their_rows_and_beat_the_random_agent() {
    // goldens/house-chair-stable: configs/house-chair-stable.toml after its last update, on
    // unseen houses;
    // goldens/house-one-cpu: configs/house-one-cpu.toml after its last update, Table
    // III's protocol (tools/update_training_golden.sh NAME TESTSET RUN UPDATE). One mode each
    // is checked, to keep the suite short, with the success it must reach.
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    for (name, testset, mode, floor) in [
        ("house-chair-stable", "house-chair", "egreedy:0.2", 0.25),
        ("house-one-cpu", "house-one", "egreedy:0.2", HOUSE_ONE_FLOOR),
    ] {
        let golden: serde_json::Value = serde_json::from_str(
            &std::fs::read_to_string(root.join(format!("goldens/{name}-{testset}.json"))).unwrap(),
        )
        .unwrap();
        let run = root.join("goldens").join(name);
        let checkpoint = run.to_str().unwrap();
        let o =
            vsn(&["eval", "--testset", testset, "--checkpoint", checkpoint, "--mode", mode, "--json", "--per-episode"]);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let got: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
        for key in ["per_episode", "fingerprint", "config", "success", "spl_oracle", "soft_spl", "dtg", "spe", "reward"]
        {
            assert_eq!(got[key], golden[mode][key], "{name} {mode}: {key}");
        }
        let o = vsn(&["eval", "--testset", testset, "--agent", "random", "--json"]);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let random: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
        let (trained, chance) = (got["success"]["mean"].as_f64().unwrap(), random["success"]["mean"].as_f64().unwrap());
        assert!(trained >= floor && trained >= 3.0 * chance, "{name}: trained {trained}, random {chance}");
    }
}
