//! The egocentric view, rendered column by column. The camera is level (pitch 0, as in the
//! reference), walls are vertical and floors horizontal, so every screen column is one
//! vertical slice of the scene: the nearest wall, which spans floor to ceiling, with the
//! ceiling above it, the floor below it and the box (a shorter upright with a top) in front.
//!
//! Anti-aliasing: each pixel column is split into `supersample` sub-columns, each traced
//! exactly; within a sub-column the boundaries between surfaces are exact heights, so a pixel's
//! colour is the coverage-weighted sum of the surfaces it sees. Each surface is shaded once per
//! pixel, at the pixel's centre, as GL's multisampling does. All arithmetic is plain IEEE
//! f32/f64 in a fixed order, so pixels are identical on every machine, thread count and build.

use wide::{f32x4, f64x4, i16x8, i32x4, u8x16, u32x4};

use super::image::Image;
use super::texture::{BlendedRows, ColumnSampler, MazeTextures};
use super::view::{LineLight, Paint, SceneView, Upright};
use super::{RenderSettings, SKY};
use crate::sim::AgentPose;
use crate::world::{BOX_SIZE, WALL_HEIGHT};

/// What a part of a sub-column shows.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Surface {
    Sky,
    Ceiling,
    Floor,
    /// A wall, by index.
    Wall(u32),
    /// A side of the box, by index.
    BoxSide(u8),
    BoxTop,
}

/// One sub-column's vertical profile: surfaces from the top of the image down, each ending at
/// a screen height (in pixels, continuous; the last ends at the image height).
#[derive(Clone, Copy, Debug)]
struct Profile {
    ends: [f32; 8],
    surfaces: [Surface; 8],
    len: usize,
}

impl Profile {
    fn push(&mut self, end: f32, surface: Surface) {
        let start = if self.len == 0 { 0.0 } else { self.ends[self.len - 1] };
        if end > start {
            self.ends[self.len] = end;
            self.surfaces[self.len] = surface;
            self.len += 1;
        }
    }

    fn start(&self, i: usize) -> f32 {
        if i == 0 { 0.0 } else { self.ends[i - 1] }
    }
}

/// The camera's per-frame geometry: a level pinhole camera at the agent's eye.
struct View {
    eye: [f64; 2],
    eye_height: f64,
    /// Heading unit vectors in the x-z plane.
    forward: [f64; 2],
    right: [f64; 2],
}

impl View {
    /// (x, depth) of a world point in camera space.
    fn to_camera(&self, p: [f64; 2]) -> (f64, f64) {
        let (dx, dz) = (p[0] - self.eye[0], p[1] - self.eye[1]);
        (dx * self.right[0] + dz * self.right[1], dx * self.forward[0] + dz * self.forward[1])
    }
}

/// An upright as the camera sees it: its endpoints in camera space (x, depth).
#[derive(Clone, Copy, Debug)]
struct Seen {
    a: (f64, f64),
    b: (f64, f64),
}

impl Seen {
    /// Where the ray `x = k·depth` meets the upright's line: (parameter along it, depth).
    #[inline]
    fn hit(&self, k: f64) -> (f64, f64) {
        let (dx, dz) = (self.b.0 - self.a.0, self.b.1 - self.a.1);
        let t = (k * self.a.1 - self.a.0) / (dx - k * dz);
        (t, self.a.1 + t * dz)
    }

    /// |d(parameter)/dk| at `k`.
    fn dt_dk(&self, k: f64) -> f64 {
        let (dx, dz) = (self.b.0 - self.a.0, self.b.1 - self.a.1);
        let den = dx - k * dz;
        ((self.a.1 * dx - self.a.0 * dz) / (den * den)).abs()
    }
}

/// The most rays per pixel column (`RenderSettings::supersample`).
pub const MAX_SUPERSAMPLE: usize = 8;

/// Fixed per-renderer tables.
pub(super) struct Tables {
    /// Ray slope `x / depth` of every sub-column's centre, then of every pixel column's centre.
    sub_k: Vec<f64>,
    pixel_k: Vec<f64>,
    /// `1 + k²` of every pixel column.
    pixel_k2: Vec<f32>,
    /// `1 / tan(fov_y / 2)` and its horizontal counterpart.
    fy: f64,
    fx: f64,
    /// Per image row: normalised device y of the row's centre (1 at the top; padded with three
    /// zeros so that any four rows read as a vector), and `fy / ndc_y` (a plane `d` above the
    /// eye is at depth `d · fy / ndc_y` in that row).
    ndc_y: Vec<f64>,
    fy_over_ndc: Vec<f64>,
    /// A horizontal surface's footprint per pixel: `depth · across` across a row,
    /// `depth² · down / |plane − eye|` down a column.
    across: f64,
    down: f64,
}

