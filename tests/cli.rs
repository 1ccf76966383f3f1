//! The `vsn` binary: outputs users and scripts read, and one-line errors with exit code 2.

mod common;

use std::io::Write;
use std::process::{Command, Output, Stdio};

fn vsn(args: &[&str], stdin: Option<&str>) -> Output {
    let mut child = Command::new(env!("CARGO_BIN_EXE_vsn"))
        .args(args)
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("vsn runs");
    if let Some(text) = stdin {
        child.stdin.take().unwrap().write_all(text.as_bytes()).unwrap();
    }
    drop(child.stdin.take());
    child.wait_with_output().unwrap()
}

fn stdout(o: &Output) -> String {
    String::from_utf8(o.stdout.clone()).unwrap()
}

/// Runs `vsn` and asserts a one-line input error containing every `needle`.
fn assert_input_error(args: &[&str], stdin: Option<&str>, needles: &[&str]) {
    common::assert_one_line_error(&vsn(args, stdin), needles);
}

#[test]
fn testset_json_lists_100_mazes_with_a_stable_fingerprint() {
    let a = vsn(&["testset", "paper-s3", "--json"], None);
    assert!(a.status.success());
    let doc: serde_json::Value = serde_json::from_str(&stdout(&a)).unwrap();
    assert_eq!(doc["testset"], "paper-s3");
    let mazes = doc["mazes"].as_array().unwrap();
    assert_eq!(mazes.len(), 100);
    assert_eq!(mazes[0]["edges"].as_array().unwrap().len(), 8, "a 3×3 spanning tree has 8 edges");
    let b = vsn(&["testset", "paper-s3", "--json"], None);
    assert_eq!(stdout(&a), stdout(&b));
    let table = stdout(&vsn(&["testset", "paper-s3"], None));
    assert!(table.contains(doc["fingerprint"].as_str().unwrap()));
}

#[test]
fn eval_json_has_the_paper_metrics() {
    let o = vsn(&["eval", "--testset", "paper-s3", "--agent", "random", "--json"], None);
    assert!(o.status.success());
    let doc: serde_json::Value = serde_json::from_str(&stdout(&o)).unwrap();
    assert_eq!(doc["episodes"], 100);
    for key in ["success", "spe", "reward", "spl", "dtg"] {
        assert!(doc[key]["mean"].is_number() && doc[key]["std"].is_number(), "{key}");
    }
    let sr = doc["success"]["mean"].as_f64().unwrap();
    assert!((0.0..=1.0).contains(&sr));
    let threads1 = vsn(&["eval", "--testset", "paper-s3", "--json", "--threads", "1"], None);
    assert_eq!(stdout(&o), stdout(&threads1), "thread count changes nothing");
}

#[test]
fn rollout_prints_one_line_per_step_from_stdin() {
    let o = vsn(&["rollout", "--testset", "paper-s3", "--maze", "3", "--actions", "-"], Some("2, 2 0\n2"));
    assert!(o.status.success());
    let lines: Vec<serde_json::Value> = stdout(&o).lines().map(|l| serde_json::from_str(l).unwrap()).collect();
    assert_eq!(lines.len(), 5);
    assert_eq!(lines[0]["step"], 0);
    assert!(lines[0]["action"].is_null() && lines[0]["reward"].is_null());
    assert_eq!((lines[0]["x"].as_f64(), lines[0]["z"].as_f64()), (Some(1.5), Some(1.5)));
    assert_eq!(lines[1]["x"].as_f64(), Some(2.2));
    assert_eq!(lines[3]["dir"].as_f64(), Some(std::f64::consts::FRAC_PI_4));
    for key in ["step", "action", "x", "z", "dir", "reward", "done", "success"] {
        assert!(lines[4].get(key).is_some(), "{key}");
    }
}

