//! `vsn export minari`: a maze run and a house run as Minari datasets, read back with the
//! parquet crate and checked against the runs' own rows (observation t is step t's stored
//! image, the action taken there and what it led to, the info at t), the same bytes on 1 and
//! 2 threads, and every refused input in one line with nothing written. Loading with Minari
//! itself and replaying in the recovered env is python/tests/test_minari.py's.

mod common;

use std::path::Path;
use std::process::{Command, Output};

use arrow_array::{
    Array, BooleanArray, FixedSizeListArray, Float64Array, Int64Array, RecordBatch, StringArray, StructArray,
    UInt8Array,
};
use parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder;
use serde_json::Value;
use vsn::record::{Episode, Run, read_committed};
use vsn::render::Image;
use vsn::task::house::HouseEpisodeRow;
use vsn::task::maze::StepRow;
use vsn::task::{EpisodeRecord, Maze, ObjectNav, StepRecord, Task};

fn vsn(args: &[&str], threads: &str) -> Output {
    Command::new(env!("CARGO_BIN_EXE_vsn")).args(args).env("RAYON_NUM_THREADS", threads).output().unwrap()
}

fn ok(o: Output) -> String {
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    String::from_utf8_lossy(&o.stdout).to_string()
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

/// A JSON file, and a JSON document held in one of its strings (Minari's spaces and spec).
fn json_file(path: &Path) -> Value {
    serde_json::from_slice(&std::fs::read(path).unwrap()).unwrap()
}

fn json_text(v: &Value) -> Value {
    serde_json::from_str(v.as_str().unwrap()).unwrap()
}

/// The one batch of an episode's table (Minari reads each episode as one batch).
fn episode_table(path: &Path) -> RecordBatch {
    let reader = ParquetRecordBatchReaderBuilder::try_new(std::fs::File::open(path).unwrap()).unwrap();
    assert_eq!(reader.metadata().num_row_groups(), 1, "{}: one row group", path.display());
    let batches: Vec<_> = reader.build().unwrap().map(Result::unwrap).collect();
    assert_eq!(batches.len(), 1);
    batches.into_iter().next().unwrap()
}

fn col<A: 'static>(array: &dyn Array) -> &A {
    array.as_any().downcast_ref::<A>().unwrap()
}