impl Tables {
    /// Where a camera-space point (x, depth) projects, in sub-columns of `n_sub`.
    fn sub_column(&self, p: (f64, f64), n_sub: usize) -> f64 {
        (p.0 / p.1 * self.fx + 1.0) * 0.5 * n_sub as f64
    }

    pub fn new(s: &RenderSettings) -> Self {
        let (w, h, ss) = (s.width, s.height, s.supersample.clamp(1, MAX_SUPERSAMPLE));
        let fy = 1.0 / core_math::tan(s.fov_y_deg.to_radians() / 2.0);
        let fx = fy * h as f64 / w as f64;
        let slope = |i: usize, n: usize| ((2 * i + 1) as f64 / n as f64 - 1.0) / fx;
        let ndc_y: Vec<f64> = (0..h).map(|r| 1.0 - (2 * r + 1) as f64 / h as f64).collect();
        Tables {
            sub_k: (0..w * ss).map(|j| slope(j, w * ss)).collect(),
            pixel_k: (0..w).map(|c| slope(c, w)).collect(),
            pixel_k2: (0..w).map(|c| (1.0 + slope(c, w) * slope(c, w)) as f32).collect(),
            fy,
            fx,
            fy_over_ndc: ndc_y.iter().map(|&n| fy / n).collect(),
            ndc_y: ndc_y.iter().copied().chain([0.0; 3]).collect(),
            across: 2.0 / (w as f64 * fx),
            down: 2.0 / (h as f64 * fy),
        }
    }
}

/// The nearest things one sub-column's ray meets.
#[derive(Clone, Copy, Debug)]
struct Hits {
    /// Nearest wall: (index, depth).
    wall: Option<(u32, f64)>,
    /// The box: (side entered, entry depth, exit depth), when nearer than the wall.
    the_box: Option<(u8, f64, f64)>,
}

