//! CLIP preprocessing against Pillow/numpy vectors (`tools/preprocess_vectors.py`): the
//! 224×224 uint8 crop must equal Pillow's exactly (tolerance 0 levels) and the float32
//! tensor must equal numpy's bit for bit.

use std::path::Path;

use sha2::{Digest, Sha256};
use vsn::agent::preprocess::{clip_preprocess, resize_and_crop};
use vsn::hash::hex;
use vsn::render::Image;

#[test]
fn preprocessing_matches_pillow_and_numpy() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("fixtures/preprocess");
    let vectors: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("vectors.json")).unwrap()).unwrap();
    for v in vectors.as_array().unwrap() {
        let name = v["name"].as_str().unwrap();
        let input = Image::read_png(&dir.join(format!("{name}.input.png"))).unwrap();
        assert_eq!((input.width, input.height), (80, 60));
        let want = Image::read_png(&dir.join(format!("{name}.crop.png"))).unwrap();
        let got = resize_and_crop(&input);
        assert_eq!((got.width, got.height), (224, 224));
        let worst = got.rgb.iter().zip(&want.rgb).map(|(a, b)| a.abs_diff(*b)).max().unwrap();
        assert_eq!(worst, 0, "{name}: largest difference from Pillow, in 8-bit levels");
        let tensor = clip_preprocess(&input);
        let bytes: Vec<u8> = tensor.iter().flat_map(|x| x.to_le_bytes()).collect();
        assert_eq!(hex(&Sha256::digest(&bytes)), v["tensor_sha256"].as_str().unwrap(), "{name}");
        for s in v["samples"].as_array().unwrap() {
            let (i, x) = (s[0].as_u64().unwrap() as usize, s[1].as_f64().unwrap() as f32);
            assert_eq!(tensor[i].to_bits(), x.to_bits(), "{name}[{i}]");
        }
    }
}

/// The planned preprocessing (crop-only passes, row kernels, lookup tables, vectorised where
/// the CPU allows) equals the straightforward whole-image resize, crop and normalisation, on
/// rendered frames of several shapes.
#[test]
fn planned_preprocessing_equals_the_straightforward_one() {
    use vsn::agent::preprocess::{CLIP_MEAN, CLIP_STD, ClipPreprocessor, INPUT_SIDE};
    use vsn::render::{RenderSettings, Renderer, default_textures};
    use vsn::sim::AgentPose;
    use vsn::world::{Scene, TestSet, TestSetName};
    let set = TestSet::generate(TestSetName::parse("paper-s3").unwrap());
    let scene = Scene::new(&set.mazes[0].layout, set.mazes[0].box_yaw);
    for (w, h) in [(80, 60), (60, 80), (224, 224), (300, 224), (33, 17), (400, 300)] {
        let renderer = Renderer::new(&scene, default_textures(), RenderSettings::sized(w, h));
        let plan = ClipPreprocessor::new(w, h);
        for i in 0..3 {
            let img = renderer.render(&AgentPose { x: 1.5, z: 1.6, dir: 0.9 * i as f64 });
            let crop = resize_and_crop(&img);
            let plane = INPUT_SIDE * INPUT_SIDE;
            let mut want = vec![0.0f32; 3 * plane];
            for (p, px) in crop.rgb.chunks_exact(3).enumerate() {
                for c in 0..3 {
                    want[c * plane + p] = (f32::from(px[c]) / 255.0 - CLIP_MEAN[c]) / CLIP_STD[c];
                }
            }
            let got = plan.run(&img);
            assert!(got.iter().zip(&want).all(|(a, b)| a.to_bits() == b.to_bits()), "{w}x{h} frame {i}");
        }
    }
}