/// Checks dataset `out` against the run in `dir` of task `T`: its metadata, and every episode
/// row by row; `goal` is an episode's goal category's index (a house's observations are a dict
/// of it and the image), `reached` whether a step reached the goal where that alone decides how
/// an episode ends (a maze: terminated at the box, truncated at the step limit).
fn check_dataset<T: Task>(
    dir: &Path,
    out: &Path,
    (env_id, actions, shape): (&str, usize, [usize; 3]),
    goal: fn(&T::Episode) -> Option<usize>,
    reached: fn(&T::Step) -> Option<bool>,
) {
    let run = Run::<T>::open(dir).unwrap();
    let episodes: Vec<Episode<T>> = read_committed(&run.dir, &run.manifest).map(Result::unwrap).collect();
    let meta = json_file(&out.join("data/metadata.json"));
    assert_eq!(meta["dataset_id"], out.file_name().unwrap().to_str().unwrap());
    assert_eq!(meta["data_format"], "parquet");
    assert_eq!(meta["jpeg_encoding"], false);
    assert_eq!(meta["minari_version"], vsn::export::MINARI_VERSION);
    assert_eq!(meta["total_episodes"], episodes.len());
    let steps: usize = episodes.iter().map(|(rows, _)| rows.len() - 1).sum();
    assert_eq!(meta["total_steps"], steps);
    assert_eq!(meta["vsn"]["content_hash"], Value::from(run.manifest.content_hash.clone()));
    let spec = json_text(&meta["env_spec"]);
    assert_eq!(spec["id"], env_id);
    assert_eq!(spec["kwargs"]["testset"], vsn::task::RunSettings::testset(&run.manifest.config));
    assert_eq!(spec["kwargs"]["size"], serde_json::json!([shape[1], shape[0]]));
    assert_eq!(json_text(&meta["action_space"])["n"], actions);
    let space = json_text(&meta["observation_space"]);
    let rgb_space = if space["type"] == "Dict" { &space["subspaces"]["rgb"] } else { &space };
    assert_eq!(rgb_space["shape"], serde_json::json!(shape));
    assert_eq!(rgb_space["low"][shape[0] - 1][shape[1] - 1], serde_json::json!([0, 0, 0]));
    assert_eq!(rgb_space["high"][0][0], serde_json::json!([255, 255, 255]));
    let frame = shape.iter().product::<usize>();
    for (id, (rows, row)) in episodes.iter().enumerate() {
        let folder = out.join(format!("data/{id}"));
        let emeta = json_file(&folder.join("metadata.json"));
        assert_eq!(emeta["id"], id);
        assert_eq!(emeta["total_steps"], rows.len() - 1);
        assert_eq!(emeta["vsn"]["episode_hash"], row.episode_hash());
        assert_eq!(emeta["vsn"]["episode_index"], row.episode_index());
        let b = episode_table(&folder.join("part-0.parquet"));
        assert_eq!(b.num_rows(), rows.len(), "episode {id}: one row per observation, the reset's first");
        let obs = b.column_by_name("observations").unwrap();
        let images: &FixedSizeListArray = match obs.as_any().downcast_ref::<StructArray>() {
            Some(dict) => {
                let goals: &Int64Array = col(dict.column_by_name("objectgoal").unwrap().as_ref());
                assert!(
                    goal(row).is_some() && goals.iter().all(|g| g.map(|g| g as usize) == goal(row)),
                    "episode {id}"
                );
                col(dict.column_by_name("rgb").unwrap().as_ref())
            }
            None => col(obs.as_ref()),
        };
        assert_eq!(images.value_length() as usize, frame);
        let pixels: &UInt8Array = col(images.values().as_ref());
        let actions: &Int64Array = col(b.column_by_name("actions").unwrap().as_ref());
        let rewards: &Float64Array = col(b.column_by_name("rewards").unwrap().as_ref());
        let terminated: &BooleanArray = col(b.column_by_name("terminations").unwrap().as_ref());
        let truncated: &BooleanArray = col(b.column_by_name("truncations").unwrap().as_ref());
        let infos: &StructArray = col(b.column_by_name("infos").unwrap().as_ref());
        let info_x: &Float64Array = col(infos.column_by_name("x").unwrap().as_ref());
        let info_z: &Float64Array = col(infos.column_by_name("z").unwrap().as_ref());
        let info_step: &Int64Array = col(infos.column_by_name("step").unwrap().as_ref());
        let info_hash: &StringArray = col(infos.column_by_name("state_hash").unwrap().as_ref());
        for (t, step) in rows.iter().enumerate() {
            let image = Image::from_png(step.image_png().unwrap()).unwrap();
            assert!(image.rgb == pixels.values()[t * frame..(t + 1) * frame], "episode {id} row {t}: the observation");
            assert_eq!(info_x.value(t), step.pose()[0], "episode {id} row {t}: info x");
            assert_eq!(info_z.value(t), step.pose()[1], "episode {id} row {t}: info z");
            assert_eq!(info_step.value(t), step.frame_index());
            assert_eq!(info_hash.value(t), vsn::hash::hex(&step.state_hash()));
            match rows.get(t + 1) {
                Some(next) => {
                    assert_eq!(Some(actions.value(t)), next.action(), "episode {id} row {t}: the action taken there");
                    assert_eq!(rewards.value(t), next.reward(), "episode {id} row {t}: what it led to");
                    assert_eq!(terminated.value(t) || truncated.value(t), next.done(), "episode {id} row {t}");
                    assert!(!(terminated.value(t) && truncated.value(t)));
                    if let Some(reached) = reached(next) {
                        let ending = (next.done() && reached, next.done() && !reached);
                        assert_eq!((terminated.value(t), truncated.value(t)), ending, "episode {id} row {t}");
                    }
                }
                None => {
                    assert_eq!((actions.value(t), rewards.value(t)), (0, 0.0), "the last row is padding");
                    assert!(!terminated.value(t) && !truncated.value(t));
                }
            }
        }
        assert!(rows.last().unwrap().done(), "a complete episode ends");
    }
}