/// Renders the view from `pose`.
pub(super) fn render(
    scene: &SceneView,
    textures: &MazeTextures,
    settings: &RenderSettings,
    tables: &Tables,
    pose: &AgentPose,
) -> Image {
    let (w, h, ss) = (settings.width, settings.height, settings.supersample.clamp(1, MAX_SUPERSAMPLE));
    let (c, s) = (core_math::cos(pose.dir), core_math::sin(pose.dir));
    let view = View { eye: [pose.x, pose.z], eye_height: settings.eye_height, forward: [c, -s], right: [s, c] };
    let (near, far) = (settings.near, settings.far);

    // Walls, nearest per sub-column (a one-dimensional depth buffer).
    let n_sub = w * ss;
    let mut hits = vec![Hits { wall: None, the_box: None }; n_sub];
    let mut seen_walls: Vec<Option<Seen>> = vec![None; scene.walls.len()];
    for (i, wall) in scene.walls.iter().enumerate() {
        let Some((seen, lo, hi)) = project(wall, &view, tables, n_sub, near) else { continue };
        seen_walls[i] = Some(seen);
        for (j, hit) in hits.iter_mut().enumerate().take(hi).skip(lo) {
            let (_, depth) = seen.hit(tables.sub_k[j]);
            if depth >= near && depth <= far && hit.wall.is_none_or(|(_, d)| depth < d) {
                hit.wall = Some((i as u32, depth));
            }
        }
    }
    // The box: a convex footprint, entered through one side and left through another.
    let box_seen: [Seen; 4] =
        scene.the_box.sides.map(|side| Seen { a: view.to_camera(side.p0), b: view.to_camera(side.p1) });
    let normals = scene.the_box.sides.map(|side| {
        let n = side.normal;
        (n[0] * view.right[0] + n[1] * view.right[1], n[0] * view.forward[0] + n[1] * view.forward[1])
    });
    let (box_lo, box_hi) = box_span(&box_seen, tables, n_sub, near);
    for (j, hit) in hits.iter_mut().enumerate().take(box_hi).skip(box_lo) {
        let k = tables.sub_k[j];
        let (mut enter, mut leave, mut side) = (near, far, None);
        for i in 0..4 {
            let (nx, nz) = normals[i];
            let towards = nx * k + nz;
            let offset = nx * box_seen[i].a.0 + nz * box_seen[i].a.1;
            if towards < 0.0 {
                let d = offset / towards;
                if d > enter {
                    (enter, side) = (d, Some(i as u8));
                }
            } else if towards > 0.0 {
                leave = leave.min(offset / towards);
            } else if offset < 0.0 {
                leave = f64::NEG_INFINITY;
            }
        }
        if let Some(side) = side
            && enter < leave
            && hit.wall.is_none_or(|(_, d)| enter < d)
        {
            hit.the_box = Some((side, enter, leave));
        }
    }

    let half_h = 0.5 * h as f64;
    let screen_y = |height: f64, depth: f64| ((1.0 - (height - view.eye_height) * tables.fy / depth) * half_h) as f32;
    let bottom = h as f32;
    let profiles: Vec<Profile> = hits
        .iter()
        .map(|hit| {
            let mut p = Profile { ends: [0.0; 8], surfaces: [Surface::Sky; 8], len: 0 };
            let (top, base, middle) = match hit.wall {
                Some((i, d)) => (screen_y(WALL_HEIGHT, d), screen_y(0.0, d), Surface::Wall(i)),
                None => (screen_y(WALL_HEIGHT, far), screen_y(0.0, far), Surface::Sky),
            };
            let under = [(top, Surface::Ceiling), (base, middle), (bottom, Surface::Floor)];
            match hit.the_box {
                None => under.iter().for_each(|&(end, surface)| p.push(end.min(bottom), surface)),
                Some((side, enter, leave)) => {
                    let (a, b, c) = (screen_y(BOX_SIZE, leave), screen_y(BOX_SIZE, enter), screen_y(0.0, enter));
                    for &(end, surface) in &under {
                        p.push(end.min(a).min(bottom), surface);
                    }
                    p.push(b.min(bottom), Surface::BoxTop);
                    p.push(c.min(bottom), Surface::BoxSide(side));
                    for &(end, surface) in &under {
                        if end > c {
                            p.push(end.min(bottom), surface);
                        }
                    }
                }
            }
            p
        })
        .collect();

    let planes = Planes::new(&view, tables, far);
    let shader = Shader {
        scene,
        textures,
        settings,
        tables,
        view: &view,
        seen_walls: &seen_walls,
        box_seen: &box_seen,
        planes: &planes,
    };
    let mut rgb = vec![0u8; w * h * 3];
    // Four pixel columns at a time, then written row by row, four pixels a row.
    let mut columns = vec![f32x4::ZERO; 4 * h];
    let mut cache = StripCache::default();
    for x0 in (0..w).step_by(4) {
        let n = (w - x0).min(4);
        for (k, column) in columns.chunks_exact_mut(h).take(n).enumerate() {
            let x = x0 + k;
            shade_column(&shader, x, &profiles[x * ss..(x + 1) * ss], column, &mut cache);
        }
        let (c01, c23) = columns.split_at(2 * h);
        let ((c0, c1), (c2, c3)) = (c01.split_at(h), c23.split_at(h));
        #[cfg(target_arch = "x86_64")]
        if n == 4 && super::avx2::available() {
            // SAFETY: the CPU has AVX2 (checked just above).
            unsafe { super::avx2::write_block([c0, c1, c2, c3], &mut rgb, w * 3, x0 * 3) };
            continue;
        }
        let pixels = c0.iter().zip(c1).zip(c2.iter().zip(c3));
        // Four pixels whose next pixel in the row comes later: two 8-byte stores (each two
        // pixels' RGB and two bytes the next store, or the next four columns, overwrite).
        let whole = n == 4 && x0 + 4 < w;
        let o = x0 * 3;
        for (row, ((&p0, &p1), (&p2, &p3))) in rgb.chunks_exact_mut(w * 3).zip(pixels) {
            let bytes = to_bytes([p0, p1, p2, p3]);
            if let (true, Some(out)) = (whole, row.get_mut(o..o + 14)) {
                // Two pixels' RGBA as a little-endian u64, to their six RGB bytes.
                let rgb6 = |half: &[u8]| {
                    let q = u64::from_le_bytes(half.try_into().unwrap_or_default());
                    ((q & 0xff_ffff) | ((q >> 8) & 0xffff_ff00_0000)).to_le_bytes()
                };
                out[..8].copy_from_slice(&rgb6(&bytes[..8]));
                out[6..14].copy_from_slice(&rgb6(&bytes[8..]));
                continue;
            }
            for k in 0..n {
                row[o + 3 * k..o + 3 * k + 3].copy_from_slice(&bytes[4 * k..4 * k + 3]);
            }
        }
    }
    Image { width: w, height: h, rgb }
}

