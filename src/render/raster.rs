//! The software rasteriser: camera transform, back-face culling by normal, near-plane
//! clipping, perspective-correct interpolation, depth buffer, trilinear textures and
//! supersampling. All per-sample arithmetic is plain IEEE f32/f64 in a fixed order (Rust never
//! contracts to FMA), and nothing depends on threads, so pixels are identical everywhere.

use super::image::Image;
use super::mesh::{Material, Triangle, dot, sub};
use super::texture::{MazeTextures, Texture};

/// A pinhole camera looking along `forward`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Camera {
    /// Eye position.
    pub eye: [f64; 3],
    /// Unit view direction.
    pub forward: [f64; 3],
    /// Unit right vector.
    pub right: [f64; 3],
    /// Unit up vector.
    pub up: [f64; 3],
    /// Vertical field of view, degrees.
    pub fov_y_deg: f64,
    /// Near clipping distance.
    pub near: f64,
    /// Far clipping distance.
    pub far: f64,
}

/// A vertex in camera space with its attributes.
#[derive(Clone, Copy, Debug)]
struct CamVertex {
    x: f64,
    y: f64,
    z: f64,
    u: f64,
    v: f64,
    light: f64,
}

fn lerp_vertex(a: &CamVertex, b: &CamVertex, t: f64) -> CamVertex {
    let l = |p: f64, q: f64| p + (q - p) * t;
    CamVertex {
        x: l(a.x, b.x),
        y: l(a.y, b.y),
        z: l(a.z, b.z),
        u: l(a.u, b.u),
        v: l(a.v, b.v),
        light: l(a.light, b.light),
    }
}

/// Sutherland–Hodgman against `z ≥ near`.
fn clip_near(poly: &[CamVertex], near: f64) -> Vec<CamVertex> {
    let mut out = Vec::with_capacity(poly.len() + 1);
    for i in 0..poly.len() {
        let (a, b) = (&poly[i], &poly[(i + 1) % poly.len()]);
        let (ina, inb) = (a.z >= near, b.z >= near);
        if ina {
            out.push(*a);
        }
        if ina != inb {
            out.push(lerp_vertex(a, b, (near - a.z) / (b.z - a.z)));
        }
    }
    out
}

/// A screen-space vertex: sample coordinates plus attributes divided by depth.
#[derive(Clone, Copy, Debug)]
struct ScreenVertex {
    sx: f64,
    sy: f64,
    iw: f64,
    uw: f64,
    vw: f64,
    lw: f64,
}

/// An attribute's plane over the sample grid: `value = c + dx·x + dy·y` at sample (x, y).
#[derive(Clone, Copy, Debug)]
struct Plane {
    c: f32,
    dx: f32,
    dy: f32,
}

impl Plane {
    fn new(p: [&ScreenVertex; 3], f: impl Fn(&ScreenVertex) -> f64) -> Plane {
        let (a, b, c) = (p[0], p[1], p[2]);
        let (x1, y1, x2, y2) = (b.sx - a.sx, b.sy - a.sy, c.sx - a.sx, c.sy - a.sy);
        let det = x1 * y2 - x2 * y1;
        let (f1, f2) = (f(b) - f(a), f(c) - f(a));
        let dx = (f1 * y2 - f2 * y1) / det;
        let dy = (x1 * f2 - x2 * f1) / det;
        Plane { c: (f(a) - dx * a.sx - dy * a.sy) as f32, dx: dx as f32, dy: dy as f32 }
    }

    fn at(&self, x: f32, y: f32) -> f32 {
        self.c + self.dx * x + self.dy * y
    }
}

/// Deterministic log2 (piecewise linear between powers of two, error < 0.09), enough to
/// pick mip levels.
fn log2_approx(x: f32) -> f32 {
    let bits = x.to_bits();
    let exponent = ((bits >> 23) & 0xff) as i32 - 127;
    let mantissa = f32::from_bits((bits & 0x007f_ffff) | 0x3f80_0000);
    exponent as f32 + (mantissa - 1.0)
}

/// Colour and depth buffers over the supersampled grid.
struct Target {
    width: usize,
    height: usize,
    /// Sample colours, 0..=255 as f32 (quantised once, when samples are averaged).
    color: Vec<[f32; 3]>,
    depth: Vec<f32>,
}

