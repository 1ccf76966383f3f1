//! Helpers shared by the integration tests.

use std::process::Output;

/// Asserts that a `vsn` run failed as bad input should: exit code 2, one stderr line that
/// contains every `needle`, and no panic.
#[allow(dead_code)] // not every test binary checks errors
pub fn assert_one_line_error(o: &Output, needles: &[&str]) {
    assert_one_line_failure(o, 2, needles);
}

/// Asserts that a `vsn` run exited `code` with one stderr line that contains every `needle`,
/// and no panic.
#[allow(dead_code)] // not every test binary checks errors
fn assert_one_line_failure(o: &Output, code: i32, needles: &[&str]) {
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(code), "{err}");
    assert!(!err.contains("panicked"), "{err}");
    assert_eq!(err.trim_end().lines().count(), 1, "one line, got {err}");
    for n in needles {
        assert!(err.contains(n), "'{n}' not in {err}");
    }
}

/// Makes sure ONNX Runtime's library is where `vsn` looks for it, installing it with
/// `scripts/install-ort.sh` (PyPI's `onnxruntime` wheel) when it is not, so plain `cargo test`
/// works; a failed install says how to do it by hand.
#[allow(dead_code)] // not every test binary needs the runtime
pub fn onnx_runtime() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| {
        if std::env::var_os("ORT_DYLIB_PATH").is_some() || vsn::agent::runtime_library().is_file() {
            return;
        }
        let script = concat!(env!("CARGO_MANIFEST_DIR"), "/scripts/install-ort.sh");
        let o = std::process::Command::new("bash").arg(script).output();
        let ok = o.as_ref().is_ok_and(|o| o.status.success()) && vsn::agent::runtime_library().is_file();
        assert!(
            ok,
            "these tests need ONNX Runtime's library and installing it failed: run `bash scripts/install-ort.sh` (or set ORT_DYLIB_PATH to a libonnxruntime 1.31+), then test again ({:?})",
            o.map(|o| String::from_utf8_lossy(&o.stderr).to_string())
        );
    });
}

/// A Python that imports `modules`: python3 itself if it can, else a virtual environment under
/// target/python-venv with the pinned `packages` installed from PyPI (by one test at a time).
#[allow(dead_code)] // not every test binary needs Python
pub fn python_with(modules: &[&str], packages: &[&str]) -> std::path::PathBuf {
    use std::path::{Path, PathBuf};
    use std::process::Command;
    let imports = format!("import {}", modules.join(", "));
    let has = |py: &Path| Command::new(py).args(["-c", &imports]).output().is_ok_and(|o| o.status.success());
    let system = PathBuf::from("python3");
    if has(&system) {
        return system;
    }
    let venv = Path::new(env!("CARGO_MANIFEST_DIR")).join("target/python-venv");
    let py = venv.join("bin/python");
    // One install at a time in a process (its tests run in parallel and share the venv).
    static INSTALLING: std::sync::Mutex<()> = std::sync::Mutex::new(());
    let _one_at_a_time = INSTALLING.lock().unwrap_or_else(std::sync::PoisonError::into_inner);
    if !has(&py) {
        let ok = (py.is_file()
            || Command::new("python3").args(["-m", "venv"]).arg(&venv).status().is_ok_and(|s| s.success()))
            && Command::new(&py)
                .args(["-m", "pip", "install", "--quiet", "--disable-pip-version-check"])
                .args(packages)
                .status()
                .is_ok_and(|s| s.success());
        assert!(ok && has(&py), "installing {packages:?} into {} failed", venv.display());
    }
    py
}

/// Records a small `paper-s3` run with 24x18 images and built-in-encoder embeddings into `out`
/// (3 episodes of at most `max_steps` steps, seed `seed`); panics if `vsn record` fails.
#[allow(dead_code)] // not every test binary records one
pub fn record_small_run(out: &std::path::Path, seed: &str, max_steps: &str) {
    onnx_runtime();
    let o = std::process::Command::new(env!("CARGO_BIN_EXE_vsn"))
        .args(["record", "--testset", "paper-s3", "--seed", seed, "--episodes", "3", "--max-steps", max_steps])
        .args(["--observe", "24x18", "--images", "--encoder", "builtin:tiny", "--out"])
        .arg(out)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
}

/// Copies a directory (a run: its files and folders) to `to`.
#[allow(dead_code)] // not every test binary copies runs
pub fn copy_dir(from: &std::path::Path, to: &std::path::Path) {
    std::fs::create_dir_all(to).unwrap();
    for entry in std::fs::read_dir(from).unwrap() {
        let entry = entry.unwrap();
        let target = to.join(entry.file_name());
        if entry.file_type().unwrap().is_dir() {
            copy_dir(&entry.path(), &target);
        } else {
            std::fs::copy(entry.path(), target).unwrap();
        }
    }
}

/// This test process's scratch folder, `TMP/vsn-tests/PID` (created on first use). The first
/// use also removes the scratch folders of test processes that are gone, so the suite leaves
/// at most its last run's files behind (a test harness has no teardown to remove its own).
#[allow(dead_code)] // not every test binary writes files
pub fn scratch() -> std::path::PathBuf {
    static ROOT: std::sync::OnceLock<std::path::PathBuf> = std::sync::OnceLock::new();
    ROOT.get_or_init(|| {
        let base = std::env::temp_dir().join("vsn-tests");
        for entry in std::fs::read_dir(&base).into_iter().flatten().flatten() {
            let name = entry.file_name().to_string_lossy().into_owned();
            let gone = name.parse::<u32>().is_ok_and(|pid| !std::path::Path::new(&format!("/proc/{pid}")).exists());
            if gone {
                let _ = std::fs::remove_dir_all(entry.path());
            }
        }
        let root = base.join(std::process::id().to_string());
        std::fs::create_dir_all(&root).unwrap();
        root
    })
    .clone()
}