/// The sub-columns `[lo, hi)` the box can cover: between its corners' projections, or all of
/// them when a corner is behind the near plane (none when all are).
fn box_span(sides: &[Seen; 4], tables: &Tables, n_sub: usize, near: f64) -> (usize, usize) {
    let behind = sides.iter().filter(|s| s.a.1 < near).count();
    if behind == 4 {
        return (0, 0);
    }
    if behind > 0 {
        return (0, n_sub);
    }
    let lo = sides.iter().map(|s| tables.sub_column(s.a, n_sub)).fold(f64::INFINITY, f64::min);
    let hi = sides.iter().map(|s| tables.sub_column(s.a, n_sub)).fold(f64::NEG_INFINITY, f64::max);
    (ceil_index(lo - 0.5, n_sub), ceil_index(hi - 0.5, n_sub))
}

/// The sub-columns `[lo, hi)` an upright covers, with its camera-space endpoints, or `None`
/// when it faces away or lies behind the near plane.
fn project(wall: &Upright, view: &View, tables: &Tables, n_sub: usize, near: f64) -> Option<(Seen, usize, usize)> {
    let to_eye = [view.eye[0] - wall.p0[0], view.eye[1] - wall.p0[1]];
    if wall.normal[0] * to_eye[0] + wall.normal[1] * to_eye[1] <= 0.0 {
        return None;
    }
    let seen = Seen { a: view.to_camera(wall.p0), b: view.to_camera(wall.p1) };
    let (mut a, mut b) = (seen.a, seen.b);
    if a.1 < near && b.1 < near {
        return None;
    }
    // Clip to the near plane.
    let cut = |p: (f64, f64), q: (f64, f64)| {
        let t = (near - p.1) / (q.1 - p.1);
        (p.0 + (q.0 - p.0) * t, near)
    };
    if a.1 < near {
        a = cut(a, b);
    } else if b.1 < near {
        b = cut(b, a);
    }
    let (sa, sb) = (tables.sub_column(a, n_sub), tables.sub_column(b, n_sub));
    let (s0, s1) = (sa.min(sb), sa.max(sb));
    let (lo, hi) = (ceil_index(s0 - 0.5, n_sub), ceil_index(s1 - 0.5, n_sub));
    (lo < hi).then_some((seen, lo, hi))
}

/// `ceil(v)` clamped to `0..=n`, without a libm call.
fn ceil_index(v: f64, n: usize) -> usize {
    if v.is_nan() || v <= 0.0 {
        return 0;
    }
    let i = v as usize;
    (if (i as f64) < v { i + 1 } else { i }).min(n)
}

/// Shades surfaces at pixel centres.
struct Shader<'a> {
    scene: &'a SceneView,
    textures: &'a MazeTextures,
    settings: &'a RenderSettings,
    tables: &'a Tables,
    view: &'a View,
    seen_walls: &'a [Option<Seen>],
    box_seen: &'a [Seen; 4],
    planes: &'a Planes,
}

/// A horizontal plane as every image row sees it, one column of numbers per quantity: the
/// world point under row `y`'s ray of slope `k` is `base + k · step`, and the footprint's
/// square is `max(across², down² · (1 + k²))`. Padded by three rows (unseen) so that any four
/// rows read as vectors.
pub(super) struct PlaneRows {
    pub base_x: Vec<f32>,
    pub base_z: Vec<f32>,
    pub step_x: Vec<f32>,
    pub step_z: Vec<f32>,
    pub across2: Vec<f32>,
    pub down2: Vec<f32>,
    /// Whether the row sees the plane (in front of the eye, within the far distance).
    seen: Vec<bool>,
}

/// Four consecutive entries of a column as a vector.
#[inline(always)]
fn four(column: &[f32], y: usize) -> f32x4 {
    // One unaligned load (the padding makes the fallback unreachable).
    f32x4::new(column[y..y + 4].try_into().unwrap_or([0.0; 4]))
}

