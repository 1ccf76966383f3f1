//! ONNX encoders through ONNX Runtime: contract checks, agreement with onnx's reference
//! evaluator, batching equal to one-by-one bit for bit, the embedding cache, and clear errors.
//! Needs the ONNX Runtime library (`bash scripts/test.sh` installs it; see the README).

mod common;

use std::path::{Path, PathBuf};

use vsn::agent::{EmbeddingCache, Encoder, EncoderError, EncoderOptions, file_sha256};
use vsn::render::{Image, RenderSettings, Renderer, default_textures};
use vsn::sim::AgentPose;
use vsn::world::{Scene, TestSet, TestSetName};

fn fixture(name: &str) -> PathBuf {
    common::onnx_runtime();
    Path::new(env!("CARGO_MANIFEST_DIR")).join("fixtures").join(name)
}

fn tiny() -> Encoder {
    Encoder::load(&fixture("encoder_tiny.onnx"), EncoderOptions::default()).expect(
        "the fixture encoder loads: the ONNX Runtime library must be installed (bash scripts/install-ort.sh, ORT_DYLIB_PATH)",
    )
}

fn frames(n: usize) -> Vec<Image> {
    let set = TestSet::generate(TestSetName::parse("paper-s3").unwrap());
    let scene = Scene::new(&set.mazes[0].layout, set.mazes[0].box_yaw);
    let r = Renderer::new(&scene, default_textures(), RenderSettings::default());
    (0..n).map(|i| r.render(&AgentPose { x: 1.5, z: 1.5, dir: -0.4 * i as f64 })).collect()
}

#[test]
fn the_fixture_encoder_matches_the_onnx_reference_evaluator() {
    let mut enc = tiny();
    assert_eq!(enc.dim(), 64);
    assert_eq!(enc.sha256(), file_sha256(&fixture("encoder_tiny.onnx")).unwrap());
    let expected: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(fixture("encoder_tiny.expected.json")).unwrap()).unwrap();
    let input = Image::read_png(&fixture("preprocess/pattern.input.png")).unwrap();
    let got = enc.embed(&[&input]).unwrap().remove(0);
    let want: Vec<f64> = expected["embedding"].as_array().unwrap().iter().map(|v| v.as_f64().unwrap()).collect();
    assert_eq!(got.len(), want.len());
    for (g, w) in got.iter().zip(&want) {
        assert!((f64::from(*g) - w).abs() <= 1e-5 + 1e-4 * w.abs(), "{g} vs {w}");
    }
}

#[test]
fn batched_equals_one_by_one_bit_for_bit() {
    let mut enc = tiny();
    let imgs = frames(5);
    let refs: Vec<&Image> = imgs.iter().collect();
    let batched = enc.embed(&refs).unwrap();
    let single: Vec<Vec<f32>> = imgs.iter().map(|i| enc.embed(&[i]).unwrap().remove(0)).collect();
    let bits =
        |v: &Vec<Vec<f32>>| v.iter().map(|e| e.iter().map(|x| x.to_bits()).collect::<Vec<_>>()).collect::<Vec<_>>();
    assert_eq!(bits(&batched), bits(&single));
    assert_eq!(bits(&batched), bits(&enc.embed(&refs).unwrap()), "repeatable");
    assert_ne!(batched[0], batched[1], "different views, different embeddings");
}

#[test]
fn the_cache_returns_the_same_embeddings_and_counts_hits() {
    let mut enc = tiny();
    let imgs = frames(3);
    let hashes: Vec<[u8; 32]> = imgs.iter().map(Image::sha256).collect();
    let mut cache = EmbeddingCache::default();
    let order = [0usize, 1, 0, 2, 1, 0];
    let queries: Vec<(&[u8; 32], &Image)> = order.iter().map(|&i| (&hashes[i], &imgs[i])).collect();
    let got = cache.embed(&mut enc, &queries).unwrap();
    let direct = enc.embed(&imgs.iter().collect::<Vec<_>>()).unwrap();
    for (k, &i) in order.iter().enumerate() {
        assert_eq!(got[k], direct[i]);
    }
    assert_eq!((cache.hits, cache.misses), (3, 3));
    cache.embed(&mut enc, &queries[..2]).unwrap();
    assert_eq!((cache.hits, cache.misses), (5, 3));
    assert!((cache.hit_rate() - 5.0 / 8.0).abs() < 1e-12);
}

