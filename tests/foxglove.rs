//! Foxglove, properly: every `foxglove.*` channel of a recorded MCAP log declares a well-known
//! schema, and a sample of its messages validates against Foxglove's official JSON schemas
//! (npm `@foxglove/schemas`, checked with `ajv`), the protobuf camera images decoded first by
//! `protobufjs` (the decoder Foxglove uses) from the schema the log carries (all three
//! installed into target/foxglove-check);
//! the maze lies in a z-up world (`/tf`), with the scene and the trajectory on `/vsn/scene`.

mod common;

use std::collections::BTreeMap;
use std::path::Path;
use std::process::Command;

const ROOT: &str = env!("CARGO_MANIFEST_DIR");

/// `@foxglove/schemas`, `ajv` and `protobufjs`, installed by npm into target/foxglove-check once per process
/// (the tests of this file share it, so the first to need it installs it while the others wait).
fn node_modules() -> std::path::PathBuf {
    static MODULES: std::sync::OnceLock<std::path::PathBuf> = std::sync::OnceLock::new();
    MODULES
        .get_or_init(|| {
            let dir = Path::new(ROOT).join("target/foxglove-check");
            let modules = dir.join("node_modules");
            if ["@foxglove/schemas", "ajv", "protobufjs"].iter().any(|m| !modules.join(m).is_dir()) {
                std::fs::create_dir_all(&dir).unwrap();
                let ok = Command::new("npm")
                    .args(["install", "--silent", "--no-audit", "--no-fund", "--no-save", "--prefix"])
                    .arg(&dir)
                    .args(["@foxglove/schemas@1.13.0", "ajv@8.20.0", "protobufjs@7.4.0"])
                    .status()
                    .is_ok_and(|s| s.success());
                assert!(ok, "npm install of @foxglove/schemas, ajv and protobufjs into {} failed", dir.display());
            }
            modules
        })
        .clone()
}