impl PlaneRows {
    fn new(view: &View, tables: &Tables, far: f64, plane: f64) -> PlaneRows {
        let rise = plane - view.eye_height;
        let n = tables.fy_over_ndc.len() + 3;
        let mut rows = PlaneRows {
            base_x: vec![0.0; n],
            base_z: vec![0.0; n],
            step_x: vec![0.0; n],
            step_z: vec![0.0; n],
            across2: vec![0.0; n],
            down2: vec![0.0; n],
            seen: vec![false; n],
        };
        for (y, &f) in tables.fy_over_ndc.iter().enumerate() {
            let depth = rise * f;
            if depth > 0.0 && depth <= far {
                let across = depth * tables.across;
                let down = depth * depth * tables.down / rise.abs();
                rows.base_x[y] = (view.eye[0] + depth * view.forward[0]) as f32;
                rows.base_z[y] = (view.eye[1] + depth * view.forward[1]) as f32;
                rows.step_x[y] = (depth * view.right[0]) as f32;
                rows.step_z[y] = (depth * view.right[1]) as f32;
                rows.across2[y] = (across * across) as f32;
                rows.down2[y] = (down * down) as f32;
                rows.seen[y] = true;
            }
        }
        rows
    }

    /// The world point under row `y`'s ray of slope `k`, if the row sees the plane.
    #[inline]
    fn point(&self, y: usize, k: f32) -> Option<(f32, f32)> {
        self.seen[y].then(|| (self.base_x[y] + k * self.step_x[y], self.base_z[y] + k * self.step_z[y]))
    }

    /// [`PlaneRows::point`] for rows `y..y + 4` (unseen rows give meaningless points).
    #[inline(always)]
    fn point4(&self, y: usize, k: f32x4) -> (f32x4, f32x4) {
        (four(&self.base_x, y) + k * four(&self.step_x, y), four(&self.base_z, y) + k * four(&self.step_z, y))
    }

    /// Which of rows `y..y + 4` see the plane, as a bit mask.
    #[inline(always)]
    pub(super) fn seen4(&self, y: usize) -> u32 {
        (0..4).fold(0, |mask, l| mask | u32::from(self.seen[y + l]) << l)
    }

    /// The footprint's square in row `y`, for `k2 = 1 + k²`.
    #[inline]
    fn footprint2(&self, y: usize, k2: f32) -> f32 {
        self.across2[y].max(self.down2[y] * k2)
    }

    /// [`PlaneRows::footprint2`] in rows `y..y + 4`.
    #[inline(always)]
    fn footprint2_4(&self, y: usize, k2: f32x4) -> f32x4 {
        four(&self.across2, y).max(four(&self.down2, y) * k2)
    }
}

/// The floor, ceiling and box-top planes row by row.
struct Planes {
    floor: PlaneRows,
    ceiling: PlaneRows,
    box_top: PlaneRows,
}

impl Planes {
    fn new(view: &View, tables: &Tables, far: f64) -> Planes {
        Planes {
            floor: PlaneRows::new(view, tables, far, 0.0),
            ceiling: PlaneRows::new(view, tables, far, WALL_HEIGHT),
            box_top: PlaneRows::new(view, tables, far, BOX_SIZE),
        }
    }
}

/// An upright as seen through one pixel column's centre: where along it, how deep, and the
/// mip level of its texture.
#[derive(Clone, Copy, Debug)]
struct Slice {
    along: f32,
    depth: f64,
    lod: f32,
}

const SKY_F: f32x4 = f32x4::new([SKY[0] as f32, SKY[1] as f32, SKY[2] as f32, 0.0]);

