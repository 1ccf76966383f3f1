//! Corruption never passes: a seeded fuzzer damages a small recorded run (images and
//! embeddings stored) in 320 reproducible ways — bit flips, zeroed blocks, truncations,
//! deletions, files swapped between episodes, manifest edits — and every time `vsn verify` and
//! `vsn replay` exit 1 or 2 without panicking, naming the damaged file. The same holds for 160
//! damages each of a maze-stream run stored in parts (images stored) and of a training run (bit flips, zeroed
//! blocks, truncations, deletions, swaps within a folder, appended bytes), and for 96 damages
//! each of four house runs: a test-set run with images, a stream of fresh houses in parts, two
//! shards merged, and an external agent's run (what the Python package records). Bytes
//! appended to any file of any of these runs are named by `vsn verify`. Needs the ONNX Runtime
//! library for the built-in encoder (`bash scripts/test.sh` installs it).

mod common;

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use vsn::eval::{Lockstep, PolicyAnswer};
use vsn::objectnav::ObjectNavConfig;
use vsn::seed::{Draws, SeedTree};
use vsn::task::ObjectNav;
use vsn::task::house::HouseRunConfig;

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
        .args(["--observe", "24x18", "--images", "--out"])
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

/// `vsn ARGS` that must succeed.
fn ok(args: &[&str]) {
    let o = vsn(args);
    assert!(o.status.success(), "{args:?}: {}", String::from_utf8_lossy(&o.stderr));
}

/// The house runs the fuzzer damages, recorded under `dir`: a test-set run with images, a
/// stream of fresh houses in parts, two shards merged, and an external agent's run recorded
/// through the lockstep play the Python package drives.
fn house_runs(dir: &Path) -> Vec<(&'static str, PathBuf)> {
    std::fs::create_dir_all(dir).unwrap();
    let s = |p: &Path| p.to_str().unwrap().to_string();
    let task = ["--max-steps", "20", "--observe", "16x16"];
    let images = dir.join("images");
    ok(&[&["record", "--testset", "house-chair", "--episodes", "3", "--images"][..], &task, &["--out", &s(&images)]]
        .concat());
    let stream = dir.join("stream");
    let parts = ["--mazes", "house-multi", "--episodes", "7", "--episodes-per-file", "3", "--seed", "3"];
    ok(&[&["record"][..], &parts, &task, &["--out", &s(&stream)]].concat());
    let shards: Vec<PathBuf> = (0..2).map(|k| dir.join(format!("shard{k}"))).collect();
    for (k, shard) in shards.iter().enumerate() {
        let part = format!("{k}/2");
        ok(&[
            &["record", "--testset", "house-chair", "--episodes", "4", "--shard", &part][..],
            &task,
            &["--out", &s(shard)],
        ]
        .concat());
    }
    let merged = dir.join("merged");
    ok(&["merge", &s(&shards[0]), &s(&shards[1]), "--out", &s(&merged)]);
    let external = dir.join("external");
    let config = HouseRunConfig {
        testset: "house-chair".to_string(),
        agent: vsn::task::EXTERNAL_AGENT.to_string(),
        seed: 1,
        task: ObjectNavConfig { max_steps: 20, observation: Some([16, 16]), ..ObjectNavConfig::default() },
        episodes: 3,
        shard: None,
        stream: false,
        episodes_per_file: 1,
        images: true,
        image_compression: None,
        policy: None,
        external: Some(vsn::task::ExternalRef { name: "fixed".to_string(), version: "1".to_string() }),
    };
    let mut play = Lockstep::<ObjectNav>::new(config, 1).unwrap();
    let mut t = 0;
    while !play.finished() {
        let answers: Vec<_> = (0..3)
            .map(|i| PolicyAnswer {
                action: ((i + t) % 5) as i64,
                probs: vsn::agent::ActionProbs::new(&[0.2; 5]),
                value: Some(0.1),
            })
            .collect();
        play.step(&answers).unwrap();
        t += 1;
    }
    play.record(&external).unwrap();
    vec![("house-images", images), ("house-stream", stream), ("house-merged", merged), ("house-external", external)]
}

