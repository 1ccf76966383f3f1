//! The general triangle path: flat-coloured triangles, a pinhole camera with yaw and pitch,
//! near-plane clipping, a depth buffer with perspective-correct depth (1/z interpolated in
//! screen space) and an instance buffer beside the colours.
//!
//! Determinism: every value is plain IEEE-754 f64 arithmetic in a fixed order (no fused
//! multiply-add, no threads inside a frame, triangles drawn in mesh order, ties in depth kept
//! by the earlier triangle), so a frame is bit-identical on any thread count and in debug
//! and release builds. A row's pixels are tested [`LANES`] at a time, each lane doing the
//! scalar arithmetic; the same code is compiled for AVX-512, for AVX2 and for the baseline and
//! chosen at run time ([`super::simd_paths`]), and the three give the same bits (the compiler
//! widens the lanes, it does not reorder or fuse their operations).

use super::Image;

/// A triangle with one colour and the instance id it shows in the instance view (0: none).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Triangle {
    /// Vertices in world coordinates (x, y up, z).
    pub v: [[f64; 3]; 3],
    /// The outward normal of a one-sided triangle (skipped when seen from behind), or zero
    /// for a two-sided one.
    pub normal: [f64; 3],
    /// Its colour (lighting already applied).
    pub rgb: [u8; 3],
    /// Instance id of the object it belongs to.
    pub instance: u32,
}

/// A list of triangles.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Mesh {
    /// The triangles, in drawing order.
    pub triangles: Vec<Triangle>,
}

/// A pinhole camera: yaw 0 looks along +x and positive yaw turns left (the agent's
/// convention); positive pitch looks up.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Camera {
    /// The eye's position.
    pub eye: [f64; 3],
    /// Yaw in radians.
    pub yaw: f64,
    /// Pitch in radians.
    pub pitch: f64,
    /// Horizontal field of view in degrees.
    pub hfov_deg: f64,
    /// Image width in pixels.
    pub width: usize,
    /// Image height in pixels.
    pub height: usize,
}

/// A rendered frame: the colours and, per pixel, the instance id seen there.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Frame {
    /// The RGB image.
    pub image: Image,
    /// Instance ids, row-major (0 where no object is seen).
    pub instances: Vec<u32>,
}

/// Distance of the near clipping plane in metres.
const NEAR: f64 = 0.02;

/// A vertex in camera space: right, up, depth.
type CamVertex = [f64; 3];

/// The camera's basis: right, up and forward unit vectors (CORE-MATH's sin and cos).
fn basis(camera: &Camera) -> [[f64; 3]; 3] {
    let (cy, sy) = (core_math::cos(camera.yaw), core_math::sin(camera.yaw));
    let (cp, sp) = (core_math::cos(camera.pitch), core_math::sin(camera.pitch));
    let forward = [cy * cp, sp, -sy * cp];
    let right = [sy, 0.0, cy];
    let up = [-cy * sp, cp, sy * sp];
    [right, up, forward]
}

/// Pixels of a row tested together.
const LANES: usize = 8;

/// Draws `mesh` from `camera` over a `background` colour, on the widest vector unit this
/// process may use (the same bits on each).
pub fn rasterize(mesh: &Mesh, camera: &Camera, background: [u8; 3]) -> Frame {
    rasterize_some(mesh, None, camera, background)
}

/// [`rasterize`] drawing only the triangles `drawn` marks (all of them with `None`).
pub(super) fn rasterize_some(mesh: &Mesh, drawn: Option<&[bool]>, camera: &Camera, background: [u8; 3]) -> Frame {
    #[cfg(target_arch = "x86_64")]
    {
        if super::avx2::avx512_available() {
            // SAFETY: the CPU has AVX-512 F, DQ and VL (checked at run time).
            return unsafe { rasterize_avx512(mesh, drawn, camera, background) };
        }
        if super::avx2::available() {
            // SAFETY: the CPU has AVX2 (checked at run time).
            return unsafe { rasterize_avx2(mesh, drawn, camera, background) };
        }
    }
    rasterize_lanes(mesh, drawn, camera, background)
}

/// [`rasterize_lanes`] compiled for AVX-512.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f,avx512dq,avx512vl")]
fn rasterize_avx512(mesh: &Mesh, drawn: Option<&[bool]>, camera: &Camera, background: [u8; 3]) -> Frame {
    rasterize_lanes(mesh, drawn, camera, background)
}

/// [`rasterize_lanes`] compiled for AVX2.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn rasterize_avx2(mesh: &Mesh, drawn: Option<&[bool]>, camera: &Camera, background: [u8; 3]) -> Frame {
    rasterize_lanes(mesh, drawn, camera, background)
}

