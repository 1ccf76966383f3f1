//! Corruption never passes: a seeded fuzzer damages a small recorded run (images and
//! embeddings stored) in 320 reproducible ways — bit flips, zeroed blocks, truncations,
//! deletions, files swapped between episodes, manifest edits — and every time `vsn verify` and
//! `vsn replay` exit 1 or 2 without panicking, naming the damaged file. Needs the ONNX Runtime
//! library for the built-in encoder (`bash scripts/test.sh` installs it).

mod common;

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use vsn::seed::{Draws, SeedTree};

fn vsn(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_vsn")).args(args).output().unwrap()
}

fn tmp(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("vsn-integrity-{}-{name}", std::process::id()));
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

/// Applies mutation `n` (kind `n % 6`) to the run in `dir`; returns what it did and the files
/// a message may name.
fn mutate(dir: &Path, n: usize, rng: &mut impl Draws) -> (String, Vec<String>) {
    let all = files(dir);
    let pick = |rng: &mut dyn Draws, list: &[String]| list[rng.randint(list.len() as u32) as usize].clone();
    let file = pick(rng, &all);
    let path = dir.join(&file);
    let mut bytes = std::fs::read(&path).unwrap();
    let len = bytes.len() as u32;
    match n % 6 {
        0 => {
            let at = rng.randint(len) as usize;
            bytes[at] ^= 1u8 << rng.randint(8);
            std::fs::write(&path, &bytes).unwrap();
            (format!("bit flip in {file} at {at}"), vec![file])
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
            (format!("{size} bytes zeroed in {file} at {at}"), vec![file])
        }
        2 => {
            let at = rng.randint(len) as usize;
            std::fs::write(&path, &bytes[..at]).unwrap();
            (format!("{file} truncated to {at} bytes"), vec![file])
        }
        3 => {
            std::fs::remove_file(&path).unwrap();
            (format!("{file} deleted"), vec![file])
        }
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
    for cmd in ["verify", "replay"] {
        let o = vsn(&[cmd, base.to_str().unwrap()]);
        assert_eq!(o.status.code(), Some(0), "the undamaged run passes {cmd}: {}", String::from_utf8_lossy(&o.stdout));
    }
    let mut rng = SeedTree::new(2026).child("integrity-fuzz").stream();
    let work = tmp("work");
    for n in 0..320 {
        let _ = std::fs::remove_dir_all(&work);
        common::copy_dir(&base, &work);
        let (what, names) = mutate(&work, n, &mut rng);
        for cmd in ["verify", "replay"] {
            let o = vsn(&[cmd, work.to_str().unwrap()]);
            let text = format!("{}{}", String::from_utf8_lossy(&o.stdout), String::from_utf8_lossy(&o.stderr));
            assert!(!text.contains("panicked"), "mutation {n} ({what}): {cmd} panicked: {text}");
            assert!(
                matches!(o.status.code(), Some(1 | 2)),
                "mutation {n} ({what}): {cmd} exited {:?}: {text}",
                o.status
            );
            assert!(
                names.iter().any(|f| text.contains(f.as_str())),
                "mutation {n} ({what}): {cmd} does not name {names:?}: {text}"
            );
        }
    }
    let _ = std::fs::remove_dir_all(&work);
    let _ = std::fs::remove_dir_all(&base);
}
