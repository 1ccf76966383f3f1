//! Every command behaves alike: Ctrl-C, damaged runs, shipped goldens, limits and messages, and
//! docs that speak of the product only.

mod common;

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::time::{Duration, Instant};

const POLICIES: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/fixtures/policies");
const ROOT: &str = env!("CARGO_MANIFEST_DIR");

fn vsn(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_vsn")).args(args).current_dir(ROOT).output().expect("vsn runs")
}

fn spawn(args: &[&str]) -> Child {
    Command::new(env!("CARGO_BIN_EXE_vsn"))
        .args(args)
        .current_dir(ROOT)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("vsn starts")
}

fn stdout(o: &Output) -> String {
    String::from_utf8_lossy(&o.stdout).to_string()
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).to_string()
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

fn tmp(name: &str) -> PathBuf {
    let dir = common::scratch().join(format!("vsn-behaviour-{name}"));
    let _ = std::fs::remove_dir_all(&dir);
    dir
}

/// Waits until `ready` holds (the child still running), sends SIGINT and returns what the
/// child printed; the child must then exit 130 with one line on stderr.
fn interrupt_when(mut child: Child, what: &str, ready: impl Fn() -> bool) -> String {
    let start = Instant::now();
    while !ready() {
        assert!(child.try_wait().unwrap().is_none(), "{what} ended before it could be interrupted");
        assert!(start.elapsed() < Duration::from_secs(120), "{what}: never ready to interrupt");
        std::thread::sleep(Duration::from_millis(20));
    }
    assert!(child.try_wait().unwrap().is_none(), "{what} ended before it could be interrupted");
    assert!(Command::new("kill").args(["-INT", &child.id().to_string()]).status().unwrap().success());
    let o = child.wait_with_output().unwrap();
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(130), "{what}: {err}");
    assert_eq!(err.trim_end().lines().count(), 1, "{what}: one line, got {err}");
    err.trim_end().to_string()
}

/// A copy of `configs/tiny-s2.toml` with `updates` updates.
fn tiny_config(name: &str, updates: usize) -> PathBuf {
    let text = std::fs::read_to_string(Path::new(ROOT).join("configs/tiny-s2.toml")).unwrap();
    assert!(text.contains("\nupdates = 30\n"));
    let path = common::scratch().join(format!("vsn-behaviour-{name}.toml"));
    std::fs::write(&path, text.replace("\nupdates = 30\n", &format!("\nupdates = {updates}\n"))).unwrap();
    path
}