#[test]
fn no_damage_to_a_house_run_passes() {
    let dir = tmp("house");
    for (name, base) in house_runs(&dir) {
        let mut rng = SeedTree::new(2026).child("integrity-fuzz").child(name).stream();
        no_damage_passes(&base, name, 96, &mut rng, &damage_any_file, &|_| false);
    }
    let _ = std::fs::remove_dir_all(&dir);
}

/// Every file of the run in `base`, in turn with bytes appended, fails `vsn verify` by name.
fn appended_bytes_are_named(base: &Path, name: &str) {
    let work = tmp(&format!("{name}-appended"));
    for file in files(base) {
        let _ = std::fs::remove_dir_all(&work);
        common::copy_dir(base, &work);
        let path = work.join(&file);
        let mut bytes = std::fs::read(&path).unwrap();
        bytes.extend_from_slice(b"\n{\"extra\": 1}\n");
        std::fs::write(&path, bytes).unwrap();
        let o = vsn(&["verify", work.to_str().unwrap()]);
        let text = format!("{}{}", String::from_utf8_lossy(&o.stdout), String::from_utf8_lossy(&o.stderr));
        assert!(matches!(o.status.code(), Some(1 | 2)), "{name}: bytes appended to {file} pass verify: {text}");
        assert!(text.contains(file.as_str()), "{name}: bytes appended to {file} are not named: {text}");
    }
    let _ = std::fs::remove_dir_all(&work);
}

#[test]
fn bytes_appended_to_any_file_of_any_run_are_named() {
    let dir = tmp("appended");
    let maze = dir.join("maze");
    common::record_small_run(&maze, "3", "20");
    appended_bytes_are_named(&maze, "maze");
    let stream = dir.join("maze-stream");
    ok(&["record", "--mazes", "vsn-s3", "--episodes", "5", "--episodes-per-file", "2", "--max-steps", "20", "--out"]
        .iter()
        .copied()
        .chain([stream.to_str().unwrap()])
        .collect::<Vec<_>>());
    appended_bytes_are_named(&stream, "maze-stream");
    for (name, base) in house_runs(&dir.join("house")) {
        appended_bytes_are_named(&base, name);
    }
    #[cfg(feature = "train")]
    {
        let cfg = common::tiny_training_config(&dir.join("training"), 2, 1);
        let run = dir.join("training").join("run");
        ok(&["train", "--config", cfg.to_str().unwrap(), "--out", run.to_str().unwrap()]);
        appended_bytes_are_named(&run, "training");
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_manifest_edit_that_reads_back_the_same_is_damage_too() {
    let dir = tmp("same-reading");
    let base = dir.join("run");
    ok(&["record", "--testset", "house-chair", "--episodes", "1", "--max-steps", "5", "--out", base.to_str().unwrap()]);
    let text = std::fs::read_to_string(base.join("manifest.json")).unwrap();
    assert!(text.contains("\"encoder_sha256\": null"));
    // A null field's key renamed (it reads back as the same missing value), spacing, a key added.
    for edited in [
        text.replace("\"encoder_sha256\": null", "\"encoder_sha257\": null"),
        text.replace("\"completed_episodes\": 1", "\"completed_episodes\":  1"),
        text.replacen('{', "{\n  \"note\": \"hello\",", 1),
    ] {
        let work = dir.join("work");
        let _ = std::fs::remove_dir_all(&work);
        common::copy_dir(&base, &work);
        std::fs::write(work.join("manifest.json"), edited).unwrap();
        let o = vsn(&["verify", work.to_str().unwrap()]);
        let text = String::from_utf8_lossy(&o.stdout).into_owned() + &String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(1), "{text}");
        assert!(text.contains("manifest.json") && text.contains("changed after vsn wrote it"), "{text}");
    }
    let _ = std::fs::remove_dir_all(&dir);
}
