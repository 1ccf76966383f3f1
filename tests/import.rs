//! Scenes users bring: Basis textures decoded in pure Rust, a synthetic HM3D-style `.basis.glb`
//! with its semantic mesh and `.semantic.txt`, and habitat-sim's own test scenes
//! (`simple_room.glb`, Z-up; `stage_floor1.glb`, scaled 2×), each run end to end.

mod common;

use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::sync::Arc;

use serde_json::{Value, json};
use vsn::house::Category;
use vsn::objectnav::{HouseEnv, ImportOptions, ImportedWorld, IndoorWorld, ObjectNavConfig, StopRule, follower_action};
use vsn::scene::{StageAxes, decode_basis, load_glb, parse_objectnav_episodes, parse_semantic_txt, parse_stage_config};

fn fixture(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("fixtures").join(name)
}

fn vsn(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_vsn")).args(args).output().unwrap()
}

/// A minimal GLB writer: one buffer (the binary chunk), meshes of one primitive each.
#[derive(Default)]
struct Glb {
    bin: Vec<u8>,
    views: Vec<Value>,
    accessors: Vec<Value>,
    meshes: Vec<Value>,
    nodes: Vec<Value>,
    materials: Vec<Value>,
    images: Vec<Value>,
    textures: Vec<Value>,
    basis: bool,
}

impl Glb {
    fn view(&mut self, bytes: &[u8]) -> usize {
        while !self.bin.len().is_multiple_of(4) {
            self.bin.push(0);
        }
        self.views.push(json!({"buffer": 0, "byteOffset": self.bin.len(), "byteLength": bytes.len()}));
        self.bin.extend_from_slice(bytes);
        self.views.len() - 1
    }

    fn accessor(&mut self, bytes: Vec<u8>, component: u32, kind: &str, count: usize, extra: Value) -> usize {
        let view = self.view(&bytes);
        let mut a = json!({"bufferView": view, "componentType": component, "count": count, "type": kind});
        if let (Some(a), Some(e)) = (a.as_object_mut(), extra.as_object()) {
            a.extend(e.clone());
        }
        self.accessors.push(a);
        self.accessors.len() - 1
    }

    /// Adds a node with a mesh of `triangles` (each vertex with a UV and a colour).
    fn node(&mut self, name: &str, triangles: &[[[f32; 3]; 3]], uv_scale: f32, colour: [u8; 3], material: usize) {
        let positions: Vec<[f32; 3]> = triangles.iter().flatten().copied().collect();
        let (mut lo, mut hi) = ([f32::INFINITY; 3], [f32::NEG_INFINITY; 3]);
        for p in &positions {
            for k in 0..3 {
                lo[k] = lo[k].min(p[k]);
                hi[k] = hi[k].max(p[k]);
            }
        }
        let f32s = |v: &[f32]| v.iter().flat_map(|x| x.to_le_bytes()).collect::<Vec<u8>>();
        let pos =
            self.accessor(f32s(&positions.concat()), 5126, "VEC3", positions.len(), json!({"min": lo, "max": hi}));
        let uvs: Vec<f32> = positions.iter().flat_map(|p| [p[0] / uv_scale, p[2] / uv_scale]).collect();
        let uv = self.accessor(f32s(&uvs), 5126, "VEC2", positions.len(), json!({}));
        let colours: Vec<u8> = positions.iter().flat_map(|_| [colour[0], colour[1], colour[2], 255]).collect();
        let col = self.accessor(colours, 5121, "VEC4", positions.len(), json!({"normalized": true}));
        self.meshes.push(json!({"primitives": [{
            "attributes": {"POSITION": pos, "TEXCOORD_0": uv, "COLOR_0": col}, "material": material,
        }]}));
        self.nodes.push(json!({"name": name, "mesh": self.meshes.len() - 1}));
    }

    fn basis_texture(&mut self, bytes: &[u8]) -> usize {
        let view = self.view(bytes);
        self.images.push(json!({"bufferView": view, "mimeType": "image/x-basis"}));
        // HM3D's layout: no core `source`, the image named by GOOGLE_texture_basis.
        self.textures.push(json!({"extensions": {"GOOGLE_texture_basis": {"source": self.images.len() - 1}}}));
        self.basis = true;
        self.textures.len() - 1
    }

