//! ONNX policies (`--policy MODEL.onnx`): the contract checked at load, evaluation independent
//! of the thread count, and runs that replay by re-executing the model and checking its
//! probabilities. The models are `fixtures/policies/`, made by `tools/make_onnx_policies.py`.

mod common;

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

const GRU: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/fixtures/policies/gru-80x60.onnx");
const PROBS: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/fixtures/policies/probs-any.onnx");
const BAD: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/fixtures/policies/bad-obs.onnx");

fn vsn(args: &[&str]) -> Output {
    common::onnx_runtime();
    Command::new(env!("CARGO_BIN_EXE_vsn")).args(args).output().unwrap()
}

fn stdout(o: &Output) -> String {
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    String::from_utf8(o.stdout.clone()).unwrap()
}

fn tmp(name: &str) -> PathBuf {
    let dir = common::scratch().join(format!("vsn-onnx-policy-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    dir
}

#[test]
fn evaluation_does_not_depend_on_the_thread_count() {
    let run = |threads: &str| {
        let args = ["eval", "--policy", GRU, "--mode", "egreedy:0.2", "--max-steps", "60", "--json", "--per-episode"];
        stdout(&vsn(&[&args[..], &["--threads", threads]].concat()))
    };
    let one = run("1");
    assert_eq!(one, run("2"));
    let doc: serde_json::Value = serde_json::from_str(&one).unwrap();
    assert!(
        doc["agent"].as_str().unwrap().starts_with("policy ")
            && doc["agent"].as_str().unwrap().ends_with(".onnx (egreedy:0.2)")
    );
    assert_eq!(doc["per_episode"].as_array().unwrap().len(), 100);
}

#[test]
fn a_recorded_policy_run_replays_by_re_executing_the_model() {
    let out = tmp("record");
    let o =
        vsn(&["record", "--policy", GRU, "--mode", "sample", "--episodes", "4", "--max-steps", "50", "--seed", "3"]
            .iter()
            .copied()
            .chain(["--out", out.to_str().unwrap()])
            .collect::<Vec<_>>());
    stdout(&o);
    let manifest: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("manifest.json")).unwrap()).unwrap();
    assert_eq!(manifest["config"]["agent"], "policy");
    assert_eq!(manifest["config"]["observe"], serde_json::json!([80, 60]));
    assert!(manifest["config"]["policy"]["checkpoint"].as_str().unwrap().ends_with("gru-80x60.onnx"));
    let replay = stdout(&vsn(&["replay", out.to_str().unwrap()]));
    assert!(replay.contains("replayed 4 episodes") && replay.contains("all match"), "{replay}");
    // Another model under the recorded name is refused by its hash.
    let swapped = tmp("swapped");
    std::fs::create_dir_all(&swapped).unwrap();
    let model = swapped.join("gru-80x60.onnx");
    std::fs::copy(PROBS, &model).unwrap();
    let text = std::fs::read_to_string(out.join("manifest.json")).unwrap();
    let recorded = manifest["config"]["policy"]["checkpoint"].as_str().unwrap();
    assert!(text.contains(recorded));
    let sim = vsn::task::maze::Simulation::new(
        &vsn::record::RunConfig {
            policy: Some(vsn::record::PolicyRef {
                checkpoint: model.display().to_string(),
                ..serde_json::from_value(manifest["config"]["policy"].clone()).unwrap()
            }),
            ..serde_json::from_value(manifest["config"].clone()).unwrap()
        },
        None,
    );
    let err = sim.err().map(|e| e.to_string()).unwrap_or_default();
    assert!(err.contains("parameters hash") && err.contains("another model?"), "{err}");
    let _ = std::fs::remove_dir_all(&out);
    let _ = std::fs::remove_dir_all(&swapped);
}

#[test]
fn models_that_break_the_contract_are_one_line_errors() {
    common::assert_one_line_error(
        &vsn(&["eval", "--policy", BAD]),
        &["bad-obs.onnx", "input 'obs' is Float32", "accepted"],
    );
    common::assert_one_line_error(&vsn(&["eval", "--policy", PROBS]), &["leaves the image size open", "--observe"]);
    common::assert_one_line_error(
        &vsn(&["eval", "--policy", GRU, "--observe", "40x30"]),
        &["does not take 40x30 observations", "[N, 30, 40, 3]"],
    );
    common::assert_one_line_error(&vsn(&["eval", "--policy", "nope.onnx"]), &["nope.onnx", "No such file"]);
    common::assert_one_line_error(&vsn(&["eval", "--policy", GRU, "--mode", "greedy"]), &["--mode", "greedy"]);
    common::assert_one_line_error(&vsn(&["eval", "--mode", "argmax"]), &["--mode", "--policy MODEL.onnx"]);
    let fixtures = Path::new(env!("CARGO_MANIFEST_DIR")).join("fixtures/encoder_tiny.onnx");
    common::assert_one_line_error(&vsn(&["eval", "--policy", fixtures.to_str().unwrap()]), &["unknown input 'image'"]);
}