impl Shader<'_> {
    /// Where the centre ray of pixel column `x` meets an upright, and its mip level for
    /// `texels_per_metre`.
    fn slice(&self, seen: &Seen, upright: &Upright, x: usize, texels_per_metre: f32) -> Slice {
        let k = self.tables.pixel_k[x];
        let (t, depth) = seen.hit(k);
        let s = self.settings;
        let dv = depth * 2.0 / (s.height as f64 * self.tables.fy);
        let du = upright.len * seen.dt_dk(k) * 2.0 / (s.width as f64 * self.tables.fx);
        let rho = du.max(dv) as f32 * texels_per_metre;
        Slice { along: (t * upright.len) as f32, depth, lod: 0.5 * log2_approx((rho * rho).max(1e-12)) }
    }

    /// The strip of an upright that pixel column `x` sees, ready to shade row by row.
    fn strip(&self, surface: Surface, x: usize) -> Option<Strip<'_>> {
        let (upright, seen, tpm) = match surface {
            // Every wall in a profile was projected.
            Surface::Wall(i) => (
                &self.scene.walls[i as usize],
                self.seen_walls[i as usize].as_ref()?,
                self.textures.wall.texels_per_metre(),
            ),
            Surface::BoxSide(i) => (&self.scene.the_box.sides[i as usize], &self.box_seen[i as usize], 1.0),
            _ => return None,
        };
        let slice = self.slice(seen, upright, x, tpm);
        let tex = &self.textures.wall;
        let paint = match upright.paint {
            Paint::Flat(c) => StripPaint::Flat(c),
            Paint::Wall => StripPaint::Texture(tex.column(slice.along / tex.metres, slice.lod), 1.0 / tex.metres),
        };
        Some(Strip {
            eye_height: self.view.eye_height,
            scale: slice.depth / self.tables.fy,
            light: upright.light.line(slice.along),
            paint,
        })
    }

    /// Colours rows `rows` of the floor (or the ceiling) in pixel column `x` into `out`, four
    /// rows at a time (the last four may reach past `rows`: the planes are padded).
    fn horizontal_rows(&self, floor: bool, x: usize, rows: std::ops::Range<usize>, out: &mut [f32x4]) {
        let (tex, plane) = if floor {
            (&self.textures.floor, &self.planes.floor)
        } else {
            (&self.textures.ceiling, &self.planes.ceiling)
        };
        let (tpm2, inv) = (tex.texels_per_metre() * tex.texels_per_metre(), 1.0 / tex.metres);
        let (k, k2) = (self.tables.pixel_k[x] as f32, self.tables.pixel_k2[x]);
        if let ([px], y) = (&mut *out, rows.start) {
            // One row (where surfaces meet): the same arithmetic, one lane.
            let lit =
                plane.point(y, k).and_then(|(wx, wz)| Some((wx, wz, self.scene.horizontal_light(floor, wx, wz)?)));
            *px = lit.map_or(SKY_F, |(wx, wz, light)| {
                let lod = 0.5 * log2_approx((plane.footprint2(y, k2) * tpm2).max(1e-12));
                textured(tex.sample(wx * inv, wz * inv, lod), light)
            });
            return;
        }
        #[allow(unused_mut)]
        let mut done = 0;
        #[cfg(target_arch = "x86_64")]
        if super::avx2::available() {
            let light = |x, z, lanes| self.scene.horizontal_light4(floor, x, z, lanes);
            // SAFETY: the CPU has AVX2 (checked just above).
            done = unsafe { super::avx2::plane_rows(plane, rows.start, (k, k2), tex, (tpm2, inv), light, SKY_F, out) };
        }
        let (tpm2, inv, k, k2) = (f32x4::splat(tpm2), f32x4::splat(inv), f32x4::splat(k), f32x4::splat(k2));
        for (chunk, y) in out[done..].chunks_mut(4).zip((rows.start + done..rows.end).step_by(4)) {
            let (wx, wz) = plane.point4(y, k);
            let lod = f32x4::splat(0.5) * log2_approx4((plane.footprint2_4(y, k2) * tpm2).max(f32x4::splat(1e-12)));
            let samples = tex.sample4(wx * inv, wz * inv, lod);
            let (light, lit) = self.scene.horizontal_light4(floor, wx, wz, plane.seen4(y));
            let light = light.to_array();
            for (l, px) in chunk.iter_mut().enumerate() {
                *px = if lit & (1 << l) != 0 { textured(samples[l], light[l]) } else { SKY_F };
            }
        }
    }

    /// Colours rows `rows` of `surface` in pixel column `x` into `out` (one entry per row).
    fn rows<'s>(
        &'s self,
        surface: Surface,
        x: usize,
        rows: std::ops::Range<usize>,
        out: &mut [f32x4],
        cache: &mut StripCache<'s>,
    ) {
        match surface {
            Surface::Sky => out.fill(SKY_F),
            Surface::Ceiling => self.horizontal_rows(false, x, rows, out),
            Surface::Floor => self.horizontal_rows(true, x, rows, out),
            Surface::BoxTop => {
                let b = &self.scene.the_box;
                let k = self.tables.pixel_k[x] as f32;
                for (y, px) in rows.zip(out) {
                    *px = match self.planes.box_top.point(y, k) {
                        Some((wx, wz)) => flat(b.color, b.top.at(wx, wz)),
                        None => SKY_F,
                    };
                }
            }
            Surface::Wall(_) | Surface::BoxSide(_) => match cache.get(surface, || self.strip(surface, x)) {
                (Some(strip), blended) => strip.rows(&self.tables.ndc_y, rows, out, blended),
                (None, _) => out.fill(SKY_F),
            },
        }
    }
}

/// What colours an upright's strip.
enum StripPaint<'a> {
    Flat([u8; 3]),
    /// The wall texture's column, and 1 / the metres one repetition spans.
    Texture(ColumnSampler<'a>, f32),
}

