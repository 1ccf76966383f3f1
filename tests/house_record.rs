//! Recorded house runs in `vsn record`'s layout: committed episode by episode, the same bytes on
//! any thread count, sharded and merged, interrupted and resumed; their MCAP log holds every
//! step, pose and image of the tables; damage and bad input are named.

mod common;

use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};

use vsn::objectnav::{house_run_steps, read_house_manifest};
use vsn::render::Image;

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

const TASK: [&str; 6] = ["--max-steps", "30", "--observe", "24x24", "--episodes", "12"];

fn record(out: &Path, extra: &[&str]) {
    ok(&[&["house", "record"][..], &TASK, extra, &["--out", s(out)]].concat());
}

#[test]
fn house_runs_are_the_same_bytes_on_any_thread_count_sharded_merged_or_resumed() {
    let dir = tmp("bytes");
    let one = dir.join("one");
    record(&one, &["--threads", "1"]);
    let manifest = read_house_manifest(&one).unwrap();
    assert!(manifest.complete() && manifest.episodes.len() == 12);
    for name in ["house.json", "run.mcap", "steps/episode-000011.parquet", "episodes/episode-000011.parquet"] {
        assert!(one.join(name).is_file(), "{name}");
    }
    // `vsn record --testset house-...` records the same run.
    let two = dir.join("two");
    let args = [&["record", "--testset", "house-chair", "--threads", "2"][..], &TASK, &["--out", s(&two)]].concat();
    ok(&args);
    common::assert_same_tree(&one, &two);
    // Three shards, merged in any order, are the run one machine records.
    let shards: Vec<PathBuf> = (0..3).map(|k| dir.join(format!("shard{k}"))).collect();
    for (k, shard) in shards.iter().enumerate() {
        record(shard, &["--shard", &format!("{k}/3")]);
        assert_eq!(read_house_manifest(shard).unwrap().episodes.len(), 4);
    }
    let merged = dir.join("merged");
    ok(&["merge", s(&shards[2]), s(&shards[0]), s(&shards[1]), "--out", s(&merged)]);
    common::assert_same_tree(&one, &merged);
    // An interruption after 5 episodes (episode 5's tables written, the manifest not yet):
    // intact but incomplete, and resumed to the same bytes.
    let cut = dir.join("cut");
    common::copy_dir(&one, &cut);
    let mut doc: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(cut.join("house.json")).unwrap()).unwrap();
    doc["episodes"].as_array_mut().unwrap().truncate(5);
    doc.as_object_mut().unwrap().remove("content_hash");
    let files = doc["files"].as_object_mut().unwrap();
    files.retain(|name, _| name != "run.mcap" && (0..5).any(|k| name.ends_with(&format!("episode-{k:06}.parquet"))));
    std::fs::write(cut.join("house.json"), serde_json::to_string_pretty(&doc).unwrap()).unwrap();
    std::fs::remove_file(cut.join("run.mcap")).unwrap();
    for k in 6..12 {
        for table in ["steps", "episodes"] {
            std::fs::remove_file(cut.join(format!("{table}/episode-{k:06}.parquet"))).unwrap();
        }
    }
    for cmd in ["verify", "replay"] {
        let o = vsn(&[cmd, s(&cut)]);
        assert_eq!(o.status.code(), Some(3), "{cmd}: intact, incomplete: {}", stderr(&o));
        assert!(String::from_utf8_lossy(&o.stdout).contains("incomplete: 5 of 12 episodes"), "{cmd}");
    }
    ok(&["record", "--resume", s(&cut)]);
    common::assert_same_tree(&one, &cut);
    common::assert_one_line_error(&vsn(&["record", "--resume", s(&cut)]), &["complete", "nothing to resume"]);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn an_interrupted_house_recording_says_what_it_committed_and_resumes() {
    let dir = tmp("interrupt");
    let (whole, cut) = (dir.join("whole"), dir.join("cut"));
    let task = ["house", "record", "--observe", "64x64", "--episodes", "16", "--seed", "5"];
    ok(&[&task[..], &["--out", s(&whole)]].concat());
    let mut child = Command::new(env!("CARGO_BIN_EXE_vsn"))
        .args(task)
        .args(["--threads", "1", "--out", s(&cut)])
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    while read_house_manifest(&cut).map_or(true, |m| m.episodes.len() < 2) {
        assert!(child.try_wait().unwrap().is_none(), "ended before it could be interrupted");
        std::thread::sleep(std::time::Duration::from_millis(10));
    }
    assert!(Command::new("kill").args(["-INT", &child.id().to_string()]).status().unwrap().success());
    let o = child.wait_with_output().unwrap();
    assert_eq!(o.status.code(), Some(130), "{}", stderr(&o));
    let committed = read_house_manifest(&cut).unwrap().episodes.len();
    assert!(committed < 16, "interrupted before the end");
    let said = format!("interrupted: {committed} of 16 episodes committed to {}", cut.display());
    assert!(stderr(&o).contains(&said), "{}", stderr(&o));
    assert_eq!(vsn(&["verify", s(&cut)]).status.code(), Some(3), "intact, incomplete");
    ok(&["record", "--resume", s(&cut), "--threads", "2"]);
    common::assert_same_tree(&whole, &cut);
    let _ = std::fs::remove_dir_all(&dir);
}