/// The rasteriser itself, inlined into each of its compilations.
#[inline(always)]
fn rasterize_lanes(mesh: &Mesh, drawn: Option<&[bool]>, camera: &Camera, background: [u8; 3]) -> Frame {
    let (w, h) = (camera.width, camera.height);
    let mut image = Image::filled(w, h, background);
    let mut instances = vec![0u32; w * h];
    let mut depth = vec![0.0f64; w * h];
    let focal = (w as f64 / 2.0) / core_math::tan(camera.hfov_deg.to_radians() / 2.0);
    let [right, up, forward] = basis(camera);
    let to_camera = |p: &[f64; 3]| -> CamVertex {
        let d = [p[0] - camera.eye[0], p[1] - camera.eye[1], p[2] - camera.eye[2]];
        let dot = |a: &[f64; 3]| d[0] * a[0] + d[1] * a[1] + d[2] * a[2];
        [dot(&right), dot(&up), dot(&forward)]
    };
    let target = Target { width: w, height: h, focal };
    let mut buffers = Buffers { image: &mut image.rgb, instances: &mut instances, depth: &mut depth };
    for (i, t) in mesh.triangles.iter().enumerate() {
        if drawn.is_some_and(|drawn| !drawn[i]) {
            continue;
        }
        let n = t.normal;
        let facing = (camera.eye[0] - t.v[0][0]) * n[0]
            + (camera.eye[1] - t.v[0][1]) * n[1]
            + (camera.eye[2] - t.v[0][2]) * n[2];
        if n != [0.0; 3] && facing <= 0.0 {
            continue;
        }
        let cam = t.v.map(|p| to_camera(&p));
        if cam.iter().all(|v| v[2] < NEAR) {
            continue;
        }
        let (poly, n) = clip_near(&cam);
        for k in 1..n.saturating_sub(1) {
            target.fill([poly[0], poly[k], poly[k + 1]], t, &mut buffers);
        }
    }
    Frame { image, instances }
}

/// The part of a triangle in front of the near plane: its vertices and how many (0, 3 or 4).
#[inline(always)]
fn clip_near(tri: &[CamVertex; 3]) -> ([CamVertex; 4], usize) {
    let (mut out, mut n) = ([[0.0; 3]; 4], 0);
    for i in 0..3 {
        let (a, b) = (tri[i], tri[(i + 1) % 3]);
        let (ina, inb) = (a[2] >= NEAR, b[2] >= NEAR);
        if ina {
            out[n] = a;
            n += 1;
        }
        if ina != inb {
            let t = (NEAR - a[2]) / (b[2] - a[2]);
            out[n] = [a[0] + (b[0] - a[0]) * t, a[1] + (b[1] - a[1]) * t, NEAR];
            n += 1;
        }
    }
    (out, n)
}

/// The image being drawn.
struct Target {
    width: usize,
    height: usize,
    focal: f64,
}

struct Buffers<'a> {
    image: &'a mut [u8],
    instances: &'a mut [u32],
    depth: &'a mut [f64],
}