/// The vertical strip of an upright that one pixel column sees.
struct Strip<'a> {
    eye_height: f64,
    /// Height change per unit of normalised device y.
    scale: f64,
    light: LineLight,
    paint: StripPaint<'a>,
}

impl Strip<'_> {
    /// Colours rows `rows` into `out` (one entry per row).
    fn rows(&self, ndc_y: &[f64], rows: std::ops::Range<usize>, out: &mut [f32x4], blended: &mut BlendedRows) {
        let height = |y: usize| (self.eye_height + ndc_y[y] * self.scale) as f32;
        match &self.paint {
            StripPaint::Flat(c) => {
                for (y, px) in rows.zip(out) {
                    *px = flat(*c, self.light.at(height(y)));
                }
            }
            StripPaint::Texture(column, inv) if rows.len() == 1 => {
                // One row (where surfaces meet): the same arithmetic, one lane.
                let h = height(rows.start);
                out[0] = textured(column.sample(h * inv), self.light.at(h));
            }
            StripPaint::Texture(column, inv) => {
                let v = |y: usize| height(y) * inv;
                column.blend_rows(v(rows.start), v(rows.end - 1), blended);
                #[allow(unused_mut)]
                let mut done = 0;
                #[cfg(target_arch = "x86_64")]
                if let Some(light) = self.light.constant()
                    && super::avx2::available()
                {
                    let ndc = &ndc_y[rows.start..];
                    // SAFETY: the CPU has AVX2 (checked just above).
                    done = unsafe {
                        super::avx2::wall_rows(ndc, self.eye_height, self.scale, *inv, column, blended, light, out)
                    };
                }
                // Four rows at a time (the last chunk padded with the table's padding).
                for (chunk, y) in out[done..].chunks_mut(4).zip((rows.start + done..rows.end).step_by(4)) {
                    let ndc = f64x4::new(ndc_y[y..y + 4].try_into().unwrap_or([0.0; 4]));
                    let h =
                        (f64x4::splat(self.eye_height) + ndc * f64x4::splat(self.scale)).to_array().map(|h| h as f32);
                    let h = f32x4::new(h);
                    let light = self.light.at4(h).to_array();
                    let samples = column.sample4(h * f32x4::splat(*inv), blended);
                    for (l, px) in chunk.iter_mut().enumerate() {
                        *px = textured(samples[l], light[l]);
                    }
                }
            }
        }
    }
}

/// The strips already set up for one pixel column, and the texel rows scratch they shade with.
#[derive(Default)]
struct StripCache<'a> {
    entries: Vec<(Surface, Option<Strip<'a>>)>,
    blended: BlendedRows,
}

impl<'a> StripCache<'a> {
    /// Forgets the strips (for the next pixel column), keeping the allocations.
    fn clear(&mut self) {
        self.entries.clear();
    }

    fn get(
        &mut self,
        surface: Surface,
        make: impl FnOnce() -> Option<Strip<'a>>,
    ) -> (Option<&Strip<'a>>, &mut BlendedRows) {
        let i = match self.entries.iter().position(|(k, _)| *k == surface) {
            Some(i) => i,
            None => {
                self.entries.push((surface, make()));
                self.entries.len() - 1
            }
        };
        (self.entries[i].1.as_ref(), &mut self.blended)
    }
}

/// Colours one pixel column from its sub-columns' profiles into `out` (0..=255 floats).
fn shade_column<'s>(
    shader: &'s Shader<'_>,
    x: usize,
    profiles: &[Profile],
    out: &mut [f32x4],
    cache: &mut StripCache<'s>,
) {
    cache.clear();
    let mut cursor = [0usize; MAX_SUPERSAMPLE];
    let cursor = &mut cursor[..profiles.len()];
    let weight = 1.0 / profiles.len() as f32;
    let rows = out.len();
    let mut one = [f32x4::ZERO; 1];
    let mut y = 0;
    while y < rows {
        let (lo, hi) = (y as f32, y as f32 + 1.0);
        for (p, c) in profiles.iter().zip(cursor.iter_mut()) {
            while *c + 1 < p.len && p.ends[*c] <= lo {
                *c += 1;
            }
        }
        // A run of rows that every sub-column sees as the same surface, whole.
        let first = profiles[0].surfaces[cursor[0]];
        let mut run_end = rows;
        let pure = profiles.iter().zip(cursor.iter()).all(|(p, &c)| {
            // Ends are never negative, so truncation is the floor.
            run_end = run_end.min(p.ends[c] as usize);
            p.surfaces[c] == first && p.start(c) <= lo && p.ends[c] >= hi
        });
        if pure {
            let end = run_end.max(y + 1);
            shader.rows(first, x, y..end, &mut out[y..end], cache);
            y = end;
            continue;
        }
        // A row where surfaces meet: weigh each by how much of the pixel it covers.
        let mut parts: [(Surface, f32); 16] = [(Surface::Sky, 0.0); 16];
        let mut n = 0;
        for (p, &c) in profiles.iter().zip(cursor.iter()) {
            let mut i = c;
            while i < p.len && p.start(i) < hi {
                let cover = (p.ends[i].min(hi) - p.start(i).max(lo)) * weight;
                match parts[..n].iter().position(|(s, _)| *s == p.surfaces[i]) {
                    Some(k) => parts[k].1 += cover,
                    None if n < parts.len() => {
                        parts[n] = (p.surfaces[i], cover);
                        n += 1;
                    }
                    None => {}
                }
                i += 1;
            }
        }
        let mut sum = f32x4::ZERO;
        for &(surface, cover) in &parts[..n] {
            shader.rows(surface, x, y..y + 1, &mut one, cache);
            sum += one[0] * f32x4::splat(cover);
        }
        out[y] = sum;
        y += 1;
    }
}