#[test]
fn foxglove_channels_validate_against_the_official_schemas() {
    let run = common::scratch().join(format!("vsn-foxglove-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&run);
    let o = Command::new(env!("CARGO_BIN_EXE_vsn"))
        .args(["record", "--episodes", "2", "--max-steps", "20", "--observe", "24x18", "--images", "--out"])
        .arg(&run)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let (per_topic, sample) = read_log(&run.join("run.mcap"));
    for topic in ["/vsn/pose", "/vsn/camera", "/tf", "/vsn/scene"] {
        assert!(per_topic.contains_key(topic), "{topic} is published");
    }
    let images = &per_topic["/vsn/camera"];
    assert_eq!(images.len(), per_topic["/vsn/pose"].len(), "a frame per step");
    assert!(images.iter().all(|i| i["format"] == "png" && i["frame_id"] == "camera" && i["bytes"].as_u64() > Some(60)));
    // Every pose is in the maze frame, which /tf places in the z-up world: +90° about x.
    assert!(per_topic["/vsn/pose"].iter().all(|p| p["frame_id"] == "maze"));
    let tf = &per_topic["/tf"][0];
    assert_eq!((tf["parent_frame_id"].as_str(), tf["child_frame_id"].as_str()), (Some("world"), Some("maze")));
    assert!((tf["rotation"]["x"].as_f64().unwrap() - std::f64::consts::FRAC_1_SQRT_2).abs() < 1e-12);
    // Per episode: the maze (floors, walls, the red box) at its start, the trajectory at its end.
    let scenes = &per_topic["/vsn/scene"];
    assert_eq!(scenes.len(), 4);
    let maze = &scenes[0]["entities"][0];
    assert_eq!(maze["id"], "maze");
    let cubes = maze["cubes"].as_array().unwrap();
    assert!(cubes.len() > 20 && cubes.iter().any(|c| c["color"]["r"] == 1.0 && c["color"]["g"] == 0.0));
    let path = &scenes[1]["entities"][0];
    assert_eq!(path["id"], "trajectory");
    assert_eq!(path["lines"][0]["points"].as_array().unwrap().len(), per_topic["/vsn/step"].len() / 2);

    check_with_foxglove_schemas(&run, &sample);
    let _ = std::fs::remove_dir_all(&run);
}

/// Every message of an MCAP log by topic (a camera image as its fields, its bytes' length for
/// its data), and the first five of each `foxglove.*` channel: JSON as it is, a protobuf
/// message as its bytes with its schema's (base64), for the checker to decode.
fn read_log(path: &Path) -> (BTreeMap<String, Vec<serde_json::Value>>, Vec<serde_json::Value>) {
    use base64::Engine;
    let base64 = |b: &[u8]| base64::engine::general_purpose::STANDARD.encode(b);
    let bytes = std::fs::read(path).unwrap();
    let mut per_topic: BTreeMap<String, Vec<serde_json::Value>> = BTreeMap::new();
    let mut sample = Vec::new();
    for message in mcap::MessageStream::new(&bytes).unwrap() {
        let message = message.unwrap();
        let schema = message.channel.schema.as_ref().unwrap();
        let (topic, encoding) = (&message.channel.topic, message.channel.message_encoding.as_str());
        let data = if topic == "/vsn/camera" {
            assert_eq!((encoding, schema.encoding.as_str()), ("protobuf", "protobuf"), "the camera's raw images");
            let image = <vsn::record::CompressedImage as prost::Message>::decode(message.data.as_ref()).unwrap();
            serde_json::json!({"frame_id": image.frame_id, "format": image.format, "bytes": image.data.len()})
        } else {
            assert_eq!(encoding, "json", "{topic}");
            serde_json::from_slice(&message.data).unwrap()
        };
        let seen = per_topic.entry(topic.clone()).or_default();
        if schema.name.starts_with("foxglove.") && seen.len() < 5 {
            sample.push(match encoding {
                "protobuf" => serde_json::json!({
                    "schema": schema.name, "topic": topic, "encoding": "protobuf",
                    "descriptor": base64(&schema.data), "message": base64(&message.data),
                }),
                _ => serde_json::json!({"schema": schema.name, "topic": topic, "data": data.clone()}),
            });
        }
        seen.push(data);
    }
    (per_topic, sample)
}

/// Validates `sample` against Foxglove's official schemas (writing it into `run`), requiring
/// every one of the four kinds vsn publishes to be checked.
fn check_with_foxglove_schemas(run: &Path, sample: &[serde_json::Value]) {
    let file = run.join("foxglove-sample.json");
    std::fs::write(&file, serde_json::to_vec(&sample).unwrap()).unwrap();
    let o = Command::new("node")
        .arg(Path::new(ROOT).join("tools/check_foxglove.cjs"))
        .arg(&file)
        .env("NODE_PATH", node_modules())
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(
        o.status.success(),
        "messages that break Foxglove's schemas:\n{text}{}",
        String::from_utf8_lossy(&o.stderr)
    );
    for schema in
        ["foxglove.PoseInFrame", "foxglove.CompressedImage", "foxglove.FrameTransform", "foxglove.SceneUpdate"]
    {
        assert!(text.contains(schema), "{schema} was checked: {text}");
    }
}

#[test]
fn a_house_run_log_validates_against_the_official_schemas() {
    let dir = common::scratch().join(format!("vsn-foxglove-house-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let run = dir.join("run");
    let o = Command::new(env!("CARGO_BIN_EXE_vsn"))
        .args(["record", "--testset", "house-chair", "--episodes", "2", "--max-steps", "20", "--observe", "24x18"])
        .args(["--images", "--out"])
        .arg(&run)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let (per_topic, sample) = read_log(&run.join("run.mcap"));
    // Poses in the house frame, which /tf places in the z-up world; the house's walls and
    // furniture at each episode's start, its path at the end.
    assert!(per_topic["/vsn/pose"].iter().all(|p| p["frame_id"] == "house"));
    assert_eq!(per_topic["/tf"][0]["child_frame_id"], "house");
    let scenes = &per_topic["/vsn/scene"];
    assert_eq!(
        (scenes.len(), &scenes[0]["entities"][0]["id"], &scenes[1]["entities"][0]["id"]),
        (4, &"house".into(), &"trajectory".into())
    );
    // A level camera's orientation is a turn about y alone; every quaternion is a unit one.
    for p in &per_topic["/vsn/pose"] {
        let q = &p["pose"]["orientation"];
        let n: f64 = ["x", "y", "z", "w"].iter().map(|k| q[k].as_f64().unwrap().powi(2)).sum();
        assert!((n - 1.0).abs() < 1e-12, "{q}");
    }
    check_with_foxglove_schemas(&dir, &sample);
    let _ = std::fs::remove_dir_all(&dir);
}
