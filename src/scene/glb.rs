//! GLB files into world-space triangles: node transforms (matrices or TRS, in f64), the stage
//! axes, and one colour per triangle (the material's base colour times its texture at the
//! triangle's centroid UV times the vertex colours). Textures are decoded by vsn: PNG with the
//! `png` crate, Basis Universal (`image/x-basis`, HM3D's `GOOGLE_texture_basis`, and KTX2 through
//! `KHR_texture_basisu`) with the pure-Rust `basisu` transcoder, rows flipped for `.basis` as HM3D
//! stores them bottom row first; other images (JPEG) are counted and left at the base colour.

use std::collections::BTreeMap;

use super::{ImportedScene, SceneError, StageAxes};

/// One triangle of an imported scene.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SceneTriangle {
    /// Vertices in vsn's frame (y up, metres).
    pub v: [[f64; 3]; 3],
    /// Its colour, before lighting.
    pub rgb: [u8; 3],
    /// The colour of its first vertex (`COLOR_0`), as a semantic mesh marks instances.
    pub vertex_rgb: Option<[u8; 3]>,
    /// The index of the node it came from.
    pub node: usize,
}

/// A decoded texture: RGBA8, row 0 at the top as glTF's UVs expect.
struct Rgba {
    width: usize,
    height: usize,
    pixels: Vec<u8>,
}

impl Rgba {
    /// The texel at (u, v), repeating, nearest.
    fn sample(&self, u: f64, v: f64) -> [f64; 3] {
        let wrap = |t: f64, n: usize| {
            let f = t - t.floor();
            ((f * n as f64) as usize).min(n - 1)
        };
        let (x, y) = (wrap(u, self.width), wrap(v, self.height));
        let i = (y * self.width + x) * 4;
        [0, 1, 2].map(|k| f64::from(self.pixels[i + k]) / 255.0)
    }
}

/// Reads a GLB (`bytes`, named `path` in errors) in the frame `axes` gives.
pub fn load_glb(bytes: &[u8], path: &str, axes: &StageAxes) -> Result<ImportedScene, SceneError> {
    let gltf = match gltf::Gltf::from_slice(bytes) {
        Ok(g) => g,
        // HM3D's GOOGLE_texture_basis leaves textures without a core `source`, which the
        // validator rejects (gltf-rs/gltf#303): parse without it and resolve sources here.
        Err(gltf::Error::Validation(_)) => gltf::Gltf::from_slice_without_validation(bytes)
            .map_err(|e| SceneError::malformed(path, format!("not a glTF binary ({e})")))?,
        Err(e) => return Err(SceneError::malformed(path, format!("not a glTF binary ({e}); accepted: .glb files"))),
    };
    let blob = gltf.blob.as_deref();
    let buffer_data = |buffer: gltf::Buffer| -> Option<&[u8]> {
        match buffer.source() {
            gltf::buffer::Source::Bin => blob,
            gltf::buffer::Source::Uri(_) => None,
        }
    };
    for buffer in gltf.buffers() {
        if buffer_data(buffer.clone()).is_none() {
            return Err(SceneError::malformed(
                path,
                format!(
                    "buffer {} is an external or data URI (accepted: a .glb whose buffer is its binary chunk)",
                    buffer.index()
                ),
            ));
        }
    }
    let json = gltf.document.as_json();
    let mut textures = [0usize; 3];
    let mut decoded: BTreeMap<usize, Option<Rgba>> = BTreeMap::new();
    for texture in gltf.textures() {
        let image_index = texture_image(json, texture.index());
        let image = image_index.and_then(|i| gltf.images().nth(i));
        let rgba = match image.map(|im| im.source()) {
            Some(gltf::image::Source::View { view, mime_type }) => {
                let data = buffer_data(view.buffer()).expect("checked above");
                let bytes = data.get(view.offset()..view.offset() + view.length()).ok_or_else(|| {
                    SceneError::malformed(path, format!("texture {}: its buffer view is out of range", texture.index()))
                })?;
                decode_image(bytes, mime_type, path, texture.index(), &mut textures)?
            }
            _ => {
                textures[2] += 1;
                None
            }
        };
        decoded.insert(texture.index(), rgba);
    }
    let mut triangles = Vec::new();
    let node_names: Vec<Option<String>> = gltf.nodes().map(|n| n.name().map(str::to_string)).collect();
    let scene = gltf.default_scene().or_else(|| gltf.scenes().next());
    let roots: Vec<gltf::Node> = match scene {
        Some(s) => s.nodes().collect(),
        None => gltf.nodes().collect(),
    };
    let mut stack: Vec<(gltf::Node, [[f64; 4]; 4])> = roots.into_iter().map(|n| (n, IDENTITY)).collect();
    while let Some((node, parent)) = stack.pop() {
        let world = multiply(&parent, &local_matrix(&node.transform()));
        if let Some(mesh) = node.mesh() {
            for primitive in mesh.primitives() {
                if primitive.mode() != gltf::mesh::Mode::Triangles {
                    continue;
                }
                read_primitive(&primitive, &world, axes, node.index(), &decoded, blob, &mut triangles, path)?;
            }
        }
        for child in node.children() {
            stack.push((child, world));
        }
    }
    // Nodes were visited from a stack; put triangles in node order so the result does not
    // depend on traversal details.
    triangles.sort_by_key(|t: &SceneTriangle| t.node);
    Ok(ImportedScene { triangles, node_names, textures })
}

