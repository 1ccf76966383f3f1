//! House runs through the one pipeline (`vsn record --testset house-...`, `vsn eval --out`): the
//! same bytes on any thread count, sharded and merged, interrupted and resumed (Ctrl-C says
//! exactly what is committed); their MCAP log holds every step, pose and image of the tables;
//! streams of fresh houses in parts; the goldens reproduce; a house run of the earlier format
//! is refused by name; damage and bad input are named.

mod common;

use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};

use vsn::record::{Manifest, Run, read_committed};
use vsn::render::Image;
use vsn::task::house::HouseRunConfig;

fn vsn(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_vsn")).args(args).output().unwrap()
}

fn tmp(name: &str) -> PathBuf {
    let dir = common::scratch().join(format!("vsn-house-record-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// Runs `vsn ARGS` and requires success.
fn ok(args: &[&str]) -> Output {
    let o = vsn(args);
    assert!(o.status.success(), "{args:?}: {}", stderr(&o));
    o
}

fn manifest(dir: &Path) -> Manifest<HouseRunConfig> {
    Manifest::<HouseRunConfig>::load(&dir.join("manifest.json")).unwrap()
}

const TASK: [&str; 8] = ["--testset", "house-chair", "--max-steps", "30", "--observe", "24x24", "--episodes", "12"];

fn record(out: &Path, extra: &[&str]) {
    ok(&[&["record"][..], &TASK, extra, &["--out", s(out)]].concat());
}

#[test]
fn house_runs_are_the_same_on_any_thread_count_and_sharded_then_merged() {
    let dir = tmp("bytes");
    let (one, two) = (dir.join("one"), dir.join("two"));
    record(&one, &["--threads", "1"]);
    let m = manifest(&one);
    assert!(m.content_hash.is_some() && m.completed_episodes == 12);
    assert_eq!(m.task.as_deref(), Some("house"));
    for name in ["manifest.json", "run.mcap", "steps/episode-000011.parquet", "episodes/episode-000011.parquet"] {
        assert!(one.join(name).is_file(), "{name}");
    }
    record(&two, &["--threads", "2"]);
    common::assert_same_run(&one, &two);
    // Three shards, merged in any order, are the run one machine records.
    let shards: Vec<PathBuf> = (0..3).map(|k| dir.join(format!("shard{k}"))).collect();
    for (k, shard) in shards.iter().enumerate() {
        record(shard, &["--shard", &format!("{k}/3")]);
        assert_eq!(manifest(shard).completed_episodes, 4);
    }
    let merged = dir.join("merged");
    ok(&["merge", s(&shards[2]), s(&shards[0]), s(&shards[1]), "--out", s(&merged)]);
    common::assert_same_run(&one, &merged);
    ok(&["replay", s(&merged), "--diff", s(&one)]);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn an_interrupted_house_recording_says_exactly_what_it_committed_and_resumes() {
    let dir = tmp("interrupt");
    let (whole, cut) = (dir.join("whole"), dir.join("cut"));
    let task = ["record", "--testset", "house-chair", "--observe", "64x64", "--episodes", "16", "--seed", "5"];
    ok(&[&task[..], &["--out", s(&whole)]].concat());
    let mut child = Command::new(env!("CARGO_BIN_EXE_vsn"))
        .args(task)
        .args(["--threads", "1", "--out", s(&cut)])
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let committed =
        |d: &Path| Manifest::<HouseRunConfig>::load(&d.join("manifest.json")).map_or(0, |m| m.completed_episodes);
    while committed(&cut) < 2 {
        assert!(child.try_wait().unwrap().is_none(), "ended before it could be interrupted");
        std::thread::sleep(std::time::Duration::from_millis(10));
    }
    assert!(Command::new("kill").args(["-INT", &child.id().to_string()]).status().unwrap().success());
    let o = child.wait_with_output().unwrap();
    assert_eq!(o.status.code(), Some(130), "{}", stderr(&o));
    // What the handler said is what stays committed: it held off every manifest write.
    let kept = committed(&cut);
    assert!(kept < 16, "interrupted before the end");
    let said = format!("interrupted: {kept} of 16 episodes committed to {}", cut.display());
    assert!(stderr(&o).contains(&said), "{}", stderr(&o));
    for cmd in ["verify", "replay"] {
        let o = vsn(&[cmd, s(&cut)]);
        assert_eq!(o.status.code(), Some(3), "{cmd}: intact, incomplete: {}", stderr(&o));
        assert!(String::from_utf8_lossy(&o.stdout).contains(&format!("incomplete: {kept} of 16 episodes")), "{cmd}");
    }
    ok(&["record", "--resume", s(&cut), "--threads", "2"]);
    common::assert_same_run(&whole, &cut);
    // Resuming a complete run is no error (as `vsn train --resume` of a finished one).
    let o = vsn(&["record", "--resume", s(&cut)]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    assert!(String::from_utf8_lossy(&o.stdout).contains("is complete (16 of 16 episodes); nothing to resume"));
    let _ = std::fs::remove_dir_all(&dir);
}

/// The messages of an MCAP file by topic, in order.
fn messages(path: &Path) -> std::collections::BTreeMap<String, Vec<(u64, Vec<u8>)>> {
    let mut out = std::collections::BTreeMap::<String, Vec<(u64, Vec<u8>)>>::new();
    for (topic, t, data) in common::mcap_messages(&std::fs::read(path).unwrap()) {
        out.entry(topic).or_default().push((t, data));
    }
    out
}

#[test]
fn the_house_log_holds_every_step_pose_and_image_of_the_tables() {
    let dir = tmp("log");
    let run = dir.join("run");
    ok(&["record", "--testset", "house-chair", "--max-steps", "20", "--observe", "32x24", "--images"]
        .into_iter()
        .chain(["--episodes", "4", "--out", s(&run)])
        .collect::<Vec<_>>());
    let opened = Run::<vsn::task::ObjectNav>::open(&run).unwrap();
    let episodes: Vec<_> = read_committed(&run, &opened.manifest).map(Result::unwrap).collect();
    let rows: Vec<_> = episodes.iter().flat_map(|(steps, _)| steps.iter()).collect();
    let log = messages(&run.join("run.mcap"));
    let topics: Vec<&str> = log.keys().map(String::as_str).collect();
    assert_eq!(topics, ["/tf", "/vsn/camera", "/vsn/episode", "/vsn/pose", "/vsn/scene", "/vsn/step"]);
    assert_eq!(log["/vsn/step"].len(), rows.len());
    assert_eq!((log["/vsn/pose"].len(), log["/vsn/camera"].len()), (rows.len(), rows.len()));
    assert_eq!((log["/vsn/episode"].len(), log["/vsn/scene"].len(), log["/tf"].len()), (8, 8, 4));
    let json = |b: &[u8]| serde_json::from_slice::<serde_json::Value>(b).unwrap();
    for (n, (((t, step), (_, image)), row)) in log["/vsn/step"].iter().zip(&log["/vsn/camera"]).zip(&rows).enumerate() {
        let m = json(step);
        assert_eq!(*t, n as u64 * 100_000_000, "log time: the global step index");
        assert_eq!((m["index"].as_u64(), m["episode_index"].as_i64()), (Some(n as u64), Some(row.episode_index)));
        assert_eq!(
            (m["frame_index"].as_i64(), m["x"].as_f64(), m["yaw"].as_f64()),
            (Some(row.frame_index), Some(row.pose[0]), Some(row.pose[2]))
        );
        assert_eq!(
            (m["pitch"].as_f64(), m["dtg"].as_f64(), m["done"].as_bool()),
            (Some(row.pitch), Some(row.dtg), Some(row.done))
        );
        assert_eq!(m["state_hash"].as_str(), Some(vsn::hash::hex(&row.state_hash).as_str()));
        let observed = vsn::hash::hex(&row.observation_hash.unwrap());
        assert_eq!(m["observation_hash"].as_str(), Some(observed.as_str()));
        // The image is the observation itself: its pixels hash to the step's observation hash.
        let png = <vsn::record::CompressedImage as prost::Message>::decode(image.as_slice()).unwrap().data;
        assert_eq!(vsn::hash::hex(&Image::from_png(&png).unwrap().sha256()), observed);
    }
    let ends: Vec<serde_json::Value> =
        log["/vsn/episode"].iter().map(|(_, b)| json(b)).filter(|e| e["event"] == "end").collect();
    for (end, (steps, e)) in ends.iter().zip(&episodes) {
        assert_eq!(end["measures"]["success"].as_bool(), Some(e.success));
        assert_eq!(end["episode_hash"].as_str(), Some(e.episode_hash.as_str()));
        assert_eq!(Some(e.episode_hash.clone()), steps.last().map(|s| vsn::hash::hex(&s.state_hash)));
    }
    let house = json(&log["/vsn/scene"][0].1);
    assert!(house["entities"][0]["cubes"].as_array().unwrap().len() > 20, "walls and furniture");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn house_streams_record_fresh_houses_in_parts_the_same_way_on_any_thread_count_and_in_shards() {
    let dir = tmp("stream");
    let task = ["--mazes", "house-chair", "--max-steps", "40", "--observe", "24x24", "--episodes", "10"];
    let (one, two, merged) = (dir.join("one"), dir.join("two"), dir.join("merged"));
    let parts = ["--episodes-per-file", "4", "--seed", "4"];
    ok(&[&["record", "--threads", "1"][..], &task, &parts, &["--out", s(&one)]].concat());
    ok(&[&["record", "--threads", "2"][..], &task, &parts, &["--out", s(&two)]].concat());
    common::assert_same_run(&one, &two);
    for name in ["steps/part-000002.parquet", "episodes/part-000002.parquet", "log/part-000002.mcap"] {
        assert!(one.join(name).is_file(), "{name}: a stream is stored in parts");
    }
    let shards: Vec<PathBuf> = (0..2).map(|k| dir.join(format!("shard{k}"))).collect();
    for (k, shard) in shards.iter().enumerate() {
        let part = format!("{k}/2");
        ok(&[&["record", "--shard", &part][..], &task, &parts, &["--out", s(shard)]].concat());
    }
    ok(&["merge", s(&shards[1]), s(&shards[0]), "--out", s(&merged)]);
    common::assert_same_run(&one, &merged);
    ok(&["verify", s(&one)]);
    ok(&["replay", s(&one)]);
    let report = dir.join("report");
    ok(&["report", s(&one), "--out", s(&report)]);
    assert!(std::fs::read_to_string(report.join("index.html")).unwrap().contains("<td>house-chair stream</td>"));
    // Episode k is in the stream's house k: fresh houses, none of the test set's.
    use vsn::house::{HouseSet, HouseSetName};
    use vsn::task::house::HouseSource;
    let m = manifest(&one);
    assert!(m.config.stream);
    let set = HouseSet::generate(HouseSetName::Chair);
    assert_eq!(
        HouseSource::capacity_of(HouseSetName::Chair, false),
        set.episodes.len(),
        "a set's size, known without generating it"
    );
    let tests: Vec<String> = set.houses.iter().map(|w| HouseSet::house_hash(&w.house)).collect();
    let stream = HouseSource::new(HouseSetName::Chair, true, 4);
    let rows = vsn::record::read_committed_rows(&one, &m).unwrap();
    for (k, row) in rows.iter().enumerate() {
        let (world, episode) = stream.episode(k).unwrap();
        assert!(!tests.contains(&HouseSet::house_hash(&world.house)), "stream house {k} is a test house");
        assert_eq!(
            (row.house_hash.as_str(), episode.category),
            (HouseSet::house_hash(&world.house).as_str(), vsn::house::Category::Chair)
        );
    }
    // Another seed: another stream; a fingerprint that is not the stream's is named, even in a
    // manifest sealed again.
    let other = HouseSource::new(HouseSetName::Chair, true, 5);
    assert_ne!(other.fingerprint().unwrap(), m.testset_fingerprint);
    let mut forged = m.clone();
    forged.testset_fingerprint = other.fingerprint().unwrap();
    forged.save(&one.join("manifest.json")).unwrap();
    let o = vsn(&["verify", s(&one)]);
    assert_eq!(o.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&o.stdout).contains("testset_fingerprint is not house-chair stream's"), "{o:?}");
    let _ = std::fs::remove_dir_all(&dir);
}

/// The house goldens (`tools/update_goldens.sh house`) are reproduced by fresh recordings, and
/// a recording that differs is named episode by episode and step by step.
/// A `house-one` stream: random starts in its one house, recorded the same on any thread count,
/// verified and replayed; every episode in that house, none a test episode.
#[test]
fn a_house_one_stream_records_random_starts_in_its_house() {
    let dir = tmp("stream-one");
    let task = ["--mazes", "house-one", "--max-steps", "30", "--episodes", "6", "--seed", "2"];
    let (one, two) = (dir.join("one"), dir.join("two"));
    ok(&[&["record", "--threads", "1"][..], &task, &["--out", s(&one)]].concat());
    ok(&[&["record", "--threads", "2"][..], &task, &["--out", s(&two)]].concat());
    common::assert_same_run(&one, &two);
    ok(&["verify", s(&one)]);
    ok(&["replay", s(&one)]);
    use vsn::house::{HouseSet, HouseSetName};
    let set = HouseSet::generate(HouseSetName::One);
    let hash = HouseSet::house_hash(&set.houses[0].house);
    let m = manifest(&one);
    let rows = vsn::record::read_committed_rows(&one, &m).unwrap();
    assert_eq!(rows.len(), 6);
    let stream = vsn::task::house::HouseSource::new(HouseSetName::One, true, 2);
    for (k, row) in rows.iter().enumerate() {
        assert_eq!((row.house, row.house_hash.as_str()), (0, hash.as_str()), "episode {k}");
        let (_, episode) = stream.episode(k).unwrap();
        let is_test = set.episodes.iter().any(|e| e.start == episode.start && e.yaw == episode.yaw);
        assert!(!is_test, "stream episode {k} is a test episode");
    }
}

#[test]
fn fresh_house_recordings_reproduce_their_goldens() {
    let dir = tmp("goldens");
    let root = env!("CARGO_MANIFEST_DIR");
    let goldens: [(&str, &[&str]); 3] = [
        ("random-house-chair", &["--testset", "house-chair"]),
        ("random-house-multi-stop", &["--testset", "house-multi", "--stop", "action"]),
        (
            "random-house-chair-images",
            &["--testset", "house-chair", "--episodes", "3", "--observe", "224x224", "--images"],
        ),
    ];
    for (name, args) in goldens {
        let run = dir.join(name);
        ok(&[&["record", "--agent", "random", "--seed", "0"][..], args, &["--out", s(&run)]].concat());
        let golden = format!("{root}/goldens/{name}.json");
        let o = vsn(&["replay", s(&run), "--diff", &golden]);
        assert_eq!(o.status.code(), Some(0), "{name}: {}", String::from_utf8_lossy(&o.stdout));
        // The golden of the fresh run is the file itself.
        let again = dir.join(format!("{name}.json"));
        ok(&["golden", s(&run), "--out", s(&again)]);
        assert_eq!(std::fs::read(&again).unwrap(), std::fs::read(&golden).unwrap(), "{name}");
    }
    // Another seed: every differing episode named, the first differing step when both are runs.
    let other = dir.join("other");
    ok(&[
        "record",
        "--testset",
        "house-chair",
        "--seed",
        "1",
        "--episodes",
        "3",
        "--observe",
        "224x224",
        "--images",
        "--out",
        s(&other),
    ]);
    let o = vsn(&["replay", s(&other), "--diff", &format!("{root}/goldens/random-house-chair-images.json"), "--json"]);
    assert_eq!(o.status.code(), Some(1));
    let report: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(report["config_differences"], serde_json::json!(["seed: 1 vs 0"]));
    let o = vsn(&["replay", s(&other), "--diff", s(&dir.join("random-house-chair-images")), "--json"]);
    let report: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let first = &report["episodes"][0]["divergence"];
    assert_eq!((first["step"].as_i64(), first["field"].as_str()), (Some(1), Some("action")), "{report}");
    // A maze golden is no house golden.
    let maze = format!("{root}/goldens/random-paper-s3.json");
    common::assert_one_line_error(
        &vsn(&["replay", s(&other), "--diff", &maze]),
        &["random-paper-s3.json", "another task"],
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_house_evaluation_recorded_is_the_run_vsn_record_writes() {
    let dir = tmp("eval");
    let args = ["--testset", "house-chair", "--max-steps", "25", "--seed", "3", "--json", "--per-episode"];
    let (evaluated, recorded) = (dir.join("evaluated"), dir.join("recorded"));
    let plain = ok(&[&["eval"][..], &args].concat()).stdout;
    let with_out = ok(&[&["eval"][..], &args, &["--out", s(&evaluated)]].concat()).stdout;
    assert_eq!(String::from_utf8_lossy(&with_out), String::from_utf8_lossy(&plain));
    ok(&["record", "--testset", "house-chair", "--max-steps", "25", "--seed", "3", "--out", s(&recorded)]);
    common::assert_same_run(&evaluated, &recorded);
    let row: serde_json::Value = serde_json::from_slice(&plain).unwrap();
    let success: Vec<f64> = row["per_episode"]
        .as_array()
        .unwrap()
        .iter()
        .map(|e| f64::from(u8::from(e["success"].as_bool().unwrap())))
        .collect();
    assert_eq!(row["success"]["mean"].as_f64(), Some(success.iter().sum::<f64>() / success.len() as f64));
    // Shards of an evaluation hold the whole's episodes.
    let shard = ok(&[&["eval", "--shard", "1/4"][..], &args].concat()).stdout;
    let shard: serde_json::Value = serde_json::from_slice(&shard).unwrap();
    assert_eq!(shard["per_episode"].as_array().unwrap()[..], row["per_episode"].as_array().unwrap()[25..50]);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_house_run_of_the_earlier_format_is_refused_with_the_command_that_records_it_again() {
    let dir = tmp("earlier");
    std::fs::write(
        dir.join("house.json"),
        r#"{"schema": "vsn-house-run-v2", "testset": "house-multi", "agent": "follower", "seed": 7,
            "config": {"stop": "action", "observation": [64, 64]}, "episode_count": 100, "images": true}"#,
    )
    .unwrap();
    for cmd in ["verify", "replay", "report", "golden"] {
        let mut args = vec![cmd, s(&dir)];
        if cmd != "verify" && cmd != "replay" {
            args.extend(["--out", "/tmp/never"]);
        }
        common::assert_one_line_error(
            &vsn(&args),
            &[
                "house.json",
                "vsn-house-run-v2",
                "vsn record --testset house-multi --agent follower --seed 7 --stop action --observe 64x64 --images --out NEW",
            ],
        );
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn damaged_house_runs_and_bad_house_recordings_are_named() {
    let dir = tmp("damage");
    let run = dir.join("run");
    ok(&["record", "--testset", "house-chair", "--max-steps", "20", "--episodes", "6", "--out", s(&run)]);
    let damaged = |name: &str, damage: &dyn Fn(&Path), needles: &[&str]| {
        let copy = dir.join(name);
        common::copy_dir(&run, &copy);
        damage(&copy);
        for cmd in ["verify", "replay"] {
            let o = vsn(&[cmd, s(&copy)]);
            assert_eq!(o.status.code(), Some(1), "{name}: {cmd}");
            let said = String::from_utf8_lossy(&o.stdout);
            assert!(needles.iter().all(|n| said.contains(n)), "{name}: {cmd}: {said}");
        }
        copy
    };
    let flip = common::flip_middle_byte;
    let flipped = damaged(
        "flipped",
        &|d| flip(&d.join("episodes/episode-000003.parquet")),
        &["episodes/episode-000003.parquet", "SHA-256"],
    );
    let golden = dir.join("flipped.json");
    let o = vsn(&["golden", s(&flipped), "--out", s(&golden)]);
    assert_eq!(o.status.code(), Some(1), "no golden from a damaged house run");
    assert!(String::from_utf8_lossy(&o.stdout).contains("episodes/episode-000003.parquet") && !golden.exists());
    damaged(
        "missing",
        &|d| std::fs::remove_file(d.join("steps/episode-000002.parquet")).unwrap(),
        &["steps/episode-000002.parquet", "missing"],
    );
    damaged("log", &|d| flip(&d.join("run.mcap")), &["run.mcap"]);
    // A log replaced by another run's, its sum written into a manifest sealed again: not the
    // tables' log.
    let other = dir.join("other");
    ok(&[
        "record",
        "--testset",
        "house-chair",
        "--max-steps",
        "20",
        "--episodes",
        "6",
        "--seed",
        "9",
        "--out",
        s(&other),
    ]);
    damaged(
        "forged",
        &|d| {
            std::fs::copy(other.join("run.mcap"), d.join("run.mcap")).unwrap();
            let mut m = manifest(d);
            m.files.insert("run.mcap".into(), manifest(&other).files["run.mcap"].clone());
            m.save(&d.join("manifest.json")).unwrap();
        },
        &["run.mcap", "the log and the steps table disagree"],
    );
    // A damaged run is neither resumed nor merged.
    let shard = dir.join("shard");
    ok(&[
        "record",
        "--testset",
        "house-chair",
        "--max-steps",
        "20",
        "--episodes",
        "6",
        "--shard",
        "0/2",
        "--out",
        s(&shard),
    ]);
    flip(&shard.join("steps/episode-000001.parquet"));
    let out = dir.join("merged");
    common::assert_damaged_run_error(&vsn(&["merge", s(&shard), "--out", s(&out)]), &["damaged", "episode-000001"]);
    assert!(!out.exists(), "nothing is left behind");
    common::assert_one_line_error(&vsn(&["merge", s(&run), "--out", s(&out)]), &["not a shard run"]);
    let half = dir.join("half");
    ok(&[
        "record",
        "--testset",
        "house-chair",
        "--max-steps",
        "20",
        "--episodes",
        "6",
        "--shard",
        "1/2",
        "--out",
        s(&half),
    ]);
    common::assert_one_line_error(&vsn(&["merge", s(&half), "--out", s(&out)]), &["shard 0/2 is missing"]);
    common::assert_one_line_error(
        &vsn(&["merge", s(&half), s(&half), "--out", s(&out)]),
        &["shard 1/2 is given twice"],
    );
    let longer = dir.join("longer");
    ok(&[
        "record",
        "--testset",
        "house-chair",
        "--max-steps",
        "21",
        "--episodes",
        "6",
        "--shard",
        "0/2",
        "--out",
        s(&longer),
    ]);
    common::assert_one_line_error(&vsn(&["merge", s(&longer), s(&half), "--out", s(&out)]), &["another configuration"]);
    // A maze shard is no house shard.
    let maze = dir.join("maze");
    ok(&["record", "--episodes", "4", "--shard", "0/2", "--no-observe", "--out", s(&maze)]);
    common::assert_one_line_error(
        &vsn(&["merge", s(&half), s(&maze), "--out", s(&out)]),
        &["manifest.json", "not a house run's"],
    );
    // Bad recordings: one line, exit 2, nothing written.
    let new = dir.join("new");
    let bad: [(&[&str], &[&str]); 9] = [
        (&["record", "--testset", "house-chair", "--policy", "nope.onnx"], &["--policy", "nope.onnx", "no such file"]),
        (&["record", "--testset", "house-chair", "--reward", "geodesic"], &["--reward is a maze option", "--stop"]),
        (&["record", "--testset", "paper-s3", "--stop", "action"], &["--stop is a house option"]),
        (&["record", "--testset", "house-chair", "--images"], &["--images", "--observe"]),
        (&["record", "--testset", "house-chair", "--episodes", "101"], &["--episodes", "1 to 100"]),
        (&["record", "--testset", "house-chair", "--episodes", "0"], &["--episodes", "1 to 100"]),
        (&["record", "--testset", "house-chair", "--shard", "3/3"], &["--shard", "K/N"]),
        (&["record", "--testset", "house-chair", "--agent", "oracle"], &["--agent", "random, follower"]),
        (&["record", "--testset", "house-chair", "--mode", "sample"], &["--mode", "--checkpoint"]),
    ];
    for (args, needles) in bad {
        common::assert_one_line_error(&vsn(&[args, &["--out", s(&new)]].concat()), needles);
        assert!(!new.exists(), "{args:?}: nothing is written");
    }
    common::assert_one_line_error(
        &vsn(&["record", "--testset", "house-chair", "--out", s(&run)]),
        &["already holds a run"],
    );
    let _ = std::fs::remove_dir_all(&dir);
}