#[test]
fn a_new_users_rough_edges_are_one_line_errors_that_say_what_was_expected() {
    let golden = concat!(env!("CARGO_MANIFEST_DIR"), "/goldens/s3-cpu");
    assert_input_error(
        &["eval", "--checkpoint", golden, "--mode", "egreedy:2"],
        None,
        &["ε is out of range", "0 to 1"],
    );
    assert_input_error(&["eval", "--checkpoint", "/nonexistent/run"], None, &["/nonexistent/run", "no such file"]);
    let fixtures = concat!(env!("CARGO_MANIFEST_DIR"), "/fixtures");
    assert_input_error(&["eval", "--checkpoint", fixtures], None, &["not a training run", "no train.json"]);
    assert_input_error(&["train", "--resume", fixtures], None, &["not a training run", "has no train.json"]);
    assert_input_error(
        &["render", "--maze", "0", "--view", "top", "--size", "224x224", "--hash"],
        None,
        &["--size", "top view", "--scale"],
    );
    // A checkpoint whose weights are not the ones its record lists is never acted with.
    let copy = common::scratch().join(format!("vsn-cli-checkpoint-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&copy);
    common::copy_dir(std::path::Path::new(golden), &copy);
    let weights = copy.join("checkpoints/update-000040.safetensors");
    let mut bytes = std::fs::read(&weights).unwrap();
    let last = bytes.len() - 8;
    bytes[last] ^= 1;
    std::fs::write(&weights, bytes).unwrap();
    let c = copy.to_str().unwrap();
    assert_input_error(
        &["eval", "--checkpoint", c, "--mode", "argmax"],
        None,
        &["update-000040.safetensors", "replaced or damaged"],
    );
    let out = copy.join("out");
    assert_input_error(
        &["record", "--checkpoint", c, "--episodes", "1", "--out", out.to_str().unwrap()],
        None,
        &["replaced or damaged"],
    );
    assert!(!out.exists());
    let _ = std::fs::remove_dir_all(&copy);
}

#[test]
fn bad_names_and_values_are_one_line_errors() {
    assert_input_error(&["testset", "paper-s7x"], None, &["paper-s7x", "accepted"]);
    assert_input_error(&["testset", "habitat-s3"], None, &["habitat-s3", "paper or vsn"]);
    assert_input_error(&["testset", "paper-s1"], None, &["size 1", "2 to 16"]);
    assert_input_error(&["testset", "paper-s99999999999999999999999"], None, &["accepted"]);
    assert_input_error(&["eval", "--agent", "ppo"], None, &["unknown agent 'ppo'", "random"]);
    assert_input_error(&["eval", "--reward", "dense"], None, &["unknown reward 'dense'", "geodesic"]);
    assert_input_error(&["eval", "--forward-step=-1"], None, &["forward step"]);
    assert_input_error(&["eval", "--max-steps", "0"], None, &["--max-steps: 0 is out of range (accepted: 1 to"]);
    assert_input_error(&["rollout", "--maze", "100", "--actions", "-"], Some(""), &["maze 100", "0 to 99"]);
}

#[test]
fn malformed_action_files_are_one_line_errors() {
    let dir = common::scratch().join(format!("vsn-cli-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let bad = dir.join("bad.txt");
    std::fs::write(&bad, "2 2\n0 3 1").unwrap();
    let bad = bad.to_str().unwrap();
    assert_input_error(
        &["rollout", "--maze", "0", "--actions", bad],
        None,
        &["bad.txt", "'3' at item 4", "move_forward"],
    );
    assert_input_error(&["rollout", "--maze", "0", "--actions", "-"], Some("2 left"), &["'left' at item 2"]);
    let missing = dir.join("missing.txt");
    assert_input_error(&["rollout", "--maze", "0", "--actions", missing.to_str().unwrap()], None, &["missing.txt"]);
    std::fs::write(dir.join("bin.txt"), [0xff, 0xfe, 0x00]).unwrap();
    assert_input_error(
        &["rollout", "--maze", "0", "--actions", dir.join("bin.txt").to_str().unwrap()],
        None,
        &["bin.txt"],
    );
}

#[test]
fn usage_errors_exit_2() {
    let o = vsn(&["frobnicate"], None);
    assert_eq!(o.status.code(), Some(2));
    let o = vsn(&["rollout", "--maze", "x", "--actions", "-"], None);
    assert_eq!(o.status.code(), Some(2));
}

#[test]
fn render_writes_png_and_rejects_bad_sizes() {
    let dir = common::scratch().join(format!("vsn-render-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let out = dir.join("x.png");
    let o = vsn(&["render", "--maze", "2", "--size", "64x48", "--out", out.to_str().unwrap()], None);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(&std::fs::read(&out).unwrap()[..8], b"\x89PNG\r\n\x1a\n");
    let steps = dir.join("steps");
    let o = vsn(
        &["render", "--maze", "2", "--view", "top", "--actions", "-", "--every-step", steps.to_str().unwrap()],
        Some("2 0 2"),
    );
    assert!(o.status.success());
    assert_eq!(std::fs::read_dir(&steps).unwrap().count(), 4, "step 0 plus three steps");
    assert_input_error(&["render", "--size", "0x10", "--hash"], None, &["bad image size '0x10'", "WIDTHxHEIGHT"]);
    assert_input_error(&["render", "--size", "wide", "--hash"], None, &["'wide'"]);
    assert_input_error(&["render", "--supersample", "9", "--hash"], None, &["1 to 8"]);
    assert_input_error(&["eval", "--observe", "80by60"], None, &["--observe", "80by60"]);
    let missing_dir = dir.join("no/such/dir/x.png");
    assert_input_error(&["render", "--out", missing_dir.to_str().unwrap()], None, &["cannot write", "x.png"]);
}