/// Renders `triangles` from `camera` into a `width × height` image with `ss × ss` samples per
/// pixel, over a background of `clear`.
pub fn render(
    triangles: &[Triangle],
    textures: &MazeTextures,
    camera: &Camera,
    (width, height, ss): (usize, usize, usize),
    clear: [u8; 3],
) -> Image {
    let (sw, sh) = (width * ss, height * ss);
    let mut target =
        Target { width: sw, height: sh, color: vec![clear.map(f32::from); sw * sh], depth: vec![0.0; sw * sh] };
    let fy = 1.0 / core_math::tan(camera.fov_y_deg.to_radians() / 2.0);
    let fx = fy * sh as f64 / sw as f64;

    // Front-facing triangles in camera space, in an order that lets the depth test reject
    // hidden samples before they are shaded: flat-coloured objects, then walls, then floors and
    // ceilings (which, seen from inside a room, never hide a wall), each nearest first.
    let mut visible: Vec<((u8, f64), &Triangle, [CamVertex; 3])> = triangles
        .iter()
        .filter(|t| dot(t.normal, sub(camera.eye, t.v[0].pos)) > 0.0)
        .filter_map(|t| {
            let cv = t.v.map(|v| {
                let d = sub(v.pos, camera.eye);
                let scale = texture_of(textures, t.material).map_or(1.0, |tex| 1.0 / f64::from(tex.metres));
                CamVertex {
                    x: dot(d, camera.right),
                    y: dot(d, camera.up),
                    z: dot(d, camera.forward),
                    u: v.uv[0] * scale,
                    v: v.uv[1] * scale,
                    light: v.light,
                }
            });
            let nearest = cv.iter().map(|v| v.z).fold(f64::INFINITY, f64::min);
            let farthest = cv.iter().map(|v| v.z).fold(f64::NEG_INFINITY, f64::max);
            let layer = match t.material {
                Material::Flat(_) => 0,
                Material::Wall => 1,
                Material::Floor | Material::Ceiling => 2,
            };
            (farthest >= camera.near && nearest <= camera.far).then_some(((layer, nearest), t, cv))
        })
        .collect();
    visible.sort_by(|a, b| a.0.0.cmp(&b.0.0).then(a.0.1.total_cmp(&b.0.1)));

    for (_, tri, cv) in &visible {
        let poly = clip_near(cv, camera.near);
        let screen: Vec<ScreenVertex> = poly
            .iter()
            .map(|v| {
                let iw = 1.0 / v.z;
                ScreenVertex {
                    sx: (v.x * fx * iw + 1.0) * 0.5 * sw as f64,
                    sy: (1.0 - v.y * fy * iw) * 0.5 * sh as f64,
                    iw,
                    uw: v.u * iw,
                    vw: v.v * iw,
                    lw: v.light * iw,
                }
            })
            .collect();
        for k in 1..screen.len().saturating_sub(1) {
            draw_triangle(
                &mut target,
                [&screen[0], &screen[k], &screen[k + 1]],
                tri.material,
                textures,
                1.0 / camera.far,
            );
        }
    }
    resolve(&target, width, height, ss)
}

fn texture_of(textures: &MazeTextures, material: Material) -> Option<&Texture> {
    match material {
        Material::Wall => Some(&textures.wall),
        Material::Floor => Some(&textures.floor),
        Material::Ceiling => Some(&textures.ceiling),
        Material::Flat(_) => None,
    }
}