    fn finish(self) -> Vec<u8> {
        let mut doc = json!({
            "asset": {"version": "2.0", "generator": "vsn tests/import.rs"},
            "scene": 0, "scenes": [{"nodes": (0..self.nodes.len()).collect::<Vec<_>>()}],
            "nodes": self.nodes, "meshes": self.meshes, "accessors": self.accessors, "bufferViews": self.views,
            "buffers": [{"byteLength": self.bin.len()}], "materials": self.materials,
        });
        if !self.textures.is_empty() {
            doc["images"] = json!(self.images);
            doc["textures"] = json!(self.textures);
        }
        if self.basis {
            doc["extensionsUsed"] = json!(["GOOGLE_texture_basis"]);
            doc["extensionsRequired"] = json!(["GOOGLE_texture_basis"]);
        }
        let mut text = serde_json::to_vec(&doc).unwrap();
        while !text.len().is_multiple_of(4) {
            text.push(b' ');
        }
        let mut bin = self.bin;
        while !bin.len().is_multiple_of(4) {
            bin.push(0);
        }
        let mut out = Vec::new();
        out.extend_from_slice(b"glTF");
        out.extend_from_slice(&2u32.to_le_bytes());
        out.extend_from_slice(&((12 + 8 + text.len() + 8 + bin.len()) as u32).to_le_bytes());
        out.extend_from_slice(&(text.len() as u32).to_le_bytes());
        out.extend_from_slice(b"JSON");
        out.extend_from_slice(&text);
        out.extend_from_slice(&(bin.len() as u32).to_le_bytes());
        out.extend_from_slice(b"BIN\0");
        out.extend_from_slice(&bin);
        out
    }
}

/// The 12 triangles of an axis-aligned box.
fn cuboid(lo: [f32; 3], hi: [f32; 3]) -> Vec<[[f32; 3]; 3]> {
    let p = |x: usize, y: usize, z: usize| [[lo[0], hi[0]][x], [lo[1], hi[1]][y], [lo[2], hi[2]][z]];
    let quads = [
        [p(0, 1, 0), p(0, 1, 1), p(1, 1, 1), p(1, 1, 0)], // top, facing up
        [p(0, 0, 0), p(1, 0, 0), p(1, 0, 1), p(0, 0, 1)], // bottom
        [p(0, 0, 0), p(0, 0, 1), p(0, 1, 1), p(0, 1, 0)],
        [p(1, 0, 0), p(1, 1, 0), p(1, 1, 1), p(1, 0, 1)],
        [p(0, 0, 0), p(0, 1, 0), p(1, 1, 0), p(1, 0, 0)],
        [p(0, 0, 1), p(1, 0, 1), p(1, 1, 1), p(0, 1, 1)],
    ];
    quads.iter().flat_map(|[a, b, c, d]| [[*a, *b, *c], [*a, *c, *d]]).collect()
}

/// A 6 m × 4 m room (a floor with the Basis texture, four walls), a chair and a table; with
/// `semantic`, the same geometry vertex-coloured by instance (chair FF0000, table 00FF00).
fn synthetic_room(semantic: bool) -> Vec<u8> {
    let mut g = Glb::default();
    let texture = (!semantic).then(|| g.basis_texture(&std::fs::read(fixture("basis/rust-logo-etc.basis")).unwrap()));
    let mut material = json!({"pbrMetallicRoughness": {"baseColorFactor": [1.0, 1.0, 1.0, 1.0]}});
    if let Some(t) = texture {
        material["pbrMetallicRoughness"]["baseColorTexture"] = json!({"index": t});
    }
    g.materials.push(material);
    g.materials.push(json!({"pbrMetallicRoughness": {"baseColorFactor": [0.8, 0.75, 0.7, 1.0]}}));
    let floor =
        [[[0.0, 0.0, 0.0], [0.0, 0.0, 4.0], [6.0, 0.0, 4.0]], [[0.0, 0.0, 0.0], [6.0, 0.0, 4.0], [6.0, 0.0, 0.0]]];
    let black = [0, 0, 0];
    let white = if semantic { black } else { [255, 255, 255] };
    g.node("floor", &floor, 1.5, white, 0);
    for (lo, hi) in [
        ([-0.05, 0.0, -0.05], [6.05, 2.5, 0.05]),
        ([-0.05, 0.0, 3.95], [6.05, 2.5, 4.05]),
        ([-0.05, 0.0, -0.05], [0.05, 2.5, 4.05]),
        ([5.95, 0.0, -0.05], [6.05, 2.5, 4.05]),
    ] {
        g.node("wall", &cuboid(lo, hi), 1.0, white, 1);
    }
    g.node(
        "chair_1",
        &cuboid([4.6, 0.0, 1.8], [5.1, 0.9, 2.3]),
        1.0,
        if semantic { [255, 0, 0] } else { [150, 40, 30] },
        1,
    );
    g.node(
        "table_1",
        &cuboid([1.5, 0.0, 1.5], [2.5, 0.75, 2.5]),
        1.0,
        if semantic { [0, 255, 0] } else { [120, 80, 50] },
        1,
    );
    g.finish()
}