/// The image a texture shows: its core `source` when valid, else the source in its
/// `GOOGLE_texture_basis` or `KHR_texture_basisu` extension.
fn texture_image(json: &gltf::json::Root, texture: usize) -> Option<usize> {
    let t = json.textures.get(texture)?;
    let core = t.source.value();
    if core < json.images.len() {
        return Some(core);
    }
    let ext = t.extensions.as_ref()?;
    ["GOOGLE_texture_basis", "KHR_texture_basisu"]
        .iter()
        .find_map(|name| ext.others.get(*name)?.get("source")?.as_u64())
        .map(|i| i as usize)
        .filter(|&i| i < json.images.len())
}

/// Decodes PNG and Basis images; counts the rest as not decoded.
fn decode_image(
    bytes: &[u8],
    mime: &str,
    path: &str,
    texture: usize,
    counts: &mut [usize; 3],
) -> Result<Option<Rgba>, SceneError> {
    let bad = |what: String| SceneError::malformed(path, format!("texture {texture}: {what}"));
    match mime {
        "image/x-basis" | "image/ktx2" => {
            let (w, h, rgba) = decode_basis(bytes).map_err(bad)?;
            // HM3D's .basis images are stored bottom row first: flip them for glTF's UVs.
            let flip = mime == "image/x-basis";
            let mut pixels = Vec::with_capacity(w * h * 4);
            for y in 0..h {
                let row = if flip { h - 1 - y } else { y };
                pixels.extend_from_slice(&rgba[row * w * 4..(row + 1) * w * 4]);
            }
            counts[0] += 1;
            Ok(Some(Rgba { width: w, height: h, pixels }))
        }
        "image/png" => {
            let image = crate::render::Image::from_png(bytes).map_err(|e| bad(format!("bad PNG ({e})")))?;
            let pixels = image.rgb.chunks(3).flat_map(|c| [c[0], c[1], c[2], 255]).collect();
            counts[1] += 1;
            Ok(Some(Rgba { width: image.width, height: image.height, pixels }))
        }
        _ => {
            counts[2] += 1;
            Ok(None)
        }
    }
}

/// Transcodes a Basis Universal image (`.basis` or `.ktx2`), level 0, to RGBA8 rows as stored:
/// (width, height, pixels).
pub fn decode_basis(bytes: &[u8]) -> Result<(usize, usize, Vec<u8>), String> {
    let t = basisu::Transcoder::new(bytes).map_err(|e| format!("not a Basis Universal file ({e:?})"))?;
    let (w, h) = t.base_dimensions();
    let rgba = t
        .transcode(0, basisu::TargetFormat::Rgba32, basisu::DecodeFlags::NONE)
        .map_err(|e| format!("Basis transcoding failed ({e:?})"))?;
    let (w, h) = (w as usize, h as usize);
    if rgba.len() < w * h * 4 || w == 0 || h == 0 {
        return Err(format!("a Basis image of {w}x{h} gave {} bytes", rgba.len()));
    }
    Ok((w, h, rgba))
}

const IDENTITY: [[f64; 4]; 4] =
    [[1.0, 0.0, 0.0, 0.0], [0.0, 1.0, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0], [0.0, 0.0, 0.0, 1.0]];

/// A node's local matrix, column-major as glTF stores it, in f64 (no trigonometry: TRS uses
/// the quaternion's products).
fn local_matrix(t: &gltf::scene::Transform) -> [[f64; 4]; 4] {
    match t {
        gltf::scene::Transform::Matrix { matrix } => matrix.map(|c| c.map(f64::from)),
        gltf::scene::Transform::Decomposed { translation, rotation, scale } => {
            let [x, y, z, w] = rotation.map(f64::from);
            let [sx, sy, sz] = scale.map(f64::from);
            let r = [
                [1.0 - 2.0 * (y * y + z * z), 2.0 * (x * y + z * w), 2.0 * (x * z - y * w)],
                [2.0 * (x * y - z * w), 1.0 - 2.0 * (x * x + z * z), 2.0 * (y * z + x * w)],
                [2.0 * (x * z + y * w), 2.0 * (y * z - x * w), 1.0 - 2.0 * (x * x + y * y)],
            ];
            let [tx, ty, tz] = translation.map(f64::from);
            [
                [r[0][0] * sx, r[0][1] * sx, r[0][2] * sx, 0.0],
                [r[1][0] * sy, r[1][1] * sy, r[1][2] * sy, 0.0],
                [r[2][0] * sz, r[2][1] * sz, r[2][2] * sz, 0.0],
                [tx, ty, tz, 1.0],
            ]
        }
    }
}