/// Flips one bit of the byte in the middle of the file at `path` (damage a checksum catches).
#[allow(dead_code)] // not every test binary damages files
pub fn flip_middle_byte(path: &std::path::Path) {
    let mut bytes = std::fs::read(path).unwrap();
    let k = bytes.len() / 2;
    bytes[k] ^= 0x01;
    std::fs::write(path, bytes).unwrap();
}

/// Every file below `dir` (relative paths, in order) with its bytes.
#[allow(dead_code)] // not every test binary compares runs
pub fn tree(dir: &std::path::Path) -> Vec<(std::path::PathBuf, Vec<u8>)> {
    let mut files = Vec::new();
    let mut todo = vec![dir.to_path_buf()];
    while let Some(d) = todo.pop() {
        for entry in std::fs::read_dir(&d).unwrap() {
            let path = entry.unwrap().path();
            if path.is_dir() {
                todo.push(path);
            } else {
                files.push((path.strip_prefix(dir).unwrap().to_path_buf(), std::fs::read(&path).unwrap()));
            }
        }
    }
    files.sort();
    files
}

/// Asserts that two folders hold the same files with the same bytes.
#[allow(dead_code)] // not every test binary compares runs
pub fn assert_same_tree(a: &std::path::Path, b: &std::path::Path) {
    let (x, y) = (tree(a), tree(b));
    let names = |t: &[(std::path::PathBuf, Vec<u8>)]| t.iter().map(|f| f.0.clone()).collect::<Vec<_>>();
    assert_eq!(names(&x), names(&y), "{} and {} hold other files", a.display(), b.display());
    for ((name, p), (_, q)) in x.iter().zip(&y) {
        assert!(p == q, "{}: differs between {} and {}", name.display(), a.display(), b.display());
    }
}

/// Writes `DIR/config.toml`: a training run of `updates` tiny updates on 2x2 mazes (300 steps
/// of 4 envs, n_stack 2, hidden 16, one epoch), a checkpoint every `checkpoint_every`; returns
/// its path.
#[allow(dead_code)] // not every test binary trains
pub fn tiny_training_config(dir: &std::path::Path, updates: usize, checkpoint_every: usize) -> std::path::PathBuf {
    std::fs::create_dir_all(dir).unwrap();
    let path = dir.join("config.toml");
    let text = format!(
        "seed = 1\nupdates = {updates}\ncheckpoint_every = {checkpoint_every}\nsteps_per_update = 300\nenvs = 4\nn_stack = 2\nhidden = 16\n[task]\nsize = 2\nmax_steps = 50\n[ppo]\nepochs = 1\n"
    );
    std::fs::write(&path, text).unwrap();
    path
}

/// Asserts that two run folders hold the same run: the same files, the same table bytes, the
/// same manifest but for its wall-clock `created_at` (and the seal and log sums that cover it),
/// and logs with the same messages.
#[allow(dead_code)] // not every test binary compares runs
pub fn assert_same_run(a: &std::path::Path, b: &std::path::Path) {
    let (x, y) = (tree(a), tree(b));
    let names = |t: &[(std::path::PathBuf, Vec<u8>)]| t.iter().map(|f| f.0.clone()).collect::<Vec<_>>();
    assert_eq!(names(&x), names(&y), "{} and {} hold other files", a.display(), b.display());
    for ((name, p), (_, q)) in x.iter().zip(&y) {
        let shown = name.display();
        match name.extension().and_then(|e| e.to_str()) {
            Some("mcap") => assert_eq!(mcap_messages(p), mcap_messages(q), "{shown}: other messages"),
            Some("json") => {
                let bare = |bytes: &[u8]| {
                    let mut m: serde_json::Value = serde_json::from_slice(bytes).unwrap();
                    for key in ["created_at", "manifest_sha256", "vsn_version", "git_revision"] {
                        m.as_object_mut().unwrap().remove(key);
                    }
                    if let Some(files) = m["files"].as_object_mut() {
                        files.retain(|f, _| !f.ends_with(".mcap"));
                    }
                    m
                };
                assert_eq!(bare(p), bare(q), "{shown}: another manifest");
            }
            _ => assert!(p == q, "{shown}: differs between {} and {}", a.display(), b.display()),
        }
    }
}

/// The messages of an MCAP file's bytes: topic, log time and data, in order.
#[allow(dead_code)] // not every test binary reads logs
pub fn mcap_messages(bytes: &[u8]) -> Vec<(String, u64, Vec<u8>)> {
    mcap::MessageStream::new(bytes)
        .unwrap()
        .map(|m| {
            let m = m.unwrap();
            (m.channel.topic.clone(), m.log_time, m.data.to_vec())
        })
        .collect()
}

/// Asserts that a `vsn` run refused a damaged run as every command does: exit code 1, one
/// stderr line that contains every `needle`, and no panic.
#[allow(dead_code)] // not every test binary reads damaged runs
pub fn assert_damaged_run_error(o: &Output, needles: &[&str]) {
    assert_one_line_failure(o, 1, needles);
}