/// A flat colour under `light` (the fourth lane 0).
#[inline(always)]
fn flat(c: [u8; 3], light: f32) -> f32x4 {
    f32x4::new([f32::from(c[0]), f32::from(c[1]), f32::from(c[2]), 0.0]) * f32x4::splat(light)
}

/// A texture sample under `light`.
#[inline(always)]
fn textured(t: f32x4, light: f32) -> f32x4 {
    t * f32x4::splat(light)
}

/// Four pixels' 0..=255 floats as bytes (RGB and a fourth each), rounded half up and saturating as `(v + 0.5) as u8` does (negative and NaN
/// become 0, anything past 255 becomes 255).
#[inline(always)]
fn to_bytes(px: [f32x4; 4]) -> [u8; 16] {
    let int = |px: f32x4| {
        let v = px + f32x4::splat(0.5);
        // Lanes not above 0 (NaN among them) become 0; then no NaN is left for `fast_min`.
        (v & v.simd_gt(f32x4::ZERO)).fast_min(f32x4::splat(255.0)).fast_trunc_int()
    };
    let pair = |p: f32x4, q: f32x4| i16x8::from_i32x8_saturate(wide::bytemuck::cast([int(p), int(q)]));
    u8x16::narrow_i16x8(pair(px[0], px[1]), pair(px[2], px[3])).to_array()
}

/// [`log2_approx`] in four lanes (the same bit arithmetic).
#[inline(always)]
fn log2_approx4(x: f32x4) -> f32x4 {
    let bits = x.to_bits();
    let exponent = ((bits >> 23_u32) & u32x4::splat(0xff)).cast_signed() - i32x4::splat(127);
    let mantissa = f32x4::from_bits((bits & u32x4::splat(0x007f_ffff)) | u32x4::splat(0x3f80_0000));
    exponent.round_float() + (mantissa - f32x4::splat(1.0))
}

/// Deterministic log2 (piecewise linear between powers of two, error < 0.09), enough to
/// pick mip levels.
pub(super) fn log2_approx(x: f32) -> f32 {
    let bits = x.to_bits();
    let exponent = ((bits >> 23) & 0xff) as i32 - 127;
    let mantissa = f32::from_bits((bits & 0x007f_ffff) | 0x3f80_0000);
    exponent as f32 + (mantissa - 1.0)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn vector_helpers_are_their_scalar_definitions_in_every_lane() {
        let awkward = [
            f32::NAN,
            f32::INFINITY,
            f32::NEG_INFINITY,
            -1.0,
            -0.5,
            -0.0,
            0.0,
            0.49999997,
            0.5,
            1e-30,
            127.5,
            254.5,
            254.49998,
            255.0,
            255.5,
            3.0e9,
        ];
        for chunk in awkward.chunks(4) {
            let lanes: [f32; 4] = chunk.try_into().unwrap();
            let bytes = to_bytes(lanes.map(f32x4::splat));
            for (l, &v) in lanes.iter().enumerate() {
                assert_eq!(bytes[4 * l..4 * l + 3], [(v + 0.5) as u8; 3], "{v}");
            }
            let positive = lanes.map(|v| v.abs().max(1e-12));
            assert_eq!(log2_approx4(f32x4::new(positive)).to_array(), positive.map(log2_approx));
        }
    }
}