const SEMANTIC_TXT: &str = "HM3D Semantic Annotations\n1,FF0000,\"chair\",0\n2,00FF00,\"table\",0\n";

#[test]
fn basis_textures_decode_to_the_image_they_were_encoded_from() {
    let (w, h, rgba) = decode_basis(&std::fs::read(fixture("basis/rust-logo-etc.basis")).unwrap()).unwrap();
    let png = vsn::render::Image::read_png(&fixture("basis/rust-logo.png")).unwrap();
    assert_eq!((w, h), (png.width, png.height));
    // ETC1S is lossy: the decoded pixels are close to the source, row for row (the basisu
    // encoder stores the top row first; HM3D's converter stores the bottom row first, which
    // the .basis.glb path undoes).
    let diff: f64 = (0..w * h)
        .map(|i| (0..3).map(|k| (f64::from(rgba[i * 4 + k]) - f64::from(png.rgb[i * 3 + k])).abs()).sum::<f64>())
        .sum::<f64>()
        / (w * h * 3) as f64;
    let flipped: f64 = (0..w * h)
        .map(|i| {
            let (x, y) = (i % w, i / w);
            let j = (h - 1 - y) * w + x;
            (0..3).map(|k| (f64::from(rgba[j * 4 + k]) - f64::from(png.rgb[i * 3 + k])).abs()).sum::<f64>()
        })
        .sum::<f64>()
        / (w * h * 3) as f64;
    eprintln!("mean absolute difference {diff:.2} (flipped {flipped:.2})");
    assert!(diff < 12.0 && diff < flipped, "{diff} {flipped}");
    assert!(decode_basis(b"not a basis file").is_err());
}

/// Writes the synthetic scene's three files into a fresh folder.
fn write_synthetic(dir: &Path) -> (PathBuf, PathBuf, PathBuf) {
    std::fs::create_dir_all(dir).unwrap();
    let files = (dir.join("room.basis.glb"), dir.join("room.semantic.glb"), dir.join("room.semantic.txt"));
    std::fs::write(&files.0, synthetic_room(false)).unwrap();
    std::fs::write(&files.1, synthetic_room(true)).unwrap();
    std::fs::write(&files.2, SEMANTIC_TXT).unwrap();
    files
}

fn play_follower(world: Arc<ImportedWorld>, episodes: &[vsn::house::Episode]) -> Vec<(bool, String)> {
    episodes
        .iter()
        .map(|e| {
            let config =
                ObjectNavConfig { stop: StopRule::Action, observation: Some([64, 64]), ..ObjectNavConfig::default() };
            let mut env = HouseEnv::new(world.clone(), e.clone(), config).unwrap();
            while !env.is_done() {
                env.step(follower_action(&env)).unwrap();
            }
            (env.result().success, env.episode_hash())
        })
        .collect()
}

