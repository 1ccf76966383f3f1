//! Corruption never passes: a seeded fuzzer damages a small recorded run (images and
//! embeddings stored) in 320 reproducible ways — bit flips, zeroed blocks, truncations,
//! deletions, files swapped between episodes, manifest edits — and every time `vsn verify` and
//! `vsn replay` exit 1 or 2 without panicking, naming the damaged file. The same holds for 160
//! damages each of a maze-stream run stored in parts and of a training run (bit flips, zeroed
//! blocks, truncations, deletions, swaps within a folder, appended bytes). Needs the ONNX
//! Runtime library for the built-in encoder (`bash scripts/test.sh` installs it).

mod common;

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use vsn::seed::{Draws, SeedTree};

fn vsn(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_vsn")).args(args).output().unwrap()
}

fn tmp(name: &str) -> PathBuf {
    let dir = common::scratch().join(format!("vsn-integrity-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    dir
}

/// The run's files, relative, sorted.
fn files(dir: &Path) -> Vec<String> {
    let mut out = Vec::new();
    for entry in std::fs::read_dir(dir).unwrap() {
        let path = entry.unwrap().path();
        let name = path.file_name().unwrap().to_string_lossy().to_string();
        if path.is_dir() {
            for inner in std::fs::read_dir(&path).unwrap() {
                out.push(format!("{name}/{}", inner.unwrap().file_name().to_string_lossy()));
            }
        } else {
            out.push(name);
        }
    }
    out.sort();
    out
}

/// Damages `file` of the run in `dir` by `kind`: 0 a bit flip, 1 a zeroed block, 2 a
/// truncation, 3 a deletion. Returns what it did and the files a message may name.
fn damage_file(dir: &Path, file: &str, kind: usize, rng: &mut dyn Draws) -> (String, Vec<String>) {
    let path = dir.join(file);
    let mut bytes = std::fs::read(&path).unwrap();
    let len = bytes.len() as u32;
    let what = match kind {
        0 => {
            let at = rng.randint(len) as usize;
            bytes[at] ^= 1u8 << rng.randint(8);
            std::fs::write(&path, &bytes).unwrap();
            format!("bit flip in {file} at {at}")
        }
        1 => {
            // A zeroed block that changes something (not already all zeros).
            let size = 1 + rng.randint(4096.min(len)) as usize;
            let at = loop {
                let at = rng.randint(len - size as u32 + 1) as usize;
                if bytes[at..at + size].iter().any(|&b| b != 0) {
                    break at;
                }
            };
            bytes[at..at + size].fill(0);
            std::fs::write(&path, &bytes).unwrap();
            format!("{size} bytes zeroed in {file} at {at}")
        }
        2 => {
            let at = rng.randint(len) as usize;
            std::fs::write(&path, &bytes[..at]).unwrap();
            format!("{file} truncated to {at} bytes")
        }
        _ => {
            std::fs::remove_file(&path).unwrap();
            format!("{file} deleted")
        }
    };
    (what, vec![file.to_string()])
}

/// Applies mutation `n` (kind `n % 6`) to the run in `dir`; returns what it did and the files
/// a message may name.
fn mutate(dir: &Path, n: usize, rng: &mut dyn Draws) -> (String, Vec<String>) {
    let all = files(dir);
    let pick = |rng: &mut dyn Draws, list: &[String]| list[rng.randint(list.len() as u32) as usize].clone();
    let file = pick(rng, &all);
    if n % 6 < 4 {
        return damage_file(dir, &file, n % 6, rng);
    }
    match n % 6 {
        4 => {
            let table = ["steps", "episodes"][rng.randint(2) as usize];
            let (a, b) = (rng.randint(3), 1 + rng.randint(2));
            let (a, b) = (a as usize, ((a + b) % 3) as usize);
            let name = |k: usize| format!("{table}/episode-{k:06}.parquet");
            let (pa, pb) = (dir.join(name(a)), dir.join(name(b)));
            let (ba, bb) = (std::fs::read(&pa).unwrap(), std::fs::read(&pb).unwrap());
            std::fs::write(&pa, bb).unwrap();
            std::fs::write(&pb, ba).unwrap();
            (format!("{} and {} swapped", name(a), name(b)), vec![name(a), name(b)])
        }
        _ => {
            let m = dir.join("manifest.json");
            let mut doc: serde_json::Value = serde_json::from_slice(&std::fs::read(&m).unwrap()).unwrap();
            let hex_edit = |v: &mut serde_json::Value| {
                let s = v.as_str().unwrap().to_string();
                let c = if s.starts_with('0') { "1" } else { "0" };
                *v = serde_json::Value::String(format!("{c}{}", &s[1..]));
            };
            let what = match rng.randint(7) {
                0 => {
                    hex_edit(&mut doc["testset_fingerprint"]);
                    "testset_fingerprint edited"
                }
                1 => {
                    hex_edit(&mut doc["derived_seeds"][rng.randint(3) as usize]["sha256"]);
                    "a derived seed's hash edited"
                }
                2 => {
                    hex_edit(&mut doc["content_hash"]);
                    "content_hash edited"
                }
                3 => {
                    doc["completed_episodes"] = serde_json::json!(rng.randint(3));
                    "completed_episodes lowered"
                }
                4 => {
                    doc["config"]["seed"] = serde_json::json!(1 + rng.randint(1000));
                    "config.seed edited"
                }
                5 => {
                    let key = pick(rng, &doc["files"].as_object().unwrap().keys().cloned().collect::<Vec<_>>());
                    hex_edit(&mut doc["files"][&key]["sha256"]);
                    "a file's recorded SHA-256 edited"
                }
                _ => {
                    doc["created_at"] = serde_json::json!("2001-01-01T00:00:00Z");
                    "created_at edited"
                }
            };
            std::fs::write(&m, serde_json::to_string_pretty(&doc).unwrap()).unwrap();
            (what.to_string(), vec!["manifest.json".to_string()])
        }
    }
}

#[test]
fn no_corruption_passes_verify_or_replay() {
    let base = tmp("base");
    common::record_small_run(&base, "5", "30");
    let mut rng = SeedTree::new(2026).child("integrity-fuzz").stream();
    no_damage_passes(&base, "testset", 320, &mut rng, &mutate, &|_| false);
    let _ = std::fs::remove_dir_all(&base);
}

/// Applies damage `n` (kind `n % 6`) to any file of the run in `dir`: kinds 0 to 3 as
/// [`damage_file`], 4 a swap with another file of its folder and kind (appended bytes where it
/// has none), 5 appended bytes. Returns what it did and the files a message may name.
fn damage_any_file(dir: &Path, n: usize, rng: &mut dyn Draws) -> (String, Vec<String>) {
    let all = files(dir);
    let file = all[rng.randint(all.len() as u32) as usize].clone();
    if n % 6 < 4 {
        return damage_file(dir, &file, n % 6, rng);
    }
    let kind_of =
        |f: &str| (Path::new(f).parent().map(Path::to_path_buf), Path::new(f).extension().map(|e| e.to_owned()));
    let siblings: Vec<&String> = all.iter().filter(|f| **f != file && kind_of(f) == kind_of(&file)).collect();
    let path = dir.join(&file);
    if n % 6 == 4 && !siblings.is_empty() {
        let other = siblings[rng.randint(siblings.len() as u32) as usize].clone();
        let (a, b) = (std::fs::read(&path).unwrap(), std::fs::read(dir.join(&other)).unwrap());
        std::fs::write(&path, b).unwrap();
        std::fs::write(dir.join(&other), a).unwrap();
        return (format!("{file} and {other} swapped"), vec![file, other]);
    }
    let extra: Vec<u8> = (0..1 + rng.randint(64)).map(|_| rng.randint(256) as u8).collect();
    let mut bytes = std::fs::read(&path).unwrap();
    bytes.extend_from_slice(&extra);
    std::fs::write(&path, bytes).unwrap();
    (format!("{} bytes appended to {file}", extra.len()), vec![file])
}

/// A way to damage a run: (its folder, the damage's number, the draws) → what it did and the
/// files a message may name.
type Damage = dyn Fn(&Path, usize, &mut dyn Draws) -> (String, Vec<String>);

/// Damages a copy of the run in `base` in `count` seeded ways and checks that `vsn verify` and
/// `vsn replay` never pass one: each exits 1 or 2 naming a damaged file, or (where
/// `incomplete_ok` says the damage leaves an intact run that stopped earlier, as the deletion
/// of a training run's last checkpoint record does) 3 saying so.
fn no_damage_passes(
    base: &Path,
    name: &str,
    count: usize,
    rng: &mut dyn Draws,
    damage: &Damage,
    incomplete_ok: &dyn Fn(&str) -> bool,
) {
    for cmd in ["verify", "replay"] {
        let o = vsn(&[cmd, base.to_str().unwrap()]);
        assert_eq!(o.status.code(), Some(0), "the undamaged run passes {cmd}: {}", String::from_utf8_lossy(&o.stdout));
    }
    let work = tmp(&format!("{name}-work"));
    for n in 0..count {
        let _ = std::fs::remove_dir_all(&work);
        common::copy_dir(base, &work);
        let (what, names) = damage(&work, n, rng);
        for cmd in ["verify", "replay"] {
            let o = vsn(&[cmd, work.to_str().unwrap()]);
            let text = format!("{}{}", String::from_utf8_lossy(&o.stdout), String::from_utf8_lossy(&o.stderr));
            assert!(!text.contains("panicked"), "{name} damage {n} ({what}): {cmd} panicked: {text}");
            if o.status.code() == Some(3) && incomplete_ok(&what) {
                assert!(text.contains("incomplete"), "{name} damage {n} ({what}): {cmd}: {text}");
                continue;
            }
            assert!(
                matches!(o.status.code(), Some(1 | 2)),
                "{name} damage {n} ({what}): {cmd} exited {:?}: {text}",
                o.status
            );
            assert!(
                names.iter().any(|f| text.contains(f.as_str())),
                "{name} damage {n} ({what}): {cmd} does not name {names:?}: {text}"
            );
        }
    }
    let _ = std::fs::remove_dir_all(&work);
}

#[test]
fn no_damage_to_a_stream_run_in_parts_passes() {
    let base = tmp("stream");
    let o = Command::new(env!("CARGO_BIN_EXE_vsn"))
        .args(["record", "--mazes", "vsn-s3", "--episodes", "12", "--episodes-per-file", "5", "--max-steps", "40"])
        .args(["--observe", "24x18", "--out"])
        .arg(&base)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let mut rng = SeedTree::new(2026).child("integrity-fuzz").child("stream").stream();
    no_damage_passes(&base, "stream", 160, &mut rng, &damage_any_file, &|_| false);
    let _ = std::fs::remove_dir_all(&base);
}

#[cfg(feature = "train")]
#[test]
fn no_damage_to_a_training_run_passes() {
    let dir = tmp("training");
    let cfg = common::tiny_training_config(&dir, 4, 2);
    let base = dir.join("run");
    let o = vsn(&["train", "--config", cfg.to_str().unwrap(), "--out", base.to_str().unwrap()]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    // Without the last checkpoint's record the run is one stopped after update 2's checkpoint.
    let mut rng = SeedTree::new(2026).child("integrity-fuzz").child("training").stream();
    let last_record_deleted = |what: &str| what == "checkpoints/update-000004.json deleted";
    no_damage_passes(&base, "training", 160, &mut rng, &damage_any_file, &last_record_deleted);
    let _ = std::fs::remove_dir_all(&dir);
}