/// Whether a maze step reached the box.
fn maze_reached(step: &StepRow) -> Option<bool> {
    Some(step.reached)
}

/// A run to record and export: its name, `vsn record` flags, env id, actions and observation
/// shape (H, W, 3).
type Case = (&'static str, &'static [&'static str], &'static str, usize, [usize; 3]);

/// A house episode's goal category's index in the env's `objectgoal`.
fn house_goal(row: &HouseEpisodeRow) -> Option<usize> {
    vsn::house::GOAL_CATEGORIES.iter().position(|c| c.name() == row.category)
}

#[test]
fn maze_and_house_runs_export_with_their_rows_the_same_bytes_on_any_thread_count() {
    let tmp = common::scratch().join("minari");
    let _ = std::fs::remove_dir_all(&tmp);
    let cases: [Case; 2] = [
        // Episodes of up to 151 rows, handed to the writer 16 at a time: still one row group.
        ("maze", &["--testset", "paper-s3", "--max-steps", "150", "--observe", "16x12"], "vsn/Maze-v0", 3, [12, 16, 3]),
        (
            "house",
            &[
                "--testset",
                "house-chair",
                "--agent",
                "follower",
                "--stop",
                "action",
                "--max-steps",
                "40",
                "--observe",
                "16x16",
            ],
            "vsn/ObjectNav-v0",
            6,
            [16, 16, 3],
        ),
    ];
    for (name, flags, env_id, actions, shape) in cases {
        let run = tmp.join(name);
        ok(vsn(&[&["record", "--episodes", "3", "--images", "--out", s(&run)], flags].concat(), "2"));
        let one = tmp.join("one").join(format!("{name}-v0"));
        let said = ok(vsn(&["export", "minari", s(&run), s(&one)], "1"));
        assert!(said.starts_with(&format!("wrote Minari dataset {} (id {name}-v0", one.display())), "{said}");
        assert_eq!(said.lines().count(), 1, "{said}");
        match name {
            "maze" => check_dataset::<Maze>(&run, &one, (env_id, actions, shape), |_| None, maze_reached),
            _ => check_dataset::<ObjectNav>(&run, &one, (env_id, actions, shape), house_goal, |_| None),
        }
        // Two threads, another parent folder, the folder named by --out: the same files, byte
        // for byte.
        let two = tmp.join("two").join(format!("{name}-v0"));
        ok(vsn(&["export", "minari", s(&run), "--out", s(&two)], "2"));
        common::assert_same_tree(&one, &two);
    }
    let rows = |k: usize| episode_table(&tmp.join(format!("one/maze-v0/data/{k}/part-0.parquet"))).num_rows();
    assert!((0..3).any(|k| rows(k) > 16), "an episode handed to the writer in several slices is one row group");
    // The follower calls STOP: its episodes terminate, before the step limit.
    let house = json_file(&tmp.join("one/house-v0/data/0/metadata.json"));
    assert_eq!(house["options"], serde_json::json!({"episode": 0}));
    let b = episode_table(&tmp.join("one/house-v0/data/0/part-0.parquet"));
    let terminated: &BooleanArray = col(b.column_by_name("terminations").unwrap().as_ref());
    assert!(terminated.value(b.num_rows() - 2), "the follower's episode 0 ends by STOP");
    let _ = std::fs::remove_dir_all(&tmp);
}

#[test]
fn a_stream_run_s_first_episode_names_its_seed() {
    let tmp = common::scratch().join("minari-stream");
    let _ = std::fs::remove_dir_all(&tmp);
    let run = tmp.join("run");
    let flags = ["record", "--mazes", "vsn-s3", "--seed", "7", "--episodes", "2", "--max-steps", "8"];
    ok(vsn(&[&flags[..], &["--observe", "16x12", "--images", "--out", s(&run)]].concat(), "2"));
    let out = tmp.join("stream-v3");
    ok(vsn(&["export", "minari", s(&run), s(&out)], "2"));
    check_dataset::<Maze>(&run, &out, ("vsn/Maze-v0", 3, [12, 16, 3]), |_| None, maze_reached);
    let first = json_file(&out.join("data/0/metadata.json"));
    assert_eq!((first["seed"].clone(), first.get("options")), (Value::from(7), None));
    let second = json_file(&out.join("data/1/metadata.json"));
    assert_eq!((second.get("seed"), second.get("options")), (None, None), "the next reset of the stream");
    let b = episode_table(&out.join("data/0/part-0.parquet"));
    let infos: &StructArray = col(b.column_by_name("infos").unwrap().as_ref());
    let maze: &Int64Array = col(infos.column_by_name("maze").unwrap().as_ref());
    assert!(maze.iter().all(|m| m == Some(-1)), "a stream's maze is -1 in the env's info");
    let _ = std::fs::remove_dir_all(&tmp);
}

#[test]
fn bad_inputs_are_refused_in_one_line_and_nothing_is_written() {
    let tmp = common::scratch().join("minari-refused");
    let _ = std::fs::remove_dir_all(&tmp);
    std::fs::create_dir_all(&tmp).unwrap();
    let out = tmp.join("out-v0");
    let refused = |run: &Path, out: &Path, needles: &[&str]| {
        common::assert_one_line_error(&vsn(&["export", "minari", s(run), s(out)], "2"), needles);
    };
    let small = ["--testset", "paper-s3", "--episodes", "2", "--max-steps", "6"];
    // Not a run, a training run, a run without frames.
    refused(&tmp.join("missing"), &out, &["not a run", "does not exist"]);
    refused(&tmp, &out, &["not a run", "no manifest.json"]);
    let training = tmp.join("training");
    std::fs::create_dir_all(training.join("checkpoints")).unwrap();
    refused(&training, &out, &["is a training run"]);
    // No observations rendered: a maze run with --no-observe, a house run without --observe.
    let blind = tmp.join("blind");
    ok(vsn(&[&["record", "--no-observe", "--out", s(&blind)], &small[..]].concat(), "2"));
    refused(&blind, &out, &["renders no observations", "--observe WxH --images"]);
    let blind_house = tmp.join("blind-house");
    let house = ["--testset", "house-chair", "--episodes", "1", "--max-steps", "4"];
    ok(vsn(&[&["record", "--out", s(&blind_house)], &house[..]].concat(), "2"));
    refused(&blind_house, &out, &["renders no observations", "--observe WxH --images"]);
    let plain = tmp.join("plain");
    ok(vsn(&[&["record", "--observe", "16x12", "--out", s(&plain)], &small[..]].concat(), "2"));
    refused(&plain, &out, &["stores no observation images", "--images"]);
    assert!(!out.exists());
    // A good run into a refused place: a folder that exists, one inside the run, a name that
    // is no dataset id.
    let run = tmp.join("run");
    ok(vsn(&[&["record", "--observe", "16x12", "--images", "--out", s(&run)], &small[..]].concat(), "2"));
    std::fs::create_dir_all(&out).unwrap();
    std::fs::write(out.join("keep"), b"mine").unwrap();
    refused(&run, &out, &["already exists"]);
    assert_eq!(common::tree(&out), vec![(Path::new("keep").to_path_buf(), b"mine".to_vec())], "left as it was");
    refused(&run, &run.join("inside-v0"), &["is inside the run"]);
    assert!(!run.join("inside-v0").exists());
    for name in ["dataset", "-v0", "paper-s3-vX", "paper s3-v0"] {
        refused(&run, &tmp.join(name), &["Minari dataset id NAME-vVERSION"]);
        assert!(!tmp.join(name).exists(), "{name}");
    }
    // An incomplete run (a recording stopped after its first episode), and a damaged one.
    let cut = tmp.join("cut");
    let config = Run::<Maze>::open(&run).unwrap().manifest.config;
    let stopped = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
        vsn::record::record::<Maze>(&cut, config, None, &|| panic!("stop the recording after its first episode"))
    }));
    assert!(stopped.is_err());
    let good = tmp.join("good-v0");
    refused(&cut, &good, &["is incomplete (1 of 2 episodes)", "--resume"]);
    common::flip_middle_byte(&run.join("steps/episode-000001.parquet"));
    common::assert_damaged_run_error(
        &vsn(&["export", "minari", s(&run), s(&good)], "2"),
        &["is damaged", "steps/episode-000001.parquet"],
    );
    assert!(!good.exists());
    let _ = std::fs::remove_dir_all(&tmp);
}
