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