#[test]
fn models_that_break_the_contract_or_are_damaged_are_refused() {
    let err = Encoder::load(&fixture("encoder_bad_shape.onnx"), EncoderOptions::default()).unwrap_err();
    let text = err.to_string();
    assert!(matches!(err, EncoderError::Contract { .. }), "{text}");
    assert!(
        text.contains("encoder_bad_shape.onnx") && text.contains("64") && text.contains("[N, 3, 224, 224]"),
        "{text}"
    );
    let dir = common::scratch().join(format!("vsn-encoder-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let corrupt = dir.join("corrupt.onnx");
    let bytes = std::fs::read(fixture("encoder_tiny.onnx")).unwrap();
    std::fs::write(&corrupt, &bytes[..bytes.len() / 3]).unwrap();
    let err = Encoder::load(&corrupt, EncoderOptions::default()).unwrap_err();
    assert!(matches!(err, EncoderError::Model { .. }) && err.to_string().contains("corrupt.onnx"), "{err}");
    let err = Encoder::load(&dir.join("missing.onnx"), EncoderOptions::default()).unwrap_err();
    assert!(err.to_string().contains("missing.onnx"), "{err}");
}

fn vsn_encode(args: &[&str], env: Option<(&str, &str)>) -> std::process::Output {
    let mut cmd = std::process::Command::new(env!("CARGO_BIN_EXE_vsn"));
    cmd.arg("encode").args(args);
    if let Some((k, v)) = env {
        cmd.env(k, v);
    }
    cmd.output().unwrap()
}

#[test]
fn vsn_encode_writes_embeddings_and_explains_failures() {
    let dir = common::scratch().join(format!("vsn-encode-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let out = dir.join("emb.parquet");
    let out_s = out.to_str().unwrap();
    let png = fixture("preprocess/pattern.input.png");
    let png_s = png.to_str().unwrap();
    let o = vsn_encode(&["--testset", "paper-s3", "--maze", "0", "--out", out_s], None);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(&std::fs::read(&out).unwrap()[..4], b"PAR1");
    let o = vsn_encode(&[png_s, "--model", fixture("encoder_tiny.onnx").to_str().unwrap(), "--out", out_s], None);
    assert!(o.status.success());
    common::assert_one_line_error(
        &vsn_encode(&[png_s, "--out", out_s], Some(("ORT_DYLIB_PATH", "/nonexistent/libonnxruntime.so"))),
        &["ONNX Runtime is not available", "/nonexistent/libonnxruntime.so", "scripts/install-ort.sh"],
    );
    common::assert_one_line_error(
        &vsn_encode(&[png_s, "--model", fixture("encoder_bad_shape.onnx").to_str().unwrap(), "--out", out_s], None),
        &["encoder_bad_shape.onnx", "[-1, 3, 64, 64]", "accepted"],
    );
    common::assert_one_line_error(&vsn_encode(&["/nonexistent/frame.png", "--out", out_s], None), &["frame.png"]);
    common::assert_one_line_error(
        &vsn_encode(&[png_s, "--batch", "0", "--out", out_s], None),
        &["--batch", "1 to 1024"],
    );
}

#[test]
fn runs_store_embeddings_and_refuse_another_encoder_at_replay() {
    let dir = common::scratch().join(format!("vsn-encoded-run-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let d = dir.to_str().unwrap();
    let vsn = |args: &[&str]| std::process::Command::new(env!("CARGO_BIN_EXE_vsn")).args(args).output().unwrap();
    let o = vsn(&[
        "record",
        "--episodes",
        "2",
        "--max-steps",
        "60",
        "--observe",
        "32x24",
        "--encoder",
        "builtin:tiny",
        "--out",
        d,
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let manifest = vsn::record::Manifest::<vsn::record::RunConfig>::load(&dir.join("manifest.json")).unwrap();
    assert_eq!(manifest.encoder_sha256.as_deref(), Some(file_sha256(&fixture("encoder_tiny.onnx")).unwrap().as_str()));
    let steps = vsn::record::read_steps(&vsn::record::episode_file(&dir, "steps", 1)).unwrap();
    assert!(steps.iter().all(|s| s.embedding.as_ref().is_some_and(|e| e.len() == 64)));
    let o = vsn(&["replay", d]);
    assert_eq!(o.status.code(), Some(0), "{}", String::from_utf8_lossy(&o.stdout));
    let o = vsn(&["replay", d, "--encoder", fixture("encoder_bad_shape.onnx").to_str().unwrap()]);
    common::assert_one_line_error(&o, &["encoder_bad_shape.onnx", "recorded with", "--encoder"]);
    // The embedded model file itself is accepted: same bytes, same hash.
    let o = vsn(&["replay", d, "--encoder", fixture("encoder_tiny.onnx").to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(0));
}

#[test]
fn observations_from_the_vectorised_runner_embed_in_one_batch() {
    use vsn::env::{Action, MazeConfig, MazeEnv, VecEnv};
    let testset = TestSetName::parse("paper-s3").unwrap();
    let config = MazeConfig { observation: Some(RenderSettings::default()), ..MazeConfig::paper(3) };
    let envs = (0..4).map(|i| MazeEnv::new(config.clone(), testset.stream(i)).unwrap()).collect();
    let (mut runner, _) = VecEnv::new(envs);
    let steps = runner.step(&[Action::TurnLeft, Action::TurnRight, Action::MoveForward, Action::TurnLeft]);
    let images: Vec<&Image> = steps.iter().map(|s| s.observation.as_ref().expect("observations are on")).collect();
    for (s, img) in steps.iter().zip(&images) {
        assert_eq!(s.outcome.observation_hash, Some(img.sha256()));
    }
    let mut enc = tiny();
    let batch = enc.embed(&images).unwrap();
    assert_eq!(batch.len(), 4);
    assert_eq!(batch[3], enc.embed(&[runner.observation(3).unwrap()]).unwrap()[0]);
}

/// The batched pipeline (parallel preprocessing, chunks over several sessions) gives each
/// frame the embedding one session gives it alone, whatever the thread and session counts.
#[test]
fn batched_pipeline_equals_one_by_one_for_any_thread_count() {
    let images = frames(37);
    let refs: Vec<&Image> = images.iter().collect();
    let mut one = tiny();
    let want: Vec<Vec<f32>> = refs.iter().map(|img| one.embed(&[img]).unwrap().remove(0)).collect();
    for (threads, sessions) in [(1, 1), (3, 2), (2, 4)] {
        let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
        let got = pool.install(|| {
            let batch = vsn::agent::BatchEncoder::new(
                || Encoder::load(&fixture("encoder_tiny.onnx"), EncoderOptions::default()),
                sessions,
                (80, 60),
            )
            .unwrap();
            assert_eq!(batch.dim(), 64);
            batch.embed(&refs).unwrap()
        });
        assert_eq!(got.len(), want.len());
        for (g, w) in got.iter().zip(&want) {
            assert!(g.iter().zip(w).all(|(a, b)| a.to_bits() == b.to_bits()), "{threads} threads, {sessions} sessions");
        }
    }
}