#[test]
fn a_model_that_takes_any_size_runs_at_the_size_given() {
    let doc = stdout(&vsn(&[
        "eval",
        "--policy",
        PROBS,
        "--observe",
        "24x18",
        "--mode",
        "sample",
        "--max-steps",
        "30",
        "--json",
    ]));
    let doc: serde_json::Value = serde_json::from_str(&doc).unwrap();
    assert_eq!(doc["episodes"], 100);
}

/// `vsn eval --json --per-episode` without the agent's name (which names the checkpoint or model).
fn eval_row(args: &[&str]) -> serde_json::Value {
    let mut doc: serde_json::Value =
        serde_json::from_str(&stdout(&vsn(&[&["eval", "--json", "--per-episode"][..], args].concat()))).unwrap();
    doc.as_object_mut().unwrap().remove("agent");
    doc
}

#[test]
fn an_exported_checkpoint_plays_exactly_what_the_checkpoint_plays() {
    let dir = tmp("export");
    std::fs::create_dir_all(&dir).unwrap();
    let model = dir.join("actor.onnx");
    let golden = concat!(env!("CARGO_MANIFEST_DIR"), "/goldens/s3-cpu");
    let said = stdout(&vsn(&["export", "onnx", golden, "--out", model.to_str().unwrap()]));
    assert!(said.contains("obs uint8 [N, 60, 80, 3], a stack of 4 frames of 144 features"), "{said}");
    for mode in ["argmax", "egreedy:0.2"] {
        let checkpoint = eval_row(&["--checkpoint", golden, "--mode", mode]);
        assert_eq!(eval_row(&["--policy", model.to_str().unwrap(), "--mode", mode]), checkpoint, "{mode}");
    }
    // Never over an existing file; a folder that is no training run is named.
    common::assert_one_line_error(
        &vsn(&["export", "onnx", golden, "--out", model.to_str().unwrap()]),
        &["already exists"],
    );
    common::assert_one_line_error(
        &vsn(&["export", "onnx", dir.to_str().unwrap(), "--out", dir.join("x.onnx").to_str().unwrap()]),
        &["not a training run", "no train.json"],
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn an_exported_house_checkpoint_takes_the_goal_and_reproduces_the_golden_evaluation() {
    let dir = tmp("export-house");
    std::fs::create_dir_all(&dir).unwrap();
    let model = dir.join("house.onnx");
    let root = env!("CARGO_MANIFEST_DIR");
    let golden = format!("{root}/goldens/house-chair-stable");
    let said = stdout(&vsn(&["export", "onnx", &golden, "--out", model.to_str().unwrap()]));
    assert!(
        said.contains(
            "obs uint8 [N, 64, 64, 3], goal float32 [N, 6], a stack of 3 frames of 198 features, probs [N, 5]"
        ),
        "{said}"
    );
    let model = model.to_str().unwrap();
    // The checkpoint's evaluation rows, kept by tools/update_training_golden.sh: the model
    // plays exactly those episodes.
    let rows: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(format!("{golden}-house-chair.json")).unwrap()).unwrap();
    let mut expected = rows["sample"].clone();
    expected.as_object_mut().unwrap().remove("agent");
    assert_eq!(eval_row(&["--policy", model, "--testset", "house-chair", "--mode", "sample"]), expected);
    let short = ["--testset", "house-chair", "--mode", "argmax", "--max-steps", "40"];
    assert_eq!(
        eval_row(&[&["--policy", model][..], &short].concat()),
        eval_row(&[&["--checkpoint", golden.as_str()][..], &short].concat())
    );
    // On a maze test set the model's goal input has no goal to take.
    common::assert_one_line_error(&vsn(&["eval", "--policy", model, "--testset", "paper-s3"]), &["goal"]);
    let _ = std::fs::remove_dir_all(&dir);
}