fn draw_triangle(target: &mut Target, p: [&ScreenVertex; 3], material: Material, textures: &MazeTextures, min_iw: f64) {
    let area = (p[1].sx - p[0].sx) * (p[2].sy - p[0].sy) - (p[2].sx - p[0].sx) * (p[1].sy - p[0].sy);
    if area == 0.0 || !area.is_finite() {
        return;
    }
    // Edge functions E(x, y) = a·x + b·y + c, oriented so the inside is E ≥ 0.
    let sign = area.signum();
    let edges = [(0, 1), (1, 2), (2, 0)].map(|(i, j)| {
        let (a, b) = (p[i], p[j]);
        let ea = -(b.sy - a.sy) * sign;
        let eb = (b.sx - a.sx) * sign;
        (ea, eb, -(ea * a.sx + eb * a.sy))
    });
    let min_y = p.iter().map(|v| v.sy).fold(f64::INFINITY, f64::min);
    let max_y = p.iter().map(|v| v.sy).fold(f64::NEG_INFINITY, f64::max);
    let y0 = ((min_y - 0.5).ceil().max(0.0)) as usize;
    let y1 = ((max_y - 0.5).floor().min(target.height as f64 - 1.0)) as i64;
    if y1 < y0 as i64 {
        return;
    }
    let iw = Plane::new(p, |v| v.iw);
    let uw = Plane::new(p, |v| v.uw);
    let vw = Plane::new(p, |v| v.vw);
    let lw = Plane::new(p, |v| v.lw);
    let texture = texture_of(textures, material);
    let texels = texture.map_or(1.0, |t| t.size() as f32);
    let texels2 = texels * texels;
    let min_iw = min_iw as f32;
    let flat = match material {
        Material::Flat(c) => c.map(f32::from),
        _ => [255.0; 3],
    };
    for y in y0..=y1 as usize {
        let fy = y as f64 + 0.5;
        // The row's span: intersect the three half-planes, widened by a hair so that samples
        // exactly on a shared edge are never lost (the depth test settles double hits).
        let (mut lo, mut hi) = (0.5f64, target.width as f64 - 0.5);
        for &(ea, eb, ec) in &edges {
            let rest = eb * fy + ec;
            if ea > 0.0 {
                lo = lo.max(-rest / ea - 1e-7);
            } else if ea < 0.0 {
                hi = hi.min(-rest / ea + 1e-7);
            } else if rest < 0.0 {
                lo = f64::INFINITY;
            }
        }
        if lo > hi {
            continue;
        }
        let (x0, x1) = ((lo - 0.5).ceil() as usize, (hi - 0.5).floor() as usize);
        let sy = fy as f32;
        let row = y * target.width;
        for x in x0..=x1.min(target.width - 1) {
            let sx = x as f32 + 0.5;
            let depth = iw.at(sx, sy);
            let slot = row + x;
            if depth <= target.depth[slot] || depth < min_iw {
                continue;
            }
            target.depth[slot] = depth;
            let w = 1.0 / depth;
            let light = lw.at(sx, sy) * w;
            let rgb = match texture {
                None => [flat[0] * light, flat[1] * light, flat[2] * light],
                Some(tex) => {
                    let u = uw.at(sx, sy) * w;
                    let v = vw.at(sx, sy) * w;
                    // Texel footprint from the screen-space derivatives of u and v.
                    let dudx = (uw.dx - u * iw.dx) * w;
                    let dvdx = (vw.dx - v * iw.dx) * w;
                    let dudy = (uw.dy - u * iw.dy) * w;
                    let dvdy = (vw.dy - v * iw.dy) * w;
                    let rho2 = (dudx * dudx + dvdx * dvdx).max(dudy * dudy + dvdy * dvdy) * texels2;
                    let lod = 0.5 * log2_approx(rho2.max(1e-12));
                    let t = tex.sample(u, v, lod);
                    let scale = 255.0 * light;
                    [t[0] * scale, t[1] * scale, t[2] * scale]
                }
            };
            target.color[slot] = rgb;
        }
    }
}

/// Averages each `ss × ss` block of samples (in row order) and rounds to a byte.
fn resolve(target: &Target, width: usize, height: usize, ss: usize) -> Image {
    let scale = 1.0 / (ss * ss) as f32;
    let mut rgb = Vec::with_capacity(width * height * 3);
    for y in 0..height {
        for x in 0..width {
            let mut sum = [0.0f32; 3];
            for dy in 0..ss {
                let row = (y * ss + dy) * target.width + x * ss;
                for sample in &target.color[row..row + ss] {
                    for k in 0..3 {
                        sum[k] += sample[k];
                    }
                }
            }
            for s in sum {
                rgb.push((s * scale + 0.5).clamp(0.0, 255.0) as u8);
            }
        }
    }
    Image { width, height, rgb }
}