impl Target {
    /// Fills one clipped triangle: pixel centres inside it (edge functions with the top-left
    /// rule on exact ties), nearer than what is drawn (larger 1/z).
    #[inline(always)]
    fn fill(&self, tri: [CamVertex; 3], t: &Triangle, buf: &mut Buffers) {
        let (hw, hh) = (self.width as f64 / 2.0, self.height as f64 / 2.0);
        let s = tri.map(|v| {
            let inv = 1.0 / v[2];
            [hw + self.focal * v[0] * inv, hh - self.focal * v[1] * inv, inv]
        });
        let area = (s[1][0] - s[0][0]) * (s[2][1] - s[0][1]) - (s[1][1] - s[0][1]) * (s[2][0] - s[0][0]);
        if area == 0.0 || !area.is_finite() {
            return;
        }
        // Orient so that the area is positive: inside is then every edge function >= 0.
        let s = if area < 0.0 { [s[0], s[2], s[1]] } else { s };
        let area = area.abs();
        let min_x = s.iter().map(|v| v[0]).fold(f64::INFINITY, f64::min).max(0.0);
        let max_x = s.iter().map(|v| v[0]).fold(f64::NEG_INFINITY, f64::max).min(self.width as f64);
        let min_y = s.iter().map(|v| v[1]).fold(f64::INFINITY, f64::min).max(0.0);
        let max_y = s.iter().map(|v| v[1]).fold(f64::NEG_INFINITY, f64::max).min(self.height as f64);
        if min_x >= max_x || min_y >= max_y {
            return;
        }
        let (x0, x1) = ((min_x - 0.5).ceil().max(0.0) as usize, ((max_x - 0.5).floor() as usize).min(self.width - 1));
        let (y0, y1) = ((min_y - 0.5).ceil().max(0.0) as usize, ((max_y - 0.5).floor() as usize).min(self.height - 1));
        let edges = [(s[1], s[2]), (s[2], s[0]), (s[0], s[1])];
        let top_left: [bool; 3] = edges.map(|(a, b)| {
            let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
            (dy == 0.0 && dx < 0.0) || dy > 0.0
        });
        for y in y0..=y1 {
            let py = y as f64 + 0.5;
            // Each edge function is linear along the row: E = a·px + b. The span where all
            // three are >= 0 bounds the pixels tested; the exact test below decides each one
            // (so the span only saves work and never changes a pixel).
            let (mut lo, mut hi) = (x0 as f64, x1 as f64 + 1.0);
            for (a, b) in edges {
                let slope = -(b[1] - a[1]);
                let offset = (b[0] - a[0]) * (py - a[1]) + (b[1] - a[1]) * a[0];
                if slope > 0.0 {
                    lo = lo.max(-offset / slope - 1.0);
                } else if slope < 0.0 {
                    hi = hi.min(-offset / slope + 1.0);
                } else if offset < 0.0 {
                    hi = lo;
                }
            }
            if lo >= hi || lo.is_nan() || hi.is_nan() {
                continue;
            }
            let (sx0, sx1) = ((lo - 0.5).floor().max(x0 as f64) as usize, ((hi - 0.5).ceil().min(x1 as f64)) as usize);
            // Each edge function at this row: `c − dy·(px − ox)`, negated for a reversed edge
            // (`c` is the same product for every pixel of the row).
            let rows = edges.map(|(a, b)| EdgeRow::new(a, b, py));
            let mut x = sx0;
            while x <= sx1 {
                let mut px = [0.0; LANES];
                for (l, p) in px.iter_mut().enumerate() {
                    *p = (x + l) as f64 + 0.5;
                }
                let mut inside = [true; LANES];
                let mut e = [[0.0; LANES]; 3];
                for k in 0..3 {
                    let v = rows[k].at(&px);
                    for l in 0..LANES {
                        inside[l] &= !(v[l] < 0.0 || (v[l] == 0.0 && !top_left[k]));
                    }
                    e[k] = v;
                }
                let mut inv_z = [0.0; LANES];
                for l in 0..LANES {
                    inv_z[l] = (e[0][l] * s[0][2] + e[1][l] * s[1][2] + e[2][l] * s[2][2]) / area;
                }
                for l in 0..LANES.min(sx1 + 1 - x) {
                    let i = y * self.width + x + l;
                    if inside[l] && inv_z[l] > buf.depth[i] {
                        buf.depth[i] = inv_z[l];
                        buf.instances[i] = t.instance;
                        buf.image[i * 3..i * 3 + 3].copy_from_slice(&t.rgb);
                    }
                }
                x += LANES;
            }
        }
    }
}

/// One edge function along one row of pixel centres, with its row's term and its endpoint order
/// worked out once. The edge function of `a → b` at (px, py) is positive on its left in screen
/// space; it is always evaluated from the lexicographically smaller endpoint (and negated for
/// the other direction), so the two triangles sharing an edge get exactly opposite values and a
/// pixel on it is never dropped by both (rounding) nor drawn by both (the top-left rule on
/// exact zeros).
struct EdgeRow {
    /// `(b.x − a.x) · (py − a.y)` from the edge's first endpoint in lexicographic order.
    c: f64,
    /// That endpoint's x and `b.y − a.y` from it.
    ox: f64,
    dy: f64,
    /// Whether the edge runs from the larger endpoint (its function is negated).
    reversed: bool,
}

impl EdgeRow {
    #[inline(always)]
    fn new(a: [f64; 3], b: [f64; 3], py: f64) -> EdgeRow {
        let ((o, p), reversed) = if (a[0], a[1]) <= (b[0], b[1]) { ((a, b), false) } else { ((b, a), true) };
        EdgeRow { c: (p[0] - o[0]) * (py - o[1]), ox: o[0], dy: p[1] - o[1], reversed }
    }

