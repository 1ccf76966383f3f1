//! `vsn report`: the page shows every run's table row (the paper's statistics over its episode
//! rows), per-maze charts and trajectory figures whose files are all there and decode, the
//! manifests' hashes; two reports of the same runs are byte-identical; bad requests are
//! one-line errors and write nothing.

mod common;

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use vsn::env::Stat;
use vsn::record::{Manifest, read_committed_rows};
use vsn::render::Image;

fn vsn(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_vsn")).args(args).output().unwrap()
}

fn tmp(name: &str) -> PathBuf {
    let dir = common::scratch().join(format!("vsn-report-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    dir
}

/// The `src` of every `<img>` in a page.
fn image_sources(html: &str) -> Vec<String> {
    html.split("<img src=\"").skip(1).map(|rest| rest.split('"').next().unwrap().to_string()).collect()
}

#[test]
fn the_report_shows_every_run_and_every_image_it_names() {
    let fixture = Path::new(env!("CARGO_MANIFEST_DIR")).join("fixtures/runs/random-s3-seed2");
    let stream = tmp("stream");
    let rec = vsn(&[
        "record",
        "--mazes",
        "vsn-s3",
        "--episodes",
        "12",
        "--episodes-per-file",
        "5",
        "--no-observe",
        "--out",
        stream.to_str().unwrap(),
    ]);
    assert!(rec.status.success(), "{}", String::from_utf8_lossy(&rec.stderr));
    let out = tmp("out");
    let (f, s) = (fixture.to_str().unwrap(), stream.to_str().unwrap());
    let o = vsn(&["report", f, s, "--out", out.to_str().unwrap(), "--trajectories", "2"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let html = std::fs::read_to_string(out.join("index.html")).unwrap();

    // The table: each run's statistics, computed here from its episode rows.
    for dir in [&fixture, &stream] {
        let m = Manifest::<vsn::record::RunConfig>::load(&dir.join("manifest.json")).unwrap();
        let rows = read_committed_rows(dir, &m).unwrap();
        let stat = |v: Vec<f64>| Stat::of(&v).display();
        let cells = [
            stat(rows.iter().map(|r| f64::from(u8::from(r.success))).collect()),
            stat(rows.iter().map(|r| r.length as f64).collect()),
            stat(rows.iter().map(|r| r.episode_return).collect()),
            stat(rows.iter().map(|r| r.spl).collect()),
            stat(rows.iter().map(|r| r.dtg).collect()),
        ];
        let row = cells.iter().map(|c| format!("<td>{c}</td>")).collect::<String>();
        assert!(html.contains(&row), "{} row {row}", dir.display());
        assert!(html.contains(m.content_hash.as_deref().unwrap()), "content hash shown");
        assert!(html.contains(m.manifest_sha256.as_deref().unwrap()), "manifest SHA-256 shown");
    }
    assert!(html.contains("vsn-s3 stream"));

    // Every image the page names is there and decodes; nothing else was written.
    let sources = image_sources(&html);
    assert_eq!(sources.iter().filter(|s| s.ends_with(".svg")).count(), 4, "2 charts for each of 2 test sets");
    assert!(sources.iter().filter(|s| s.starts_with("trajectory-")).count() >= 6);
    for src in &sources {
        let path = out.join(src);
        if src.ends_with(".png") {
            let img = Image::read_png(&path).unwrap();
            assert!(img.width > 50 && img.height > 50, "{src}");
        } else {
            let svg = std::fs::read_to_string(&path).unwrap();
            assert!(svg.starts_with("<svg") && svg.trim_end().ends_with("</svg>"), "{src}");
            assert!(svg.contains("<text"), "{src} has its labels as text");
        }
    }
    let mut written: Vec<String> =
        std::fs::read_dir(&out).unwrap().map(|e| e.unwrap().file_name().to_string_lossy().to_string()).collect();
    written.sort();
    let mut expected = sources.clone();
    expected.push("index.html".to_string());
    expected.sort();
    assert_eq!(written, expected);

    // Deterministic: the same runs give the same bytes.
    let again = tmp("again");
    assert!(vsn(&["report", f, s, "--out", again.to_str().unwrap(), "--trajectories", "2"]).status.success());
    for name in &expected {
        assert_eq!(std::fs::read(out.join(name)).unwrap(), std::fs::read(again.join(name)).unwrap(), "{name}");
    }

    // Refused: an existing folder, no runs, a damaged run, a folder that is no run.
    let o = out.to_str().unwrap();
    common::assert_one_line_error(&vsn(&["report", f, "--out", o]), &["already exists"]);
    let fresh = tmp("fresh");
    let fr = fresh.to_str().unwrap();
    std::fs::remove_file(stream.join("log/part-000001.mcap")).unwrap();
    let o = vsn(&["report", f, s, "--out", fr]);
    common::assert_damaged_run_error(&o, &["damaged", "log/part-000001.mcap"]);
    assert!(!String::from_utf8_lossy(&o.stderr).contains("run configuration"), "not a configuration error");
    common::assert_one_line_error(
        &vsn(&["report", "/nonexistent-run", "--out", fr]),
        &["not a run", "/nonexistent-run"],
    );
    assert!(!fresh.exists(), "a refused report writes nothing");
    assert_eq!(vsn(&["report", "--out", fr]).status.code(), Some(2));
}

#[cfg(feature = "train")]
#[test]
fn a_training_run_gets_learning_curves() {
    let dir = tmp("training");
    let cfg = common::tiny_training_config(&dir, 2, 10);
    let run = dir.join("tiny");
    let o = vsn(&["train", "--config", cfg.to_str().unwrap(), "--out", run.to_str().unwrap()]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let out = dir.join("report");
    let o = vsn(&["report", run.to_str().unwrap(), "--out", out.to_str().unwrap()]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let html = std::fs::read_to_string(out.join("index.html")).unwrap();
    assert!(html.contains("Learning curves"));
    let sources = image_sources(&html);
    assert_eq!(sources, ["learning-success.svg", "learning-return.svg", "learning-spe.svg"]);
    for src in sources {
        let svg = std::fs::read_to_string(out.join(&src)).unwrap();
        assert!(svg.contains("<polyline") || svg.contains("<path"), "{src} draws a line");
        assert!(svg.contains("tiny"), "{src} names the run");
    }
    // A run of its checkpoint: the page names the checkpoint by its training run, folder and
    // file and by its parameters' hash, never by this machine's absolute path (which the
    // manifest keeps so that the run replays from anywhere).
    let rec = dir.join("rec");
    let o = vsn(&[
        "record",
        "--checkpoint",
        run.to_str().unwrap(),
        "--testset",
        "vsn-s2",
        "--episodes",
        "2",
        "--max-steps",
        "20",
        "--out",
        rec.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let policy = Manifest::<vsn::record::RunConfig>::load(&rec.join("manifest.json")).unwrap().config.policy.unwrap();
    assert!(Path::new(&policy.checkpoint).is_absolute());
    let page = dir.join("page");
    let o = vsn(&["report", rec.to_str().unwrap(), "--out", page.to_str().unwrap()]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let html = std::fs::read_to_string(page.join("index.html")).unwrap();
    assert!(html.contains("…/tiny/checkpoints/update-000002.safetensors"), "{html}");
    assert!(html.contains(&policy.params_sha256));
    assert!(!html.contains(dir.to_str().unwrap()), "no absolute path in the page");
}

#[test]
fn house_evaluations_get_their_measures_and_top_down_figures() {
    let dir = tmp("house");
    let (follower, random) = (dir.join("follower"), dir.join("random"));
    for (agent, run) in [("follower", &follower), ("random", &random)] {
        let args = ["eval", "--testset", "house-chair", "--agent", agent, "--max-steps", "60", "--out"];
        let o = vsn(&[&args[..], &[run.to_str().unwrap()]].concat());
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    }
    let report = |out: &Path, runs: &[&Path]| {
        let args: Vec<&str> = ["report"]
            .into_iter()
            .chain(runs.iter().map(|r| r.to_str().unwrap()))
            .chain(["--out", out.to_str().unwrap()])
            .collect();
        vsn(&args)
    };
    let (out, again) = (dir.join("out"), dir.join("again"));
    for o in [report(&out, &[&follower, &random]), report(&again, &[&follower, &random])] {
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    }
    let html = std::fs::read_to_string(out.join("index.html")).unwrap();
    assert!(html.contains("house runs"));
    assert!(html.contains("<th>SPL (oracle stop)</th>"), "an oracle-stop table shows the oracle's SPL");
    // Each run's success as its episode rows give it.
    for run in [&follower, &random] {
        let manifest = Manifest::<vsn::task::house::HouseRunConfig>::load(&run.join("manifest.json")).unwrap();
        let success: Vec<f64> =
            read_committed_rows(run, &manifest).unwrap().iter().map(|e| f64::from(u8::from(e.success))).collect();
        assert!(html.contains(&format!("<td>{}</td>", Stat::of(&success).display())), "{}", run.display());
    }
    let sources = image_sources(&html);
    assert!(sources.len() >= 6, "{sources:?}");
    for src in &sources {
        let bytes = std::fs::read(out.join(src)).unwrap();
        assert_eq!(bytes, std::fs::read(again.join(src)).unwrap(), "{src}: the same on a second report");
        if src.ends_with(".png") {
            assert!(Image::from_png(&bytes).unwrap().width > 100, "{src}");
        } else {
            assert!(String::from_utf8_lossy(&bytes).contains("per house"), "{src}: a per-house chart");
        }
    }
    assert_eq!(html, std::fs::read_to_string(again.join("index.html")).unwrap());
    // A damaged house run is refused and nothing is written.
    let damaged = dir.join("damaged");
    common::copy_dir(&random, &damaged);
    let table = damaged.join("steps/episode-000000.parquet");
    let mut bytes = std::fs::read(&table).unwrap();
    let at = bytes.len() / 2;
    bytes[at] ^= 0x40;
    std::fs::write(&table, bytes).unwrap();
    let refused = dir.join("refused");
    common::assert_damaged_run_error(&report(&refused, &[&damaged]), &["damaged"]);
    assert!(!refused.exists());
}