/// `a · b` for column-major 4×4 matrices.
fn multiply(a: &[[f64; 4]; 4], b: &[[f64; 4]; 4]) -> [[f64; 4]; 4] {
    let mut out = [[0.0; 4]; 4];
    for (c, column) in out.iter_mut().enumerate() {
        for (r, value) in column.iter_mut().enumerate() {
            *value = (0..4).map(|k| a[k][r] * b[c][k]).sum();
        }
    }
    out
}

fn apply(m: &[[f64; 4]; 4], p: [f32; 3]) -> [f64; 3] {
    let p = p.map(f64::from);
    [0, 1, 2].map(|r| m[0][r] * p[0] + m[1][r] * p[1] + m[2][r] * p[2] + m[3][r])
}

#[allow(clippy::too_many_arguments)]
fn read_primitive(
    primitive: &gltf::Primitive,
    world: &[[f64; 4]; 4],
    axes: &StageAxes,
    node: usize,
    decoded: &BTreeMap<usize, Option<Rgba>>,
    blob: Option<&[u8]>,
    out: &mut Vec<SceneTriangle>,
    path: &str,
) -> Result<(), SceneError> {
    // Every buffer was checked to be the binary chunk.
    let reader = primitive.reader(|_| blob);
    let positions: Vec<[f32; 3]> = reader
        .read_positions()
        .ok_or_else(|| SceneError::malformed(path, format!("node {node}: a triangle primitive without POSITION")))?
        .collect();
    let indices: Vec<u32> = match reader.read_indices() {
        Some(i) => i.into_u32().collect(),
        None => (0..positions.len() as u32).collect(),
    };
    let material = primitive.material();
    let pbr = material.pbr_metallic_roughness();
    let factor = pbr.base_color_factor().map(f64::from);
    let texture = pbr.base_color_texture();
    let uvs: Option<Vec<[f32; 2]>> =
        texture.as_ref().and_then(|t| reader.read_tex_coords(t.tex_coord())).map(|c| c.into_f32().collect());
    let image = texture.as_ref().and_then(|t| decoded.get(&t.texture().index())).and_then(Option::as_ref);
    let colours: Option<Vec<[u8; 3]>> = reader.read_colors(0).map(|c| c.into_rgb_u8().collect());
    for tri in indices.chunks_exact(3) {
        let [a, b, c] = [tri[0], tri[1], tri[2]].map(|i| i as usize);
        if a.max(b).max(c) >= positions.len() {
            return Err(SceneError::malformed(
                path,
                format!("node {node}: an index past the {} vertices", positions.len()),
            ));
        }
        let v = [a, b, c].map(|i| axes.to_world(apply(world, positions[i])));
        let mut rgb = [factor[0], factor[1], factor[2]];
        let corner_uvs = uvs.as_ref().map(|uvs| (uvs.get(a), uvs.get(b), uvs.get(c)));
        if let (Some(image), Some((Some(ua), Some(ub), Some(uc)))) = (image, corner_uvs) {
            let u = (f64::from(ua[0]) + f64::from(ub[0]) + f64::from(uc[0])) / 3.0;
            let w = (f64::from(ua[1]) + f64::from(ub[1]) + f64::from(uc[1])) / 3.0;
            let t = image.sample(u, w);
            rgb = [rgb[0] * t[0], rgb[1] * t[1], rgb[2] * t[2]];
        }
        let vertex_rgb = colours.as_ref().and_then(|c| c.get(a).copied());
        if let Some((Some(ca), Some(cb), Some(cc))) = colours.as_ref().map(|cs| (cs.get(a), cs.get(b), cs.get(c))) {
            for (k, channel) in rgb.iter_mut().enumerate() {
                *channel *= (f64::from(ca[k]) + f64::from(cb[k]) + f64::from(cc[k])) / (3.0 * 255.0);
            }
        }
        let rgb = rgb.map(|x| (x.clamp(0.0, 1.0) * 255.0).round() as u8);
        out.push(SceneTriangle { v, rgb, vertex_rgb, node });
    }
    Ok(())
}