    /// The function at the pixel centres `px` of the row.
    #[inline(always)]
    fn at(&self, px: &[f64; LANES]) -> [f64; LANES] {
        let mut v = [0.0; LANES];
        for (v, &x) in v.iter_mut().zip(px) {
            *v = self.c - self.dy * (x - self.ox);
        }
        if self.reversed {
            for v in &mut v {
                *v = -*v;
            }
        }
        v
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The edge function pixel by pixel, as the rasteriser computed it before it took a row's
    /// pixels [`LANES`] at a time: the reference [`EdgeRow`] must match bit for bit.
    fn edge_function(a: [f64; 3], b: [f64; 3], px: f64, py: f64) -> f64 {
        if (a[0], a[1]) <= (b[0], b[1]) {
            (b[0] - a[0]) * (py - a[1]) - (b[1] - a[1]) * (px - a[0])
        } else {
            -((a[0] - b[0]) * (py - b[1]) - (a[1] - b[1]) * (px - b[0]))
        }
    }

    #[test]
    fn a_row_of_edge_functions_is_the_pixel_by_pixel_one_bit_for_bit() {
        use crate::seed::{Draws, SeedTree};
        let mut rng = SeedTree::new(0).child("edge-rows").stream();
        let mut coordinate = || (rng.randint(1 << 20) as f64 / 1024.0 - 300.0) * 1.37;
        for _ in 0..2_000 {
            let (a, b) = ([coordinate(), coordinate(), 0.0], [coordinate(), coordinate(), 0.0]);
            let py = coordinate().floor() + 0.5;
            let px: [f64; LANES] = std::array::from_fn(|l| coordinate().floor() + 0.5 + l as f64);
            for (first, second) in [(a, b), (b, a)] {
                let row = EdgeRow::new(first, second, py).at(&px);
                for l in 0..LANES {
                    assert_eq!(row[l].to_bits(), edge_function(first, second, px[l], py).to_bits());
                }
            }
        }
    }

    fn quad(x: f64, half: f64, rgb: [u8; 3], instance: u32) -> Vec<Triangle> {
        let (a, b, c, d) = ([x, -half, -half], [x, -half, half], [x, half, half], [x, half, -half]);
        vec![
            Triangle { v: [a, b, c], normal: [0.0; 3], rgb, instance },
            Triangle { v: [a, c, d], normal: [0.0; 3], rgb, instance },
        ]
    }

    fn camera(size: usize) -> Camera {
        Camera { eye: [0.0, 0.0, 0.0], yaw: 0.0, pitch: 0.0, hfov_deg: 90.0, width: size, height: size }
    }

    #[test]
    fn a_square_facing_the_camera_covers_its_projection_and_the_nearer_one_wins() {
        // A square 2 m wide at 2 m fills the middle half of a 90° view; a smaller red one in
        // front of it shows through whatever the drawing order.
        let mut mesh = Mesh { triangles: quad(2.0, 1.0, [0, 0, 255], 1) };
        mesh.triangles.extend(quad(1.0, 0.25, [255, 0, 0], 2));
        let frame = rasterize(&mesh, &camera(16), [0, 0, 0]);
        let covered = frame.instances.iter().filter(|&&i| i != 0).count();
        assert_eq!(covered, 8 * 8);
        assert_eq!(frame.instances.iter().filter(|&&i| i == 2).count(), 4 * 4);
        assert_eq!(frame.image.pixel(8, 8), [255, 0, 0]);
        assert_eq!(frame.image.pixel(5, 5), [0, 0, 255]);
        mesh.triangles.reverse();
        assert_eq!(rasterize(&mesh, &camera(16), [0, 0, 0]), frame);
    }

    #[test]
    fn shared_edges_cover_every_pixel_once_and_behind_the_camera_is_clipped() {
        // Two triangles sharing a diagonal cover the square with no gap (instance counts add
        // up); a triangle crossing the camera plane is clipped, not wrapped around.
        let frame = rasterize(&Mesh { triangles: quad(1.0, 1.0, [9, 9, 9], 7) }, &camera(10), [0, 0, 0]);
        assert_eq!(frame.instances.iter().filter(|&&i| i == 7).count(), 100);
        let crossing = Triangle {
            v: [[-1.0, -0.1, 0.0], [1.0, -0.1, -0.5], [1.0, -0.1, 0.5]],
            normal: [0.0; 3],
            rgb: [1, 2, 3],
            instance: 3,
        };
        let frame = rasterize(&Mesh { triangles: vec![crossing] }, &camera(10), [0, 0, 0]);
        assert!(frame.instances.iter().all(|&i| i == 0 || i == 3));
        assert!(frame.instances[..50].iter().all(|&i| i == 0), "a floor triangle shows only below the horizon");
    }
}