#[test]
fn ctrl_c_in_training_says_what_is_checkpointed_and_the_run_resumes() {
    let run = tmp("train-interrupted");
    let config = tiny_config("train-interrupted", 1000);
    let child = spawn(&["train", "--config", s(&config), "--out", s(&run)]);
    let said = interrupt_when(child, "vsn train", || run.join("checkpoints/update-000010.json").exists());
    let kept = vsn::train::checkpoints(&run).unwrap().last().copied().unwrap();
    assert!(kept >= 10);
    assert_eq!(
        said,
        format!(
            "interrupted: {kept} of 1000 updates checkpointed in {}; continue with vsn train --resume {}",
            run.display(),
            run.display()
        )
    );
    let o = vsn(&["train", "--resume", s(&run), "--stop-after", "1"]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(stdout(&o).contains(&format!("trained {} of 1000 updates", kept + 1)), "{}", stdout(&o));
    let _ = std::fs::remove_dir_all(&run);
}

#[test]
fn ctrl_c_in_a_command_that_writes_nothing_says_so() {
    // An evaluation without --out, and the replay of a training golden.
    let eval = spawn(&["eval", "--testset", "paper-s5", "--observe", "224x224"]);
    let start = Instant::now();
    let said = interrupt_when(eval, "vsn eval", || start.elapsed() > Duration::from_millis(800));
    assert_eq!(said, "interrupted: nothing was written");
    let replay = spawn(&["replay", "goldens/table2-navigation-egreedy"]);
    let start = Instant::now();
    let said = interrupt_when(replay, "vsn replay", || start.elapsed() > Duration::from_millis(1500));
    assert_eq!(said, "interrupted: nothing was written");
}

#[test]
fn an_interrupted_export_leaves_no_partial_file() {
    // The Rerun export renders every step's views: a 100-episode run takes it several seconds.
    let run = tmp("export-run");
    let o = vsn(&["record", "--testset", "paper-s3", "--agent", "random", "--out", s(&run)]);
    assert!(o.status.success(), "{}", stderr(&o));
    let out = tmp("export").with_extension("rrd");
    let partial = vsn::output::partial_path(&out);
    let child = spawn(&["export", "rerun", s(&run), "--out", s(&out)]);
    let said = interrupt_when(child, "vsn export rerun", || partial.exists());
    assert_eq!(said, format!("interrupted: nothing was written to {}", out.display()));
    assert!(!out.exists() && !partial.exists(), "no output, whole or partial");
    // Uninterrupted, the file appears whole at its path.
    let o = vsn(&["export", "rerun", s(&run), "--episode", "0", "--out", s(&out)]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(out.is_file() && !partial.exists());
    let _ = std::fs::remove_dir_all(&run);
    let _ = std::fs::remove_file(&out);
}

/// The training goldens shipped in goldens/: goldens/NAME, and the seeds of
/// goldens/seeds/CELL/seed-K.
fn training_goldens() -> Vec<PathBuf> {
    let mut found = Vec::new();
    let mut todo = vec![Path::new(ROOT).join("goldens")];
    while let Some(dir) = todo.pop() {
        for path in std::fs::read_dir(&dir).unwrap().map(|e| e.unwrap().path()).filter(|p| p.is_dir()) {
            if path.join("train.json").is_file() {
                found.push(path);
            } else {
                todo.push(path);
            }
        }
    }
    found.sort();
    assert!(found.len() >= 14, "{found:?}");
    found
}

#[test]
fn every_shipped_golden_verifies_as_a_golden() {
    for golden in training_goldens() {
        let o = vsn(&["verify", s(&golden)]);
        assert_eq!(o.status.code(), Some(0), "{}: {}{}", golden.display(), stdout(&o), stderr(&o));
        assert!(stdout(&o).contains("a golden: checkpoint"), "{}", stdout(&o));
    }
    // Replay re-executes a golden's updates against its table (here the first two), or says
    // that one kept without its table has nothing to re-execute.
    let o = vsn(&["replay", "goldens/table2-navigation-egreedy", "--updates", "2"]);
    assert_eq!(o.status.code(), Some(0), "{}{}", stdout(&o), stderr(&o));
    assert!(stdout(&o).contains("replayed updates 0..2"), "{}", stdout(&o));
    let o = vsn(&["replay", "goldens/s3-cpu"]);
    assert_eq!(o.status.code(), Some(0), "{}{}", stdout(&o), stderr(&o));
    assert!(stdout(&o).contains("a golden: checkpoint 40 only"), "{}", stdout(&o));
}

/// Copies the folder `from` to `to`.
fn copy_dir(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).unwrap();
    for entry in std::fs::read_dir(from).unwrap() {
        let path = entry.unwrap().path();
        let target = to.join(path.file_name().unwrap());
        if path.is_dir() {
            copy_dir(&path, &target);
        } else {
            std::fs::copy(&path, &target).unwrap();
        }
    }
}

/// Every file of `dir`, below it.
fn files(dir: &Path) -> Vec<PathBuf> {
    let mut found = Vec::new();
    for entry in std::fs::read_dir(dir).unwrap() {
        let path = entry.unwrap().path();
        if path.is_dir() {
            found.extend(files(&path));
        } else {
            found.push(path);
        }
    }
    found.sort();
    found
}

#[test]
fn damage_to_any_file_of_a_golden_is_caught() {
    for name in ["table2-navigation-egreedy", "s3-cpu"] {
        let source = Path::new(ROOT).join("goldens").join(name);
        let names: Vec<PathBuf> =
            files(&source).iter().map(|p| p.strip_prefix(&source).unwrap().to_path_buf()).collect();
        for (k, file) in names.iter().enumerate() {
            let bytes = std::fs::read(source.join(file)).unwrap();
            // A flipped byte at a spread of places, a truncation, and the file gone.
            let damaged: Vec<(String, Option<Vec<u8>>)> = vec![
                ("flipped".into(), {
                    let mut b = bytes.clone();
                    let at = (b.len() / 3 + k * 7919) % b.len();
                    b[at] ^= 0x20;
                    Some(b)
                }),
                ("truncated".into(), Some(bytes[..bytes.len() / 2].to_vec())),
                ("removed".into(), None),
            ];
            for (how, content) in damaged {
                let copy = tmp(&format!("golden-{name}-{k}-{how}"));
                copy_dir(&source, &copy);
                match content {
                    Some(b) => std::fs::write(copy.join(file), b).unwrap(),
                    None => std::fs::remove_file(copy.join(file)).unwrap(),
                }
                let o = vsn(&["verify", s(&copy)]);
                let what = format!("{name}: {} {how}", file.display());
                assert_ne!(o.status.code(), Some(0), "{what} passed: {}", stdout(&o));
                // 1: damaged; 2: no longer a training run; 3: a run without its checkpoint reads as
                // one that has not reached it (never as a complete, intact one).
                assert!(matches!(o.status.code(), Some(1..=3)), "{what}: {}{}", stdout(&o), stderr(&o));
                assert!(!stderr(&o).contains("panicked"), "{what}: {}", stderr(&o));
                let _ = std::fs::remove_dir_all(&copy);
            }
        }
    }
}

#[test]
fn golden_copies_of_training_runs_are_made_the_same_every_time() {
    let run = tmp("golden-source");
    let o = vsn(&["train", "--config", "configs/tiny-s2.toml", "--out", s(&run)]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(stdout(&o).contains("training success"), "train shows learning: {}", stdout(&o));
    let (a, b, again) = (tmp("golden-a"), tmp("golden-b"), tmp("golden-again"));
    for out in [&a, &b] {
        let o = vsn(&["golden", s(&run), "--checkpoint", "25", "--out", s(out)]);
        assert!(o.status.success(), "{}", stderr(&o));
    }
    let o = vsn(&["golden", s(&a), "--out", s(&again)]);
    assert!(o.status.success(), "{}", stderr(&o));
    let read = |d: &Path| {
        files(d)
            .iter()
            .map(|f| (f.strip_prefix(d).unwrap().to_path_buf(), std::fs::read(f).unwrap()))
            .collect::<Vec<_>>()
    };
    assert_eq!(read(&a), read(&b), "the same copy twice");
    assert_eq!(read(&a), read(&again), "a copy of a copy is the copy");
    let o = vsn(&["verify", s(&a)]);
    assert_eq!(o.status.code(), Some(0), "{}", stdout(&o));
    assert!(stdout(&o).contains("a golden: checkpoint 25 only (25 update rows"), "{}", stdout(&o));
    // The copy plays what its run's checkpoint plays.
    let eval = |policy: &str| {
        let o = vsn(&["eval", "--checkpoint", policy, "--testset", "paper-s3", "--json", "--per-episode"]);
        assert!(o.status.success(), "{}", stderr(&o));
        serde_json::from_slice::<serde_json::Value>(&o.stdout).unwrap()["per_episode"].clone()
    };
    assert_eq!(eval(s(&a)), eval(s(&run.join("checkpoints/update-000025.safetensors"))));
    // The parameters alone: a third of the weights, the same play, and a replay of every update
    // against the table that ends at the same parameters.
    let lean = tmp("golden-lean");
    let o = vsn(&["golden", s(&run), "--parameters-only", "--out", s(&lean)]);
    assert!(o.status.success(), "{}", stderr(&o));
    let size = |d: &Path| std::fs::metadata(d.join("checkpoints/update-000030.safetensors")).unwrap().len();
    assert!(size(&lean) * 2 < size(&run), "{} of {} bytes", size(&lean), size(&run));
    assert_eq!(vsn(&["verify", s(&lean)]).status.code(), Some(0));
    assert_eq!(eval(s(&lean)), eval(s(&run)));
    let o = vsn(&["replay", s(&lean)]);
    assert_eq!(o.status.code(), Some(0), "{}{}", stdout(&o), stderr(&o));
    assert!(stdout(&o).contains("replayed updates 0..30") && stdout(&o).contains("checkpoints [30]"), "{}", stdout(&o));
    let _ = std::fs::remove_dir_all(&lean);
    // A copy is a new folder, of a checkpoint the run has.
    common::assert_one_line_error(&vsn(&["golden", s(&run), "--out", s(&a)]), &["already exists"]);
    common::assert_one_line_error(
        &vsn(&["golden", s(&run), "--checkpoint", "7", "--out", s(&tmp("golden-none"))]),
        &["no checkpoint after 7 updates", "accepted: 0, 5, 10"],
    );
    for d in [&run, &a, &b, &again] {
        let _ = std::fs::remove_dir_all(d);
    }
}

#[test]
fn a_damaged_run_exits_1_from_every_command_that_reads_it() {
    let run = tmp("damaged");
    let o = vsn(&["record", "--mazes", "vsn-s3", "--episodes", "3", "--images", "--out", s(&run)]);
    assert!(o.status.success(), "{}", stderr(&o));
    let table = files(&run).into_iter().find(|p| p.extension().is_some_and(|e| e == "parquet")).unwrap();
    let bytes = std::fs::read(&table).unwrap();
    std::fs::write(&table, &bytes[..bytes.len() - 40]).unwrap();
    let out = tmp("damaged-out");
    let minari = common::scratch().join("vsn-behaviour-damaged-v0");
    let commands: Vec<Vec<&str>> = vec![
        vec!["verify", s(&run)],
        vec!["replay", s(&run)],
        vec!["report", s(&run), "--out", s(&out)],
        vec!["export", "lerobot", s(&run), s(&out)],
        vec!["export", "minari", s(&run), s(&minari)],
        vec!["export", "rerun", s(&run), "--out", s(&out)],
        vec!["record", "--resume", s(&run)],
    ];
    for args in commands {
        let o = vsn(&args);
        assert_eq!(o.status.code(), Some(1), "{args:?}: {}{}", stdout(&o), stderr(&o));
        assert!(
            format!("{}{}", stdout(&o), stderr(&o)).contains("damaged") || stdout(&o).contains("DAMAGED"),
            "{args:?}"
        );
        assert!(!out.exists() && !minari.exists(), "{args:?} wrote nothing");
    }
    let _ = std::fs::remove_dir_all(&run);
}

#[test]
fn resuming_a_complete_run_is_no_error_for_record_and_train() {
    let run = tmp("complete-record");
    let o = vsn(&["record", "--testset", "paper-s3", "--agent", "random", "--no-observe", "--out", s(&run)]);
    assert!(o.status.success(), "{}", stderr(&o));
    let o = vsn(&["record", "--resume", s(&run)]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    assert_eq!(stdout(&o), format!("{} is complete (100 of 100 episodes); nothing to resume\n", run.display()));
    let training = tmp("complete-train");
    let config = tiny_config("complete-train", 2);
    assert!(vsn(&["train", "--config", s(&config), "--out", s(&training)]).status.success());
    let o = vsn(&["train", "--resume", s(&training)]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    assert_eq!(stdout(&o), format!("{} is complete (2 of 2 updates); nothing to resume\n", training.display()));
    let _ = std::fs::remove_dir_all(&run);
    let _ = std::fs::remove_dir_all(&training);
}

#[test]
fn limits_and_messages_are_the_same_in_every_command() {
    let threads = "--threads: 9999 is out of range (accepted: 0 for all cores, or 1 to 512)";
    for args in [
        vec!["eval", "--threads", "9999"],
        vec!["train", "--config", "configs/tiny-s2.toml", "--out", "/nonexistent/x", "--threads", "9999"],
        vec!["record", "--testset", "paper-s3", "--out", "/nonexistent/x", "--threads", "9999"],
    ] {
        common::assert_one_line_error(&vsn(&args), &[threads]);
    }
    for testset in ["paper-s3", "house-chair"] {
        common::assert_one_line_error(
            &vsn(&["eval", "--testset", testset, "--max-steps", "0"]),
            &["--max-steps: 0 is out of range (accepted: 1 to 100000)"],
        );
    }
    // --policy takes ONNX models, --checkpoint training runs and their weights.
    let weights = common::scratch().join("vsn-behaviour-weights.safetensors");
    std::fs::write(&weights, b"not onnx").unwrap();
    for model in ["README.md", s(&weights)] {
        common::assert_one_line_error(
            &vsn(&["eval", "--policy", model]),
            &["--policy", "not an ONNX model", "--checkpoint"],
        );
    }
    let onnx = format!("{POLICIES}/probs-any.onnx");
    common::assert_one_line_error(
        &vsn(&["eval", "--checkpoint", &onnx]),
        &["--checkpoint", "not a checkpoint", "an ONNX model plays with --policy"],
    );
    // The README's glob of the Table II goldens also names their evaluation files.
    common::assert_one_line_error(
        &vsn(&["table", "goldens/table2-distance-egreedy", "goldens/table2-distance-egreedy-paper-s5.json"]),
        &["goldens/table2-distance-egreedy-paper-s5.json: not a checkpoint (accepted: a training run's folder"],
    );
}

#[test]
fn an_onnx_models_frame_size_is_shown_and_swapped_sizes_are_refused() {
    common::onnx_runtime();
    let swapped = format!("{POLICIES}/swapped-60x80.onnx");
    common::assert_one_line_error(
        &vsn(&["eval", "--policy", &swapped]),
        &["takes 60x80 frames (obs [N, 80, 60, 3])", "H and W swapped", "--observe 60x80"],
    );
    let o = vsn(&["eval", "--policy", &swapped, "--observe", "60x80"]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(stdout(&o).lines().next().unwrap().ends_with(" · 60x80 frames"), "{}", stdout(&o));
    let gru = format!("{POLICIES}/gru-80x60.onnx");
    let o = vsn(&["eval", "--policy", &gru]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(stdout(&o).lines().next().unwrap().ends_with(" · 80x60 frames"), "{}", stdout(&o));
}

#[test]
fn a_policys_nan_is_reported_at_the_first_failing_episode_and_step_on_any_thread_count() {
    common::onnx_runtime();
    let nan = format!("{POLICIES}/nan-probs.onnx");
    for threads in ["1", "2", "2", "2", "2", "2"] {
        let o = vsn(&["eval", "--policy", &nan, "--observe", "80x60", "--threads", threads]);
        common::assert_one_line_error(&o, &["episode 0 step 0: ", "not all finite numbers"]);
        assert!(!stderr(&o).contains("episode 0: episode 0"), "said once: {}", stderr(&o));
    }
}

#[test]
fn commands_say_what_they_did() {
    let help = stdout(&vsn(&["--help"]));
    assert!(help.contains("(LeRobot v3.0, Minari, Rerun)") && help.contains("ONNX model"), "{help}");
    assert!(help.contains("Table III"), "{help}");
    let picture = tmp("render").with_extension("png");
    let o = vsn(&["render", "--testset", "paper-s3", "--maze", "0", "--out", s(&picture)]);
    assert_eq!(stdout(&o), format!("wrote {} (80x60 PNG)\n", picture.display()), "{}", stderr(&o));
    let o = vsn(&["house", "render", "--testset", "house-chair", "--episode", "0", "--out", s(&picture)]);
    assert!(stdout(&o).starts_with(&format!("wrote {} (", picture.display())), "{}{}", stdout(&o), stderr(&o));
    let o = vsn(&["render", "--testset", "paper-s3", "--maze", "0", "--hash"]);
    assert_eq!(stdout(&o).trim().len(), 64, "the hash alone: {}", stdout(&o));
    let _ = std::fs::remove_file(&picture);
}

/// Phrases that speak of how the project was made, not of what it does.
const HISTORY: [&str; 6] = ["issue's", "merging main", "development machine", "developed on", "a branch's", "issue #"];

#[test]
fn readme_and_docs_speak_of_the_product_only() {
    let mut pages = vec![Path::new(ROOT).join("README.md")];
    pages.extend(files(&Path::new(ROOT).join("docs")).into_iter().filter(|p| p.extension().is_some_and(|e| e == "md")));
    for page in pages {
        let text = std::fs::read_to_string(&page).unwrap().to_lowercase();
        for (n, line) in text.lines().enumerate() {
            let where_ = format!("{}:{}", page.display(), n + 1);
            for phrase in HISTORY {
                assert!(!line.contains(phrase), "{where_} speaks of the project's history ('{phrase}'): {line}");
            }
            // "issue 28", "issues 12 and 13"
            for (at, _) in line.match_indices("issue") {
                let rest = line[at + "issue".len()..].trim_start_matches('s').trim_start();
                assert!(!rest.starts_with(|c: char| c.is_ascii_digit()), "{where_} cites an issue number: {line}");
            }
        }
    }
}