#[test]
fn a_synthetic_basis_glb_scene_runs_episodes_end_to_end() {
    let render = load_glb(&synthetic_room(false), "room.basis.glb", &StageAxes::default()).unwrap();
    assert_eq!(render.textures, [1, 0, 0], "the Basis texture is decoded");
    // The floor's colours are the texture's at each triangle's centroid UV (x / 1.5, z / 1.5,
    // repeating), the .basis rows flipped as HM3D stores them bottom row first.
    let (w, h, rgba) = decode_basis(&std::fs::read(fixture("basis/rust-logo-etc.basis")).unwrap()).unwrap();
    let floor: Vec<_> =
        render.triangles.iter().filter(|t| render.node_names[t.node].as_deref() == Some("floor")).collect();
    assert_eq!(floor.len(), 2);
    for t in &floor {
        let (u, v) = ([0, 1, 2].map(|k| t.v[k][0] / 1.5), [0, 1, 2].map(|k| t.v[k][2] / 1.5));
        let (u, v) = ((u[0] + u[1] + u[2]) / 3.0, (v[0] + v[1] + v[2]) / 3.0);
        let (x, y) = (((u - u.floor()) * w as f64) as usize, ((v - v.floor()) * h as f64) as usize);
        let i = ((h - 1 - y) * w + x) * 4;
        assert_eq!(t.rgb, [rgba[i], rgba[i + 1], rgba[i + 2]]);
    }
    assert_ne!(floor[0].rgb, floor[1].rgb, "two texels of the logo");
    let semantic = load_glb(&synthetic_room(true), "room.semantic.glb", &StageAxes::default()).unwrap();
    let objects = parse_semantic_txt(SEMANTIC_TXT, "room.semantic.txt").unwrap();
    let build =
        || Arc::new(ImportedWorld::build(&render, Some((&semantic, &objects)), &[], ImportOptions::default()).unwrap());
    let world = build();
    assert_eq!(world.instances.len(), 2);
    let chairs = world.goal(Category::Chair).unwrap();
    assert_eq!(chairs.instances, vec![1]);
    assert!(world.goal(Category::Sofa).is_none());
    // Free space: the room's floor minus 0.18 m around walls, chair and table.
    let (free, main) = world.grid.counts();
    let area = main as f64 * 0.0025;
    let expected = (6.0 - 0.1 - 0.36) * (4.0 - 0.1 - 0.36) - (0.5 + 0.36) * (0.5 + 0.36) - (1.0 + 0.36) * (1.0 + 0.36);
    assert!((area - expected).abs() < 0.6, "free {area} m² against about {expected} m² (corners are rounded)");
    // The wall tops outside the floor are islands of their own (as on a navmesh), not the room.
    assert!(main as f64 > 0.9 * free as f64);
    let episodes = world.episodes(Category::Chair, 4, 0, (1.0, 30.0));
    assert_eq!(episodes.len(), 4);
    let played = play_follower(world.clone(), &episodes);
    assert!(played.iter().all(|(success, _)| *success), "{played:?}");
    // Built again, the same episodes play to the same hashes.
    let again = build();
    assert_eq!(again.episodes(Category::Chair, 4, 0, (1.0, 30.0)), episodes);
    assert_eq!(play_follower(again, &episodes), played);

    let dir = common::scratch().join(format!("vsn-import-{}", std::process::id()));
    let (glb, mesh, txt) = write_synthetic(&dir);
    let top = dir.join("top.png");
    let o = vsn(&[
        "house",
        "import",
        glb.to_str().unwrap(),
        "--semantic-mesh",
        mesh.to_str().unwrap(),
        "--semantic-txt",
        txt.to_str().unwrap(),
        "--agent",
        "follower",
        "--json",
        "--top",
        top.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let doc: Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(doc["textures"]["basis"], 1);
    assert_eq!(doc["summary"]["success"]["mean"], 1.0);
    assert!(vsn::render::Image::read_png(&top).is_ok());
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn habitat_simple_room_follows_its_stage_config_and_runs_an_episode() {
    let glb = std::fs::read(fixture("habitat-sim/simple_room.glb")).unwrap();
    let config = std::fs::read_to_string(fixture("habitat-sim/simple_room.stage_config.json")).unwrap();
    let axes = parse_stage_config(&config, "simple_room.stage_config.json").unwrap();
    assert_eq!((axes.up, axes.front), ([0.0, 0.0, 1.0], [0.0, 1.0, 0.0]));
    let scene = load_glb(&glb, "simple_room.glb", &axes).unwrap();
    assert_eq!(scene.triangles.len(), 84);
    // Z-up turned to y-up: the floor slab ('Cube') lies flat, its top about 0.14 m up.
    let floor_top = scene
        .triangles
        .iter()
        .filter(|t| scene.node_names[t.node].as_deref() == Some("Cube"))
        .flat_map(|t| t.v.iter().map(|p| p[1]))
        .fold(f64::NEG_INFINITY, f64::max);
    assert!((floor_top - 0.145).abs() < 0.01, "{floor_top}");
    let labels = [("Cube.001".to_string(), Category::Chair)];
    let world = Arc::new(ImportedWorld::build(&scene, None, &labels, ImportOptions::default()).unwrap());
    let (_, main) = world.grid.counts();
    assert!(main as f64 * 0.0025 > 90.0, "{} m²", main as f64 * 0.0025);
    // (The slab's quaternion is 90° only to f32 precision: its top tilts by micrometres.)
    assert!((world.eye_height([-3.0, 2.0]) - (floor_top + 0.88)).abs() < 1e-4);
    let episodes = world.episodes(Category::Chair, 3, 0, (1.0, 30.0));
    assert_eq!(episodes.len(), 3);
    assert!(play_follower(world.clone(), &episodes).iter().all(|(s, _)| *s));
    // Without the stage config the floor stands on edge: no free space, and the CLI says so.
    let upright = load_glb(&glb, "simple_room.glb", &StageAxes::default()).unwrap();
    let world = ImportedWorld::build(&upright, None, &labels, ImportOptions::default()).unwrap();
    assert!(world.grid.counts().1 < main / 10);
    let path = fixture("habitat-sim/simple_room.glb");
    common::assert_one_line_error(
        &vsn(&["house", "import", path.to_str().unwrap(), "--label", "Cube.001=chair"]),
        &["simple_room.glb", "chair"],
    );
}

#[test]
fn habitat_stage_floor1_is_scaled_by_its_stage_config() {
    let glb = std::fs::read(fixture("habitat-sim/stage_floor1.glb")).unwrap();
    let config = std::fs::read_to_string(fixture("habitat-sim/stage_floor1.stage_config.json")).unwrap();
    let axes = parse_stage_config(&config, "stage_floor1.stage_config.json").unwrap();
    assert_eq!(axes.scale, [2.0; 3]);
    let scene = load_glb(&glb, "stage_floor1.glb", &axes).unwrap();
    let extent = |a: usize| {
        let vs = scene.triangles.iter().flat_map(|t| t.v.iter().map(move |p| p[a]));
        let (lo, hi) = vs.fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), v| (l.min(v), h.max(v)));
        hi - lo
    };
    // The plane is 20 m across in the file: 40 m once scaled.
    assert!((extent(0) - 40.0).abs() < 0.01 && (extent(2) - 40.0).abs() < 0.01, "{} {}", extent(0), extent(2));
    let world = ImportedWorld::build(&scene, None, &[], ImportOptions::default()).unwrap();
    let (free, main) = world.grid.counts();
    assert!(main > 0 && main <= free);
    eprintln!(
        "stage_floor1: {:.0} m² free, {:.0} m² in the main component",
        free as f64 * 0.0025,
        main as f64 * 0.0025
    );
}

#[test]
fn bad_scene_input_is_a_one_line_error() {
    let dir = common::scratch().join(format!("vsn-import-bad-{}", std::process::id()));
    let (glb, mesh, txt) = write_synthetic(&dir);
    let junk = dir.join("junk.glb");
    std::fs::write(&junk, b"this is not a glb").unwrap();
    let s = |p: &Path| p.to_str().unwrap().to_string();
    common::assert_one_line_error(&vsn(&["house", "import", &s(&junk)]), &["junk.glb", "not a glTF binary"]);
    common::assert_one_line_error(&vsn(&["house", "import", &s(&dir.join("missing.glb"))]), &["missing.glb"]);
    let stage = dir.join("stage.json");
    std::fs::write(&stage, r#"{"up": [0, 0, 2]}"#).unwrap();
    common::assert_one_line_error(&vsn(&["house", "import", &s(&glb), "--stage", &s(&stage)]), &["stage.json", "unit"]);
    std::fs::write(&txt, "HM3D Semantic Annotations\n1,FF0000,\"chair\"\n").unwrap();
    common::assert_one_line_error(
        &vsn(&["house", "import", &s(&glb), "--semantic-mesh", &s(&mesh), "--semantic-txt", &s(&txt)]),
        &["room.semantic.txt", "line 2"],
    );
    common::assert_one_line_error(
        &vsn(&["house", "import", &s(&glb), "--label", "sofa_9=sofa"]),
        &["no node named 'sofa_9'", "chair_1"],
    );
    common::assert_one_line_error(
        &vsn(&["house", "import", &s(&glb), "--goal", "lamp"]),
        &["--goal", "unknown category 'lamp'"],
    );
    common::assert_one_line_error(&vsn(&["house", "import", &s(&glb), "--band", "5,1"]), &["--band", "MIN,MAX"]);
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn habitat_episode_datasets_play_with_their_starts_rotations_and_categories() {
    use std::io::Write;
    let q = |deg: f64| {
        let h = deg.to_radians() / 2.0;
        [0.0, h.sin(), 0.0, h.cos()]
    };
    // Start (1.0, 3.5) sees the chair (x 4.6–5.1, z 1.8–2.3) past the table: the geodesic is the
    // straight line to the nearest point 1 m from the chair's box, an independent figure.
    let straight = (3.6f64.hypot(1.2)) - 1.0;
    let dataset = json!({"episodes": [
        {"episode_id": "7", "scene_id": "room.basis.glb", "object_category": "chair",
         "start_position": [1.0, 0.0, 3.5], "start_rotation": q(0.0), "info": {"geodesic_distance": straight}},
        {"episode_id": 8, "object_category": "lamp", "start_position": [1.0, 0.0, 1.0], "start_rotation": q(0.0)},
        {"object_category": "chair", "start_position": [3.0, 0.0, 3.5], "start_rotation": q(90.0)},
    ]});
    let text = serde_json::to_vec(&dataset).unwrap();
    let mut gz = flate2::write::GzEncoder::new(Vec::new(), flate2::Compression::default());
    gz.write_all(&text).unwrap();
    let gz = gz.finish().unwrap();
    let parsed = parse_objectnav_episodes(&gz, "eps.json.gz").unwrap();
    assert_eq!(parsed, parse_objectnav_episodes(&text, "eps.json").unwrap());
    assert_eq!(
        (parsed[0].episode_id.as_str(), parsed[1].episode_id.as_str(), parsed[2].episode_id.as_str()),
        ("7", "8", "2")
    );
    // Habitat's agent faces −z at rotation 0 (vsn's yaw π/2) and −x after 90° about +y (yaw π).
    assert!((parsed[0].yaw() - std::f64::consts::FRAC_PI_2).abs() < 1e-12);
    assert!((parsed[2].yaw() - std::f64::consts::PI).abs() < 1e-12);
    let render = load_glb(&synthetic_room(false), "room.basis.glb", &StageAxes::default()).unwrap();
    let semantic = load_glb(&synthetic_room(true), "room.semantic.glb", &StageAxes::default()).unwrap();
    let objects = parse_semantic_txt(SEMANTIC_TXT, "room.semantic.txt").unwrap();
    let world = ImportedWorld::build(&render, Some((&semantic, &objects)), &[], ImportOptions::default()).unwrap();
    let episodes = world.episodes_from_habitat(&parsed);
    assert_eq!(episodes.len(), 2, "the lamp episode has no goal here");
    assert!((episodes[0].geodesic - straight).abs() < 0.12, "vsn {} against {straight}", episodes[0].geodesic);
    assert_eq!(episodes[1].yaw, parsed[2].yaw());
    // Through the CLI, with Habitat's figure beside vsn's.
    let dir = common::scratch().join(format!("vsn-import-eps-{}", std::process::id()));
    let (glb, mesh, txt) = write_synthetic(&dir);
    let eps = dir.join("room.json.gz");
    std::fs::write(&eps, &gz).unwrap();
    let s = |p: &Path| p.to_str().unwrap().to_string();
    let o = vsn(&[
        "house",
        "import",
        &s(&glb),
        "--semantic-mesh",
        &s(&mesh),
        "--semantic-txt",
        &s(&txt),
        "--episodes-file",
        &s(&eps),
        "--agent",
        "follower",
        "--json",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let doc: Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(doc["episodes"].as_array().unwrap().len(), 2);
    assert_eq!(doc["episodes"][0]["habitat_geodesic"], json!(straight));
    assert_eq!(doc["summary"]["success"]["mean"], 1.0);
    std::fs::write(&eps, b"{\"episodes\": [{\"object_category\": \"chair\"}]}").unwrap();
    common::assert_one_line_error(
        &vsn(&["house", "import", &s(&glb), "--episodes-file", &s(&eps)]),
        &["room.json.gz", "not an ObjectNav episode dataset"],
    );
    std::fs::remove_dir_all(&dir).unwrap();
}