/// The messages of an MCAP file by topic, in order.
fn messages(path: &Path) -> std::collections::BTreeMap<String, Vec<(u64, Vec<u8>)>> {
    let bytes = std::fs::read(path).unwrap();
    let mut out = std::collections::BTreeMap::<String, Vec<(u64, Vec<u8>)>>::new();
    for m in mcap::MessageStream::new(&bytes).unwrap() {
        let m = m.unwrap();
        out.entry(m.channel.topic.clone()).or_default().push((m.log_time, m.data.to_vec()));
    }
    out
}

#[test]
fn the_house_log_holds_every_step_pose_and_image_of_the_tables() {
    let dir = tmp("log");
    let run = dir.join("run");
    ok(&[
        "house",
        "record",
        "--max-steps",
        "20",
        "--observe",
        "32x24",
        "--images",
        "--episodes",
        "4",
        "--out",
        s(&run),
    ]);
    let manifest = read_house_manifest(&run).unwrap();
    let steps = house_run_steps(&run, &manifest).unwrap();
    let total: usize = steps.values().map(Vec::len).sum();
    let log = messages(&run.join("run.mcap"));
    let topics: Vec<&str> = log.keys().map(String::as_str).collect();
    assert_eq!(topics, ["/tf", "/vsn/camera", "/vsn/episode", "/vsn/house_step", "/vsn/pose", "/vsn/scene"]);
    assert_eq!(log["/vsn/house_step"].len(), total);
    assert_eq!((log["/vsn/pose"].len(), log["/vsn/camera"].len()), (total, total));
    assert_eq!((log["/vsn/episode"].len(), log["/vsn/scene"].len(), log["/tf"].len()), (8, 8, 4));
    let json = |b: &[u8]| serde_json::from_slice::<serde_json::Value>(b).unwrap();
    let rows: Vec<_> = steps.iter().flat_map(|(k, v)| v.iter().map(move |s| (*k, s))).collect();
    for (n, (((t, step), (_, image)), (k, row))) in
        log["/vsn/house_step"].iter().zip(&log["/vsn/camera"]).zip(&rows).enumerate()
    {
        let m = json(step);
        assert_eq!(*t, n as u64 * 100_000_000, "log time: the global step index");
        assert_eq!((m["index"].as_u64(), m["episode"].as_u64()), (Some(n as u64), Some(*k as u64)));
        assert_eq!(
            (m["step"].as_u64(), m["x"].as_f64(), m["yaw"].as_f64()),
            (Some(row.step as u64), Some(row.position[0]), Some(row.yaw))
        );
        assert_eq!(
            (m["pitch"].as_f64(), m["dtg"].as_f64(), m["done"].as_bool()),
            (Some(row.pitch), Some(row.dtg), Some(row.done))
        );
        let observed = vsn::hash::hex(&row.observation_hash.unwrap());
        assert_eq!(m["observation_hash"].as_str(), Some(observed.as_str()));
        // The image is the observation itself: its pixels hash to the step's observation hash.
        use base64::Engine;
        let png = base64::engine::general_purpose::STANDARD.decode(json(image)["data"].as_str().unwrap()).unwrap();
        assert_eq!(vsn::hash::hex(&Image::from_png(&png).unwrap().sha256()), observed);
        if row.done {
            let e = manifest.episodes.iter().find(|e| e.episode == *k).unwrap();
            assert_eq!(
                m["state_hash"].as_str(),
                Some(e.episode_hash.as_str()),
                "the last step's chain: the episode hash"
            );
        }
    }
    let ends: Vec<serde_json::Value> =
        log["/vsn/episode"].iter().map(|(_, b)| json(b)).filter(|e| e["event"] == "end").collect();
    for (end, e) in ends.iter().zip(&manifest.episodes) {
        assert_eq!(end["result"]["success"].as_bool(), Some(e.result.success));
        assert_eq!(end["episode_hash"].as_str(), Some(e.episode_hash.as_str()));
    }
    let house = json(&log["/vsn/scene"][0].1);
    assert!(house["entities"][0]["cubes"].as_array().unwrap().len() > 20, "walls and furniture");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn house_streams_record_fresh_houses_the_same_way_on_any_thread_count_and_in_shards() {
    let dir = tmp("stream");
    let task = ["--max-steps", "40", "--observe", "24x24", "--episodes", "10"];
    let (one, two, merged) = (dir.join("one"), dir.join("two"), dir.join("merged"));
    ok(&[&["house", "record", "--stream", "--seed", "4", "--threads", "1"][..], &task, &["--out", s(&one)]].concat());
    ok(&[&["record", "--mazes", "house-chair", "--seed", "4", "--threads", "2"][..], &task, &["--out", s(&two)]]
        .concat());
    common::assert_same_tree(&one, &two);
    let shards: Vec<PathBuf> = (0..2).map(|k| dir.join(format!("shard{k}"))).collect();
    for (k, shard) in shards.iter().enumerate() {
        let part = format!("{k}/2");
        ok(&[&["house", "record", "--stream", "--seed", "4", "--shard", &part][..], &task, &["--out", s(shard)]]
            .concat());
    }
    ok(&["merge", s(&shards[1]), s(&shards[0]), "--out", s(&merged)]);
    common::assert_same_tree(&one, &merged);
    ok(&["verify", s(&one)]);
    ok(&["replay", s(&one)]);
    let report = dir.join("report");
    ok(&["report", s(&one), "--out", s(&report)]);
    assert!(std::fs::read_to_string(report.join("index.html")).unwrap().contains("<td>house-chair stream</td>"));
    // Episode k is in the stream's house k: fresh houses, none of the test set's.
    use vsn::house::{HouseSet, HouseSetName};
    use vsn::objectnav::HouseSource;
    let manifest = read_house_manifest(&one).unwrap();
    assert!(manifest.run.stream);
    assert!(manifest.episodes.iter().enumerate().all(|(k, e)| e.house == k));
    let set = HouseSet::generate(HouseSetName::Chair);
    assert_eq!(HouseSource::capacity_of(false), set.episodes.len(), "a set's size, known without generating it");
    let tests: Vec<String> = set.houses.iter().map(|w| HouseSet::house_hash(&w.house)).collect();
    let stream = HouseSource::new(HouseSetName::Chair, true, 4);
    for k in 0..10 {
        let (world, episode) = stream.episode(k).unwrap();
        assert!(!tests.contains(&HouseSet::house_hash(&world.house)), "stream house {k} is a test house");
        assert_eq!(episode.category, vsn::house::Category::Chair);
    }
    // Another seed: another stream.
    let other = HouseSource::new(HouseSetName::Chair, true, 5);
    assert_ne!(other.fingerprint().unwrap(), manifest.fingerprint);
    // A fingerprint that is not the stream's is named.
    let path = one.join("house.json");
    let mut doc: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
    doc["fingerprint"] = serde_json::json!(other.fingerprint().unwrap());
    std::fs::write(&path, serde_json::to_string(&doc).unwrap()).unwrap();
    let o = vsn(&["replay", s(&one)]);
    assert_eq!(o.status.code(), Some(1));
    assert!(stderr(&o).contains("house stream of house-chair has fingerprint"), "{}", stderr(&o));
    let _ = std::fs::remove_dir_all(&dir);
}

/// The house goldens (`tools/update_goldens.sh`) are reproduced by fresh recordings, and a
/// recording that differs is named episode by episode and step by step.
#[test]
fn fresh_house_recordings_reproduce_their_goldens() {
    let dir = tmp("goldens");
    let root = env!("CARGO_MANIFEST_DIR");
    let goldens: [(&str, &[&str]); 3] = [
        ("random-house-chair", &["--testset", "house-chair"]),
        ("random-house-multi-stop", &["--testset", "house-multi", "--stop", "action"]),
        ("random-house-chair-images", &["--episodes", "3", "--observe", "224x224", "--images"]),
    ];
    for (name, args) in goldens {
        let run = dir.join(name);
        ok(&[&["house", "record", "--agent", "random", "--seed", "0"][..], args, &["--out", s(&run)]].concat());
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
    ok(&["house", "record", "--seed", "1", "--episodes", "3", "--observe", "224x224", "--images", "--out", s(&other)]);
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
    common::assert_one_line_error(&vsn(&["replay", s(&other), "--diff", &maze]), &["--diff", "not both house runs"]);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn vsn_eval_on_a_house_test_set_is_vsn_house_eval() {
    let dir = tmp("eval");
    let args = ["--max-steps", "25", "--seed", "3", "--json", "--per-episode"];
    let house = ok(&[&["house", "eval"][..], &args].concat()).stdout;
    let top = ok(&[&["eval", "--testset", "house-chair"][..], &args].concat()).stdout;
    assert_eq!(String::from_utf8_lossy(&house), String::from_utf8_lossy(&top));
    // Recorded as it evaluates: the same numbers, and the run `vsn house record` writes.
    let (evaluated, recorded) = (dir.join("evaluated"), dir.join("recorded"));
    let with_out = ok(&[&["eval", "--testset", "house-chair"][..], &args, &["--out", s(&evaluated)]].concat()).stdout;
    assert_eq!(String::from_utf8_lossy(&with_out), String::from_utf8_lossy(&house));
    ok(&["house", "record", "--max-steps", "25", "--seed", "3", "--out", s(&recorded)]);
    common::assert_same_tree(&evaluated, &recorded);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn damaged_house_runs_and_bad_house_recordings_are_named() {
    let dir = tmp("damage");
    let run = dir.join("run");
    ok(&["house", "record", "--max-steps", "20", "--episodes", "6", "--out", s(&run)]);
    let damaged = |name: &str, damage: &dyn Fn(&Path), needles: &[&str]| {
        let copy = dir.join(name);
        common::copy_dir(&run, &copy);
        damage(&copy);
        for cmd in ["verify", "replay"] {
            let o = vsn(&[cmd, s(&copy)]);
            assert_eq!(o.status.code(), Some(1), "{name}: {cmd}");
            assert!(needles.iter().all(|n| stderr(&o).contains(n)), "{name}: {cmd}: {}", stderr(&o));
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
    assert!(stderr(&o).contains("episodes/episode-000003.parquet") && !golden.exists());
    damaged(
        "missing",
        &|d| std::fs::remove_file(d.join("steps/episode-000002.parquet")).unwrap(),
        &["steps/episode-000002.parquet"],
    );
    damaged("log", &|d| flip(&d.join("run.mcap")), &["run.mcap"]);
    damaged(
        "extra",
        &|d| std::fs::write(d.join("steps/episode-000099.parquet"), b"x").unwrap(),
        &["steps/episode-000099.parquet", "not part of the run"],
    );
    // A log replaced, with its sum in the manifest: it is not the tables' log.
    damaged(
        "forged",
        &|d| {
            std::fs::copy(d.join("steps/episode-000000.parquet"), d.join("run.mcap")).unwrap();
            let path = d.join("house.json");
            let mut doc: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
            doc["files"]["run.mcap"] = doc["files"]["steps/episode-000000.parquet"].clone();
            std::fs::write(&path, serde_json::to_string(&doc).unwrap()).unwrap();
        },
        &["run.mcap", "not the log of the run's tables"],
    );
    // A damaged run is neither resumed nor merged.
    let shard = dir.join("shard");
    ok(&["house", "record", "--max-steps", "20", "--episodes", "6", "--shard", "0/2", "--out", s(&shard)]);
    flip(&shard.join("steps/episode-000001.parquet"));
    let out = dir.join("merged");
    common::assert_one_line_error(&vsn(&["merge", s(&shard), "--out", s(&out)]), &["damaged", "episode-000001"]);
    assert!(!out.exists(), "nothing is left behind");
    common::assert_one_line_error(&vsn(&["merge", s(&run), "--out", s(&out)]), &["not a shard run"]);
    let half = dir.join("half");
    ok(&["house", "record", "--max-steps", "20", "--episodes", "6", "--shard", "1/2", "--out", s(&half)]);
    common::assert_one_line_error(&vsn(&["merge", s(&half), "--out", s(&out)]), &["shard 0/2 is missing"]);
    common::assert_one_line_error(
        &vsn(&["merge", s(&half), s(&half), "--out", s(&out)]),
        &["shard 1/2 is given twice"],
    );
    let other = dir.join("other");
    ok(&["house", "record", "--max-steps", "21", "--episodes", "6", "--shard", "0/2", "--out", s(&other)]);
    common::assert_one_line_error(&vsn(&["merge", s(&other), s(&half), "--out", s(&out)]), &["another configuration"]);
    // Bad recordings: one line, exit 2, nothing written.
    let new = dir.join("new");
    let o = vsn(&["eval", "--testset", "house-chair", "--shard", "0/2"]);
    common::assert_one_line_error(&o, &["--shard", "vsn merge"]);
    let bad: [(&[&str], &[&str]); 8] = [
        (&["eval", "--testset", "house-chair", "--policy", "p.onnx"], &["--policy is a maze option"]),
        (&["record", "--testset", "house-chair", "--reward", "geodesic"], &["--reward is a maze option", "vsn house"]),
        (&["house", "record", "--images"], &["--images", "--observe"]),
        (&["house", "record", "--episodes", "101"], &["--episodes", "1 to 100"]),
        (&["house", "record", "--episodes", "0"], &["--episodes", "1 to 100"]),
        (&["house", "record", "--shard", "3/3"], &["--shard", "K/N"]),
        (&["house", "record", "--agent", "oracle"], &["--agent", "random, follower"]),
        (&["record", "--testset", "house-chair", "--mode", "sample"], &["--mode", "--checkpoint"]),
    ];
    for (args, needles) in bad {
        common::assert_one_line_error(&vsn(&[args, &["--out", s(&new)]].concat()), needles);
        assert!(!new.exists(), "{args:?}: nothing is written");
    }
    common::assert_one_line_error(&vsn(&["house", "record", "--out", s(&run)]), &["not empty"]);
    let _ = std::fs::remove_dir_all(&dir);
}
