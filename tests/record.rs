//! Recording, replay, diff, goldens, interrupted runs and damaged files.

mod common;

use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};

use vsn::record::{Manifest, episode_file, read_episodes, read_mcap_steps, read_steps};
use vsn::render::{Image, ImageCompression};
use vsn::task::{Maze, Task};

fn vsn(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_vsn")).args(args).output().expect("vsn runs")
}

fn tmp(name: &str) -> PathBuf {
    let dir = common::scratch().join(format!("vsn-record-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    dir
}

fn record(dir: &Path, extra: &[&str]) -> String {
    let mut args = vec!["record", "--testset", "paper-s3", "--agent", "random", "--seed", "7", "--json", "--out"];
    args.push(dir.to_str().unwrap());
    args.extend_from_slice(extra);
    let o = vsn(&args);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let doc: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    doc["content_hash"].as_str().unwrap().to_string()
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).to_string()
}

#[test]
fn record_then_replay_verifies_and_threads_do_not_matter() {
    let (a, b) = (tmp("a"), tmp("b"));
    let ha = record(&a, &["--episodes", "3", "--observe", "32x24", "--images", "--threads", "1"]);
    let hb = record(&b, &["--episodes", "3", "--observe", "32x24", "--images", "--threads", "4"]);
    assert_eq!(ha, hb, "content hash with 1 and 4 threads");
    let o = vsn(&["replay", a.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    assert!(String::from_utf8_lossy(&o.stdout).contains("all match"));
    let o = vsn(&["replay", a.to_str().unwrap(), "--diff", b.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(0));
    // The tables and the log hold every step, with images.
    let steps = read_steps(&episode_file(&a, "steps", 1)).unwrap();
    assert!(steps.iter().all(|s| s.image_png.as_ref().is_some_and(|p| p.starts_with(b"\x89PNG"))));
    let episodes = read_episodes(&episode_file(&a, "episodes", 1)).unwrap();
    assert_eq!(episodes[0].length as usize + 1, steps.len());
    let (mcap_steps, ended) = read_mcap_steps(&a.join("run.mcap")).unwrap();
    assert_eq!(ended, vec![0, 1, 2]);
    assert_eq!(mcap_steps.iter().filter(|s| s["episode_index"] == 1).count(), steps.len());
    let manifest = Manifest::<vsn::record::RunConfig>::load(&a.join("manifest.json")).unwrap();
    assert_eq!(manifest.derived_seeds.len(), 3);
    assert_eq!(manifest.content_hash.as_deref(), Some(ha.as_str()));
}

/// Recording on 1 and 2 threads writes the same files: every table byte for byte, the same
/// manifest but for its wall-clock `created_at` (and the sums that cover it), logs with the same
/// messages; in parts with images and in the one-file-per-episode layout.
#[test]
fn recordings_on_one_and_two_threads_hold_the_same_bytes() {
    let layouts: [(&str, &[&str]); 2] = [
        ("parts", &["--mazes", "vsn-s3", "--episodes-per-file", "3"]),
        ("files", &["--testset", "paper-s3", "--agent", "random", "--seed", "3"]),
    ];
    for (name, layout) in layouts {
        let dirs = [tmp(&format!("{name}-1")), tmp(&format!("{name}-2"))];
        for (dir, threads) in dirs.iter().zip(["1", "2"]) {
            let mut args = vec!["record", "--episodes", "7", "--observe", "48x36", "--images", "--threads", threads];
            args.extend_from_slice(layout);
            args.extend(["--out", dir.to_str().unwrap()]);
            let o = vsn(&args);
            assert!(o.status.success(), "{}", stderr(&o));
        }
        common::assert_same_run(&dirs[0], &dirs[1]);
        let o = vsn(&["verify", dirs[1].to_str().unwrap()]);
        assert_eq!(o.status.code(), Some(0), "{}", String::from_utf8_lossy(&o.stdout));
    }
}

/// Every PNG level stores lossless frames that verify and replay, names itself in the manifest,
/// and a manifest without a level (a run recorded before it was a setting) means `balanced`.
#[test]
fn image_compression_levels_are_recorded_and_replayed() {
    let mut sizes = Vec::new();
    for level in ["fast", "balanced", "small"] {
        let dir = tmp(&format!("level-{level}"));
        record(&dir, &["--episodes", "2", "--observe", "64x48", "--images", "--image-compression", level]);
        let manifest = Manifest::<vsn::record::RunConfig>::load(&dir.join("manifest.json")).unwrap();
        assert_eq!(manifest.config.image_compression.map(|c| c.name()), Some(level));
        for cmd in ["verify", "replay"] {
            let o = vsn(&[cmd, dir.to_str().unwrap()]);
            assert_eq!(o.status.code(), Some(0), "{level} {cmd}: {}", String::from_utf8_lossy(&o.stdout));
        }
        let steps = read_steps(&episode_file(&dir, "steps", 0)).unwrap();
        sizes.push(steps.iter().map(|s| s.image_png.as_ref().unwrap().len()).sum::<usize>());
    }
    assert!(sizes[0] > sizes[1] && sizes[1] >= sizes[2], "PNG bytes by level: {sizes:?}");
    let no_images = tmp("level-none");
    record(&no_images, &["--episodes", "1", "--observe", "64x48"]);
    let text = std::fs::read_to_string(no_images.join("manifest.json")).unwrap();
    assert!(!text.contains("image_compression"), "a run without images names no level");
    let mut old: serde_json::Value = serde_json::to_value(
        Manifest::<vsn::record::RunConfig>::load(&no_images.join("manifest.json")).unwrap().config,
    )
    .unwrap();
    old["images"] = true.into();
    let old: vsn::record::RunConfig = serde_json::from_value(old).unwrap();
    assert_eq!(vsn::task::RunSettings::png_compression(&old), vsn::render::ImageCompression::Balanced);
    let o = vsn(&["record", "--episodes", "1", "--images", "--image-compression", "huge", "--out", "/tmp/x"]);
    common::assert_one_line_error(&o, &["--image-compression", "'huge'", "fast, balanced, small"]);
}

/// A frame seen again in an episode is stored with the bytes of its first showing, which are
/// exactly its pixels' PNG at the run's level: every stored PNG decodes to its row's
/// observation hash and encodes back to itself (the episodes repeat views, so repeats are met).
#[test]
fn each_stored_frame_is_its_own_pixels_png_at_the_runs_level() {
    for level in [ImageCompression::Fast, ImageCompression::Balanced] {
        let dir = tmp(&format!("png-of-pixels-{}", level.name()));
        record(&dir, &["--episodes", "2", "--observe", "64x48", "--images", "--image-compression", level.name()]);
        for k in 0..2 {
            let steps = read_steps(&episode_file(&dir, "steps", k)).unwrap();
            let distinct: std::collections::BTreeSet<_> = steps.iter().map(|s| s.observation_hash).collect();
            assert!(distinct.len() < steps.len(), "episode {k} sees a view again");
            for s in &steps {
                let png = s.image_png.as_ref().unwrap();
                let image = Image::from_png(png).unwrap();
                assert_eq!(Some(image.sha256()), s.observation_hash, "step {}", s.index);
                assert_eq!(&image.to_png_with(level).unwrap(), png, "step {} at {}", s.index, level.name());
            }
        }
    }
}

/// `vsn verify --no-decode` leaves the images encoded but still hashes every byte: an intact run
/// passes, saying its images were not decoded, and a damaged steps table is found as without the option.
#[test]
fn verify_without_decoding_still_checks_every_byte() {
    let dir = tmp("no-decode");
    record(&dir, &["--episodes", "2", "--observe", "64x48", "--images"]);
    let images = |extra: &[&str]| {
        let mut args = vec!["verify", dir.to_str().unwrap(), "--json"];
        args.extend_from_slice(extra);
        let o = vsn(&args);
        let doc: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
        (o.status.code(), doc["report"]["images"].as_u64(), doc["report"]["images_decoded"].as_bool())
    };
    let steps: usize = (0..2).map(|k| read_steps(&episode_file(&dir, "steps", k)).unwrap().len()).sum();
    assert_eq!(images(&[]), (Some(0), Some(steps as u64), Some(true)));
    assert_eq!(images(&["--no-decode"]), (Some(0), Some(steps as u64), Some(false)));
    let table = episode_file(&dir, "steps", 1);
    let mut bytes = std::fs::read(&table).unwrap();
    let middle = bytes.len() / 2;
    bytes[middle] ^= 0x40;
    std::fs::write(&table, bytes).unwrap();
    for extra in [&[][..], &["--no-decode"]] {
        let mut args = vec!["verify", dir.to_str().unwrap()];
        args.extend_from_slice(extra);
        let o = vsn(&args);
        let text = String::from_utf8_lossy(&o.stdout);
        assert_eq!(o.status.code(), Some(1), "{extra:?}: {text}");
        assert!(text.contains("steps/episode-000001.parquet"), "{extra:?}: {text}");
    }
}

#[test]
fn a_flipped_action_is_named_by_diff_and_replay() {
    let (orig, copy) = (tmp("orig"), tmp("copy"));
    record(&orig, &["--episodes", "3", "--no-observe"]);
    record(&copy, &["--episodes", "3", "--no-observe"]);
    let (mut steps, row) = {
        let s = read_steps(&episode_file(&copy, "steps", 1)).unwrap();
        let r = read_episodes(&episode_file(&copy, "episodes", 1)).unwrap().remove(0);
        (s, r)
    };
    steps[17].action = steps[17].action.map(|a| (a + 1) % 3);
    Maze::write_steps(&episode_file(&copy, "steps", 1), &steps).unwrap();
    Maze::write_episodes(&episode_file(&copy, "episodes", 1), &[row]).unwrap();
    // The rewritten file no longer has its recorded checksum: verification stops both commands.
    for args in [
        vec!["replay", copy.to_str().unwrap()],
        vec!["replay", orig.to_str().unwrap(), "--diff", copy.to_str().unwrap()],
    ] {
        let o = vsn(&args);
        assert_eq!(o.status.code(), Some(1));
        let text = String::from_utf8_lossy(&o.stdout);
        assert!(text.contains("DAMAGED") && text.contains("steps/episode-000001.parquet"), "{text}");
    }
    // Past the integrity check, the difference itself is found and named.
    let o = vsn(&["replay", orig.to_str().unwrap(), "--diff", copy.to_str().unwrap(), "--json", "--no-verify"]);
    assert_eq!(o.status.code(), Some(1));
    let doc: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let ep1 = &doc["episodes"][1];
    assert_eq!(ep1["episode"], 1);
    assert_eq!(ep1["divergence"]["step"], 17);
    assert_eq!(ep1["divergence"]["field"], "action");
    assert_eq!(doc["episodes"][0]["verdict"], "same");
    let o = vsn(&["replay", copy.to_str().unwrap(), "--no-verify"]);
    assert_eq!(o.status.code(), Some(1));
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(
        text.contains("episode 1 step 17: action expected 1 got") || text.contains("episode 1 step 17: action"),
        "{text}"
    );
    assert!(!text.contains("Some("), "values are printed plainly: {text}");
}

#[test]
fn a_replay_compares_every_stored_image_with_the_frame_it_renders() {
    // vsn replay's integrity pass leaves the images encoded: its own comparison of each
    // re-encoded frame with the stored bytes is what finds an image that is not its step's.
    let copy = tmp("swapped-image");
    record(&copy, &["--episodes", "3", "--observe", "24x18", "--images"]);
    let mut steps = read_steps(&episode_file(&copy, "steps", 1)).unwrap();
    let row = read_episodes(&episode_file(&copy, "episodes", 1)).unwrap().remove(0);
    // Step 5's image replaced by the next view that differs from it.
    let other = (6..steps.len()).find(|&j| steps[j].observation_hash != steps[5].observation_hash).unwrap();
    steps[5].image_png = steps[other].image_png.clone();
    Maze::write_steps(&episode_file(&copy, "steps", 1), &steps).unwrap();
    Maze::write_episodes(&episode_file(&copy, "episodes", 1), &[row]).unwrap();
    let o = vsn(&["replay", copy.to_str().unwrap(), "--no-verify"]);
    assert_eq!(o.status.code(), Some(1));
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(text.contains("episode 1 step 5: observation.image"), "{text}");
}

#[test]
fn fresh_recordings_match_the_goldens() {
    let root = env!("CARGO_MANIFEST_DIR");
    for (name, extra) in [
        ("random-paper-s3", vec!["--testset", "paper-s3", "--no-observe"]),
        ("random-paper-s5", vec!["--testset", "paper-s5", "--no-observe"]),
        ("random-paper-s3-images", vec!["--testset", "paper-s3", "--episodes", "3", "--observe", "80x60", "--images"]),
    ] {
        let dir = tmp(name);
        let mut args = vec!["record", "--agent", "random", "--seed", "0", "--out", dir.to_str().unwrap()];
        args.extend(extra);
        assert!(vsn(&args).status.success());
        let golden = format!("{root}/goldens/{name}.json");
        let o = vsn(&["replay", dir.to_str().unwrap(), "--diff", &golden]);
        assert_eq!(o.status.code(), Some(0), "{name}: {}", String::from_utf8_lossy(&o.stdout));
    }
}

#[test]
fn a_killed_recording_keeps_completed_episodes_and_resumes_to_the_same_hash() {
    let (whole, cut) = (tmp("whole"), tmp("cut"));
    let args = ["--episodes", "8", "--observe", "80x60", "--images"];
    let expected = record(&whole, &args);
    let mut child = Command::new(env!("CARGO_BIN_EXE_vsn"))
        .args(["record", "--testset", "paper-s3", "--seed", "7", "--threads", "1", "--out", cut.to_str().unwrap()])
        .args(args)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let done = |d: &Path| {
        std::fs::read_dir(d.join("episodes")).map_or(0, |r| {
            r.filter_map(Result::ok).filter(|e| e.path().extension().is_some_and(|x| x == "parquet")).count()
        })
    };
    let start = std::time::Instant::now();
    while done(&cut) < 2 && start.elapsed() < std::time::Duration::from_secs(120) {
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    child.kill().unwrap(); // SIGKILL
    child.wait().unwrap();
    // The manifest counts an episode once both its Parquet files and its MCAP chunk are written.
    let committed = Manifest::<vsn::record::RunConfig>::load(&cut.join("manifest.json")).unwrap().completed_episodes;
    let completed = done(&cut);
    assert!(
        (2..8).contains(&completed) && committed + 1 >= completed,
        "killed half-way ({committed}/{completed} of 8)"
    );
    // Every complete file reads; partial ones are only ever *.tmp.
    for k in 0..completed {
        assert!(!read_steps(&episode_file(&cut, "steps", k)).unwrap().is_empty());
    }
    let (_, ended) = read_mcap_steps(&cut.join("run.mcap")).unwrap();
    assert!(ended.iter().copied().eq(0..ended.len() as i64), "{ended:?}");
    assert!(ended.len() >= committed, "the MCAP log holds every committed episode ({ended:?}, {committed})");
    // Intact so far, but incomplete: its own exit status, from verify and from replay.
    for cmd in ["verify", "replay"] {
        let o = vsn(&[cmd, cut.to_str().unwrap()]);
        let text = String::from_utf8_lossy(&o.stdout);
        assert_eq!(o.status.code(), Some(3), "{cmd}: {text}{}", stderr(&o));
        assert!(text.contains(&format!("incomplete: {committed} of 8")), "{cmd}: {text}");
    }
    let o = vsn(&["record", "--resume", cut.to_str().unwrap(), "--json"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let doc: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(doc["content_hash"].as_str().unwrap(), expected);
    let (_, ended) = read_mcap_steps(&cut.join("run.mcap")).unwrap();
    assert_eq!(ended, (0..8).collect::<Vec<i64>>());
    assert_eq!(vsn(&["replay", cut.to_str().unwrap(), "--diff", whole.to_str().unwrap()]).status.code(), Some(0));
}

fn assert_input_error(args: &[&str], needles: &[&str]) {
    common::assert_one_line_error(&vsn(args), needles);
}

#[test]
fn damaged_runs_are_one_line_errors() {
    let dir = tmp("damaged");
    record(&dir, &["--episodes", "2", "--no-observe"]);
    let d = dir.to_str().unwrap();
    // Truncated Parquet file.
    let f = episode_file(&dir, "steps", 1);
    let bytes = std::fs::read(&f).unwrap();
    std::fs::write(&f, &bytes[..bytes.len() / 2]).unwrap();
    let o = vsn(&["replay", d]);
    assert_eq!(o.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&o.stdout).contains("steps/episode-000001.parquet: truncated"));
    assert_input_error(&["replay", d, "--no-verify"], &["episode-000001.parquet", "Parquet"]);
    // Missing file.
    std::fs::remove_file(&f).unwrap();
    assert!(String::from_utf8_lossy(&vsn(&["verify", d]).stdout).contains("steps/episode-000001.parquet: missing"));
    assert_input_error(&["replay", d, "--no-verify"], &["episode-000001.parquet"]);
    // A manifest from another version, then a corrupt one.
    let m = dir.join("manifest.json");
    let text = std::fs::read_to_string(&m).unwrap();
    std::fs::write(&m, text.replace("vsn.manifest/2", "vsn.manifest/0")).unwrap();
    assert_input_error(&["replay", d], &["manifest.json", "vsn.manifest/0", "not supported"]);
    std::fs::write(&m, "{ not json").unwrap();
    assert_input_error(&["replay", d], &["manifest.json", "not valid JSON"]);
    assert_input_error(&["replay", "/nonexistent/run"], &["not a run: /nonexistent/run does not exist"]);
    let empty = tmp("empty");
    std::fs::create_dir_all(&empty).unwrap();
    assert_input_error(&["verify", empty.to_str().unwrap()], &["not a run", "holds no manifest.json"]);
    // Recording over an existing run, and a golden file that is not one.
    let again = tmp("again");
    record(&again, &["--episodes", "1", "--no-observe"]);
    let o = vsn(&["record", "--episodes", "1", "--no-observe", "--out", again.to_str().unwrap()]);
    common::assert_one_line_error(&o, &[&format!("{}: already holds a run", again.display()), "--resume"]);
    assert!(!String::from_utf8_lossy(&o.stderr).contains("run configuration"), "not a configuration error");
    let bad = again.join("bad.json");
    std::fs::write(&bad, "[1, 2]").unwrap();
    assert_input_error(&["replay", again.to_str().unwrap(), "--diff", bad.to_str().unwrap()], &["bad.json", "golden"]);
    assert_input_error(&["record", "--episodes", "0", "--out", "/tmp/x"], &["--episodes", "1 to 100"]);
}

#[test]
fn resuming_a_damaged_complete_run_reports_the_damage() {
    let dir = tmp("resume-damaged");
    record(&dir, &["--episodes", "2", "--no-observe"]);
    let d = dir.to_str().unwrap();
    let o = vsn(&["record", "--resume", d]);
    assert_eq!(o.status.code(), Some(0), "a complete run: nothing to do, no error: {}", stderr(&o));
    assert!(String::from_utf8_lossy(&o.stdout).contains("is complete (2 of 2 episodes); nothing to resume"));
    let f = episode_file(&dir, "steps", 1);
    let bytes = std::fs::read(&f).unwrap();
    std::fs::write(&f, &bytes[..bytes.len() / 2]).unwrap();
    let o = vsn(&["record", "--resume", d]);
    common::assert_damaged_run_error(&o, &["is damaged", "steps/episode-000001.parquet", "vsn verify"]);
    assert!(!stderr(&o).contains("nothing to resume"), "{}", stderr(&o));
}

#[test]
fn a_truncated_or_garbage_mcap_file_is_handled() {
    let dir = tmp("mcap");
    record(&dir, &["--episodes", "3", "--no-observe"]);
    let path = dir.join("run.mcap");
    let bytes = std::fs::read(&path).unwrap();
    let (all, ended) = read_mcap_steps(&path).unwrap();
    assert_eq!(ended, vec![0, 1, 2]);
    std::fs::write(&path, &bytes[..bytes.len() * 2 / 3]).unwrap();
    let (partial, ended) = read_mcap_steps(&path).unwrap();
    assert!(partial.len() < all.len() && !ended.is_empty(), "the chunks before the cut are read");
    assert_eq!(partial[..], all[..partial.len()]);
    std::fs::write(&path, b"definitely not mcap").unwrap();
    assert!(read_mcap_steps(&path).unwrap_err().to_string().contains("run.mcap"));
}

/// What a new user hit first: overwriting a run's files, stub runs left by a failed start,
/// flags silently ignored by --resume, relative model paths, unbounded threads, flags that do
/// nothing.
#[test]
fn new_user_pitfalls_are_refused_with_one_line_errors() {
    common::onnx_runtime();
    let run = tmp("pitfalls");
    record(&run, &["--episodes", "1", "--no-observe"]);
    let r = run.to_str().unwrap();
    let manifest = format!("{r}/manifest.json");
    assert_input_error(&["golden", r, "--out", &manifest], &["inside the run directory"]);
    assert!(
        Manifest::<vsn::record::RunConfig>::load(&run.join("manifest.json")).is_ok(),
        "the run's manifest is untouched"
    );
    let golden = tmp("pitfalls.json");
    let g = golden.to_str().unwrap();
    assert!(vsn(&["golden", r, "--out", g]).status.success());
    assert_input_error(&["golden", r, "--out", g], &["already exists", "--force"]);
    assert!(vsn(&["golden", r, "--out", g, "--force"]).status.success());
    // A golden is never made from a damaged run (a flipped byte, an edited seed) unless asked.
    let damaged = tmp("pitfalls-damaged");
    common::copy_dir(&run, &damaged);
    let steps = damaged.join("steps/episode-000000.parquet");
    let mut bytes = std::fs::read(&steps).unwrap();
    let middle = bytes.len() / 2;
    bytes[middle] ^= 0x10;
    std::fs::write(&steps, bytes).unwrap();
    let fresh = tmp("pitfalls-damaged.json");
    let o = vsn(&["golden", damaged.to_str().unwrap(), "--out", fresh.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(1), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(String::from_utf8_lossy(&o.stdout).contains("episode-000000.parquet"));
    assert!(!fresh.exists(), "no golden from a damaged run");
    let o = vsn(&["golden", damaged.to_str().unwrap(), "--out", fresh.to_str().unwrap(), "--no-verify"]);
    assert!(o.status.success() && fresh.exists(), "--no-verify writes it anyway");
    let edited = tmp("pitfalls-edited");
    common::copy_dir(&run, &edited);
    let mut doc: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(run.join("manifest.json")).unwrap()).unwrap();
    doc["config"]["seed"] = serde_json::json!(doc["config"]["seed"].as_u64().unwrap() + 1);
    std::fs::write(edited.join("manifest.json"), serde_json::to_string_pretty(&doc).unwrap()).unwrap();
    let o = vsn(&["golden", edited.to_str().unwrap(), "--out", tmp("pitfalls-edited.json").to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(1), "an edited manifest: {}", String::from_utf8_lossy(&o.stdout));
    // A failed start leaves nothing behind, so a retry is not blocked.
    let stub = tmp("stub");
    let bad_model = concat!(env!("CARGO_MANIFEST_DIR"), "/fixtures/encoder_bad_shape.onnx");
    assert_input_error(
        &["record", "--episodes", "1", "--encoder", bad_model, "--out", stub.to_str().unwrap()],
        &["encoder_bad_shape.onnx", "accepted"],
    );
    assert!(!stub.exists(), "no stub run is left");
    assert_input_error(
        &["record", "--episodes", "1", "--encoder", "missing.onnx", "--out", stub.to_str().unwrap()],
        &["missing.onnx"],
    );
    assert!(!stub.exists());
    // --resume keeps the manifest's configuration: conflicting flags are refused.
    assert_input_error(&["record", "--resume", r, "--seed", "3"], &["--resume", "seed", "recorded with 7"]);
    assert_input_error(&["record", "--resume", r, "--episodes", "50"], &["--resume", "episodes"]);
    // Bounds and flags that would do nothing.
    assert_input_error(&["eval", "--testset", "paper-s3", "--threads", "100000"], &["--threads", "1 to 512"]);
    assert_input_error(&["bench", "--steps", "0"], &["--steps", "at least 1"]);
    assert_input_error(&["render", "--maze", "0", "--pose", "40,1,0", "--hash"], &["outside the maze"]);
    let o = vsn(&["eval", "--testset", "paper-s3", "--per-episode"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("--json"));
    let _ = std::fs::remove_file(&golden);
}

/// A model given by a relative path is stored by its absolute path, so the run replays from
/// any directory.
#[test]
fn relative_model_paths_replay_from_anywhere() {
    common::onnx_runtime();
    let run = tmp("relative");
    let o = Command::new(env!("CARGO_BIN_EXE_vsn"))
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .args(["record", "--episodes", "1", "--max-steps", "10", "--observe", "24x18", "--encoder"])
        .args(["fixtures/encoder_tiny.onnx", "--out", run.to_str().unwrap()])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", stderr(&o));
    let manifest = Manifest::<vsn::record::RunConfig>::load(&run.join("manifest.json")).unwrap();
    let stored = manifest.config.encoder.unwrap();
    assert!(Path::new(&stored).is_absolute() && stored.ends_with("fixtures/encoder_tiny.onnx"), "{stored}");
    let o = Command::new(env!("CARGO_BIN_EXE_vsn"))
        .current_dir(common::scratch())
        .args(["replay", run.to_str().unwrap()])
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(0), "{}{}", String::from_utf8_lossy(&o.stdout), stderr(&o));
}

/// Runs `vsn ARGS --out RUN`, sends it SIGINT once 3 episodes are committed, and checks that it
/// exits 130 saying how many episodes are committed (what the manifest then holds) and how to
/// continue, and that the run is intact but incomplete.
fn interrupt_after_three_episodes(args: &[&str], run: &Path) {
    let mut child = Command::new(env!("CARGO_BIN_EXE_vsn"))
        .args(args)
        .arg("--out")
        .arg(run)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    while Manifest::<vsn::record::RunConfig>::load(&run.join("manifest.json"))
        .map_or(true, |m| m.completed_episodes < 3)
    {
        assert!(child.try_wait().unwrap().is_none(), "{args:?} ended before it could be interrupted");
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    let kill = Command::new("kill").args(["-INT", &child.id().to_string()]).status().unwrap();
    assert!(kill.success());
    let o = child.wait_with_output().unwrap();
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(130), "{args:?}: {err}");
    let committed = Manifest::<vsn::record::RunConfig>::load(&run.join("manifest.json")).unwrap().completed_episodes;
    assert!(committed < 100, "interrupted before the end");
    let said = format!("interrupted: {committed} of 100 episodes committed to {}", run.display());
    assert!(err.trim_end().ends_with(&format!("continue with vsn record --resume {}", run.display())), "{err}");
    assert!(err.contains(&said), "{err}");
    assert_eq!(vsn(&["verify", run.to_str().unwrap()]).status.code(), Some(3), "intact, incomplete");
}

/// Ctrl-C (SIGINT) during `vsn record` or `vsn eval --out` says how many episodes are committed
/// and how to go on, exits 130, and the run continues with `--resume` to the run recorded in one go.
#[test]
fn an_interrupted_recording_says_what_it_committed_and_resumes() {
    let evaluation = tmp("interrupted-eval");
    interrupt_after_three_episodes(&["eval", "--testset", "paper-s3", "--observe", "224x224"], &evaluation);
    let run = tmp("interrupted");
    interrupt_after_three_episodes(
        &["record", "--testset", "paper-s3", "--agent", "random", "--seed", "7", "--images"],
        &run,
    );
    let o = vsn(&["record", "--resume", run.to_str().unwrap(), "--json"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let resumed: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let whole = tmp("uninterrupted");
    assert_eq!(resumed["content_hash"].as_str().unwrap(), record(&whole, &["--images"]));
}

/// `vsn verify`, the exports and `vsn report` show their progress on a terminal (episodes
/// checked, then written), as record and replay do, and print their verdict alone in a pipe or
/// with `--json`.
/// The terminal is a pseudo-terminal from util-linux's `script`.
#[test]
fn verify_exports_and_reports_show_progress_on_a_terminal_only() {
    let dir = tmp("progress");
    record(&dir, &["--episodes", "4", "--observe", "32x24", "--images"]);
    let on_terminal = |args: &str| {
        let command = format!("{} {args}", env!("CARGO_BIN_EXE_vsn"));
        let o = Command::new("script").args(["-qefc", &command, "/dev/null"]).env_remove("CI").output().unwrap();
        let shown = String::from_utf8_lossy(&o.stdout).to_string();
        assert!(o.status.success(), "{shown}");
        shown
    };
    let shown = on_terminal(&format!("verify {}", dir.display()));
    assert!(shown.contains("verify [") && shown.contains("/4") && shown.contains("4 episodes"), "{shown}");
    let exported = dir.with_extension("lerobot");
    let shown = on_terminal(&format!("export lerobot {} --out {}", dir.display(), exported.display()));
    assert!(shown.contains("export lerobot [") && shown.contains("/8") && shown.contains("4 episodes"), "{shown}");
    let report = dir.with_extension("report");
    let shown = on_terminal(&format!("report {} --out {}", dir.display(), report.display()));
    assert!(shown.contains("report [") && shown.contains("/8") && shown.contains("1 run(s)"), "{shown}");
    let piped = exported.with_extension("piped");
    for args in [
        &["verify", dir.to_str().unwrap()][..],
        &["verify", "--json", dir.to_str().unwrap()],
        &["export", "lerobot", dir.to_str().unwrap(), "--out", piped.to_str().unwrap()],
        &["report", dir.to_str().unwrap(), "--out", dir.with_extension("piped-report").to_str().unwrap()],
    ] {
        let o = Command::new(env!("CARGO_BIN_EXE_vsn")).args(args).env_remove("CI").output().unwrap();
        assert!(o.status.success() && o.stderr.is_empty(), "{}", stderr(&o));
    }
}
