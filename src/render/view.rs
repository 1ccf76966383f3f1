//! What the renderer computes once per scene: every upright quad (walls, the box's sides) and
//! every horizontal one (floors, ceilings, the box's top) with its per-vertex lighting as
//! fixed-function GL computes it, split into GL's two triangles, and a grid that finds the floor
//! under a point.

use wide::{f32x4, i32x4};

use crate::world::{BOX_SIZE, GAP_SIZE, ROOM_SIZE, Scene, WALL_HEIGHT};

/// Lighting of the reference (`miniworld.py`, `_render_static`): one light with ambient and
/// diffuse terms, GL's default global ambient, no attenuation, lit per vertex.
///
/// The light is **directional**, from (1, 3.5, 1): the code means a positional light at
/// (0, 2.5, 0), but `light_pos` is a numpy array, so `light_pos + [1]` adds 1 to every component
/// and hands GL three numbers, `(1, 3.5, 1)`; the fourth, w, is left 0. Measured against
/// Miniworld 2.1's frames, this is what the reference renders.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Lighting {
    /// The light's `GL_POSITION` (x, y, z, w): w = 0 is a direction towards the light.
    pub position: [f64; 4],
    /// The light's ambient intensity.
    pub ambient: f64,
    /// The light's diffuse intensity.
    pub diffuse: f64,
    /// `GL_LIGHT_MODEL_AMBIENT`, which the reference leaves at GL's default.
    pub global_ambient: f64,
}

impl Default for Lighting {
    fn default() -> Self {
        Lighting { position: [1.0, 3.5, 1.0, 0.0], ambient: 0.45, diffuse: 0.7, global_ambient: 0.2 }
    }
}

impl Lighting {
    /// The lit intensity of a vertex at `p` with unit normal `n`, clamped to 1.
    fn intensity(&self, p: [f64; 3], n: [f64; 3]) -> f64 {
        let [x, y, z, w] = self.position;
        let l = if w == 0.0 { [x, y, z] } else { [x / w - p[0], y / w - p[1], z / w - p[2]] };
        let len = (l[0] * l[0] + l[1] * l[1] + l[2] * l[2]).sqrt();
        let ndotl = if len > 0.0 { ((n[0] * l[0] + n[1] * l[1] + n[2] * l[2]) / len).max(0.0) } else { 0.0 };
        (self.global_ambient + self.ambient + self.diffuse * ndotl).min(1.0)
    }
}

/// The red of the goal box (`Box(color='red')`, no colour bias).
pub const BOX_RED: [u8; 3] = [255, 0, 0];

/// An affine function `c + gx·(x − x0) + gy·(y − y0)` over a triangle's plane.
#[derive(Clone, Copy, Debug)]
struct Affine {
    c: f32,
    gx: f32,
    gy: f32,
}

impl Affine {
    /// The affine function through three (point, value) pairs, relative to `origin`.
    fn through(origin: [f64; 2], p: [[f64; 2]; 3], value: [f64; 3]) -> Affine {
        let (x1, y1) = (p[1][0] - p[0][0], p[1][1] - p[0][1]);
        let (x2, y2) = (p[2][0] - p[0][0], p[2][1] - p[0][1]);
        let det = x1 * y2 - x2 * y1;
        let (f1, f2) = (value[1] - value[0], value[2] - value[0]);
        let gx = (f1 * y2 - f2 * y1) / det;
        let gy = (x1 * f2 - x2 * f1) / det;
        let c = value[0] - gx * (p[0][0] - origin[0]) - gy * (p[0][1] - origin[1]);
        Affine { c: c as f32, gx: gx as f32, gy: gy as f32 }
    }
}

/// Gouraud lighting over a quad drawn as GL draws a 4-vertex polygon: triangles (v0, v1, v2)
/// and (v0, v2, v3), each interpolating its vertices' intensities (perspective-correct, so
/// affine over the surface).
#[derive(Clone, Copy, Debug)]
pub(super) struct QuadLight {
    origin: [f32; 2],
    diagonal: [f32; 2],
    /// The sign of the diagonal's cross product on v1's side.
    first_side: f32,
    triangles: [Affine; 2],
    /// The intensity where it is the same everywhere (both triangles flat and equal, as a
    /// directional light makes them): `c + 0·dx + 0·dy` is `c` for every finite point.
    constant: Option<f32>,
}

impl QuadLight {
    /// Lighting over `corners` (2-D surface coordinates) with their intensities.
    fn new(corners: [[f64; 2]; 4], light: [f64; 4]) -> Self {
        let o = corners[0];
        let d = [corners[2][0] - o[0], corners[2][1] - o[1]];
        let side = d[0] * (corners[1][1] - o[1]) - d[1] * (corners[1][0] - o[0]);
        let triangles = [
            Affine::through(o, [corners[0], corners[1], corners[2]], [light[0], light[1], light[2]]),
            Affine::through(o, [corners[0], corners[2], corners[3]], [light[0], light[2], light[3]]),
        ];
        let flat = |t: &Affine| t.gx == 0.0 && t.gy == 0.0;
        let [a, b] = triangles;
        QuadLight {
            origin: [o[0] as f32, o[1] as f32],
            diagonal: [d[0] as f32, d[1] as f32],
            first_side: side.signum() as f32,
            triangles,
            constant: (flat(&a) && flat(&b) && a.c == b.c).then_some(a.c),
        }
    }

    /// The intensity at surface point (x, y).
    #[inline]
    pub(super) fn at(&self, x: f32, y: f32) -> f32 {
        if let Some(c) = self.constant {
            return c;
        }
        let (dx, dy) = (x - self.origin[0], y - self.origin[1]);
        let cross = self.diagonal[0] * dy - self.diagonal[1] * dx;
        let t = &self.triangles[usize::from(cross * self.first_side < 0.0)];
        t.c + t.gx * dx + t.gy * dy
    }

    /// [`QuadLight::at`] at four points: the same arithmetic in each lane.
    #[inline(always)]
    pub(super) fn at4(&self, x: f32x4, y: f32x4) -> f32x4 {
        if let Some(c) = self.constant {
            return f32x4::splat(c);
        }
        let (dx, dy) = (x - f32x4::splat(self.origin[0]), y - f32x4::splat(self.origin[1]));
        let cross = f32x4::splat(self.diagonal[0]) * dy - f32x4::splat(self.diagonal[1]) * dx;
        let second = (cross * f32x4::splat(self.first_side)).simd_lt(f32x4::ZERO);
        let at = |t: &Affine| f32x4::splat(t.c) + f32x4::splat(t.gx) * dx + f32x4::splat(t.gy) * dy;
        second.select(at(&self.triangles[1]), at(&self.triangles[0]))
    }

    /// The intensity along the line of surface points (x, ·): the same values as [`QuadLight::at`]
    /// with the work that depends on `x` done once.
    pub(super) fn line(&self, x: f32) -> LineLight {
        let dx = x - self.origin[0];
        let [a, b] = self.triangles;
        LineLight {
            origin: self.origin[1],
            diagonal: self.diagonal[0],
            offset: self.diagonal[1] * dx,
            first_side: self.first_side,
            base: [a.c + a.gx * dx, b.c + b.gx * dx],
            slope: [a.gy, b.gy],
            constant: self.constant,
        }
    }
}

/// A [`QuadLight`] restricted to one line of constant x.
#[derive(Clone, Copy, Debug)]
pub(super) struct LineLight {
    origin: f32,
    diagonal: f32,
    offset: f32,
    first_side: f32,
    base: [f32; 2],
    slope: [f32; 2],
    /// As [`QuadLight`]'s.
    constant: Option<f32>,
}

impl LineLight {
    /// The intensity at (x, y).
    #[inline]
    pub(super) fn at(&self, y: f32) -> f32 {
        if let Some(c) = self.constant {
            return c;
        }
        let dy = y - self.origin;
        let i = usize::from((self.diagonal * dy - self.offset) * self.first_side < 0.0);
        self.base[i] + self.slope[i] * dy
    }

    /// The intensity everywhere on the line, when it is lit evenly.
    pub(super) fn constant(&self) -> Option<f32> {
        self.constant
    }

    /// [`LineLight::at`] at four heights: the same arithmetic in each lane.
    #[inline(always)]
    pub(super) fn at4(&self, y: f32x4) -> f32x4 {
        if let Some(c) = self.constant {
            return f32x4::splat(c);
        }
        let dy = y - f32x4::splat(self.origin);
        let second = ((f32x4::splat(self.diagonal) * dy - f32x4::splat(self.offset)) * f32x4::splat(self.first_side))
            .simd_lt(f32x4::ZERO);
        let at = |i: usize| f32x4::splat(self.base[i]) + f32x4::splat(self.slope[i]) * dy;
        second.select(at(1), at(0))
    }
}

/// What colours a surface: one of the maze's textures or a flat colour.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(super) enum Paint {
    /// The brick texture.
    Wall,
    /// A flat colour, untextured.
    Flat([u8; 3]),
}

/// A vertical quad standing on the floor, from `p0` to `p1` (x, z) and `height` tall: a wall
/// piece or a side of the box. Its surface coordinates are (distance from `p0`, height).
#[derive(Clone, Copy, Debug)]
pub(super) struct Upright {
    pub p0: [f64; 2],
    pub p1: [f64; 2],
    pub len: f64,
    /// Unit normal of the front face (x, z).
    pub normal: [f64; 2],
    pub light: QuadLight,
    pub paint: Paint,
}

impl Upright {
    /// The quad with GL's vertex order `p0` bottom, `p0` top, `p1` top, `p1` bottom (walls) —
    /// the box's faces list `p0` bottom, `p1` bottom, `p1` top, `p0` top, which splits along the
    /// same diagonal and so lights the same.
    fn new(p0: [f64; 2], p1: [f64; 2], height: f64, normal: [f64; 2], paint: Paint, lighting: &Lighting) -> Self {
        let (dx, dz) = (p1[0] - p0[0], p1[1] - p0[1]);
        let len = (dx * dx + dz * dz).sqrt();
        let n3 = [normal[0], 0.0, normal[1]];
        let light =
            [(p0, 0.0), (p0, height), (p1, height), (p1, 0.0)].map(|(p, y)| lighting.intensity([p[0], y, p[1]], n3));
        let corners = [[0.0, 0.0], [0.0, height], [len, height], [len, 0.0]];
        Upright { p0, p1, len, normal, light: QuadLight::new(corners, light), paint }
    }
}

/// The box's top face and footprint, and its four sides as uprights (side `i` runs from
/// footprint corner `i` to corner `i + 1`).
#[derive(Clone, Debug)]
pub(super) struct BoxView {
    pub sides: [Upright; 4],
    pub top: QuadLight,
    pub color: [u8; 3],
}

/// Finds the floor polygon under a point: rooms and the gaps between them form a grid of
/// alternating 3 m and 0.25 m bands.
#[derive(Clone, Debug)]
struct FloorGrid {
    cols: usize,
    rows: usize,
    /// `(2·cols) × (2·rows)` bands, row-major by z band; the floor index or `u32::MAX`.
    cells: Vec<u32>,
}

impl FloorGrid {
    /// The band of each of four coordinates (x or z), and whether there is one (the band is
    /// meaningless where not): 3 m rooms and the 0.25 m gaps between them alternate, `n` rooms
    /// along the axis.
    #[inline(always)]
    fn band4(v: f32x4, n: usize) -> (i32x4, f32x4) {
        const PITCH: f32 = (ROOM_SIZE + GAP_SIZE) as f32;
        let q = v * f32x4::splat(1.0 / PITCH);
        // No band below 0 (NaN fails the comparisons); `band < 2n` exactly when the cell is below n.
        let valid = v.simd_ge(f32x4::ZERO) & q.simd_lt(f32x4::splat(n as f32));
        let cell = valid.select(q, f32x4::ZERO).fast_trunc_int();
        let past_room = (v - cell.round_float() * f32x4::splat(PITCH)).simd_gt(f32x4::splat(ROOM_SIZE as f32));
        (cell + cell + past_room.select(i32x4::splat(1), i32x4::ZERO), valid)
    }

    /// [`FloorGrid::band4`] of one coordinate.
    fn band(v: f32, n: usize) -> Option<usize> {
        let (band, ok) = Self::band4(f32x4::splat(v), n);
        (ok.to_bitmask() & 1 != 0).then(|| band.to_array()[0] as usize)
    }

    /// The floor polygon under a point.
    fn find(&self, x: f32, z: f32) -> Option<usize> {
        let (bx, bz) = (Self::band(x, self.cols)?, Self::band(z, self.rows)?);
        Some(self.cells[bz * 2 * self.cols + bx]).filter(|&i| i != NONE).map(|i| i as usize)
    }

    /// The floor polygon under each of four points (`NONE` where there is none or the lane
    /// is not in `lanes`, a bit mask).
    #[inline(always)]
    fn find4(&self, x: f32x4, z: f32x4, lanes: u32) -> [u32; 4] {
        let ((bx, x_ok), (bz, z_ok)) = (Self::band4(x, self.cols), Self::band4(z, self.rows));
        let index = (bz * i32x4::splat(2 * self.cols as i32) + bx).to_array();
        let ok = (x_ok & z_ok).to_bitmask() & lanes;
        let mut found = [NONE; 4];
        for l in 0..4 {
            if ok & (1 << l) != 0 {
                found[l] = self.cells[index[l] as usize];
            }
        }
        found
    }
}

/// No floor polygon.
const NONE: u32 = u32::MAX;

/// Everything static about a scene that the renderer needs, computed once.
#[derive(Clone, Debug)]
pub(super) struct SceneView {
    pub walls: Vec<Upright>,
    pub the_box: BoxView,
    floor_light: Vec<QuadLight>,
    ceiling_light: Vec<QuadLight>,
    grid: FloorGrid,
}

impl SceneView {
    /// Precomputes `scene` under `lighting`.
    pub fn new(scene: &Scene, lighting: &Lighting) -> Self {
        let walls = scene
            .walls
            .iter()
            .map(|w| {
                // The segment is stored as [s_p1, s_p0]; the polygon runs from s_p0 along the edge,
                // and miniworld's normal −(s_p1 − s_p0) × Y points into the room.
                let (p0, p1) = (w.b, w.a);
                let (dx, dz) = (p1[0] - p0[0], p1[1] - p0[1]);
                let len = (dx * dx + dz * dz).sqrt();
                Upright::new(p0, p1, WALL_HEIGHT, [dz / len, -dx / len], Paint::Wall, lighting)
            })
            .collect();
        let horizontal = |y: f64, up: bool| -> Vec<QuadLight> {
            scene
                .floor_outlines
                .iter()
                .map(|outline| {
                    // The ceiling is the outline flipped (for back-face culling).
                    let corners = if up { *outline } else { [outline[3], outline[2], outline[1], outline[0]] };
                    let n = [0.0, if up { 1.0 } else { -1.0 }, 0.0];
                    QuadLight::new(corners, corners.map(|[x, z]| lighting.intensity([x, y, z], n)))
                })
                .collect()
        };
        let (cols, rows) = (scene.layout.cols, scene.layout.rows);
        let mut cells = vec![u32::MAX; 4 * cols * rows];
        for (i, r) in scene.floors.iter().enumerate() {
            let centre = [((r.min_x + r.max_x) / 2.0) as f32, ((r.min_z + r.max_z) / 2.0) as f32];
            if let (Some(bx), Some(bz)) = (FloorGrid::band(centre[0], cols), FloorGrid::band(centre[1], rows)) {
                cells[bz * 2 * cols + bx] = i as u32;
            }
        }
        SceneView {
            walls,
            the_box: box_view(scene, lighting),
            floor_light: horizontal(0.0, true),
            ceiling_light: horizontal(WALL_HEIGHT, false),
            grid: FloorGrid { cols, rows, cells },
        }
    }

    /// The floor's (or the ceiling's) lit intensity at (x, z), or `None` where there is no floor.
    pub fn horizontal_light(&self, floor: bool, x: f32, z: f32) -> Option<f32> {
        let lights = if floor { &self.floor_light } else { &self.ceiling_light };
        self.grid.find(x, z).map(|i| lights[i].at(x, z))
    }

    /// The floor's (or the ceiling's) lit intensity at four points, and a bit mask of the
    /// lanes that have one (those in `lanes` with a floor under them); four lanes at once where
    /// the points share a floor polygon.
    #[inline(always)]
    pub fn horizontal_light4(&self, floor: bool, x: f32x4, z: f32x4, lanes: u32) -> (f32x4, u32) {
        let lights = if floor { &self.floor_light } else { &self.ceiling_light };
        let found = self.grid.find4(x, z, lanes);
        if found[0] != NONE && found == [found[0]; 4] {
            return (lights[found[0] as usize].at4(x, z), 0b1111);
        }
        let (xs, zs) = (x.to_array(), z.to_array());
        let (mut light, mut lit) = ([0.0; 4], 0);
        for l in 0..4 {
            if found[l] != NONE {
                light[l] = lights[found[l] as usize].at(xs[l], zs[l]);
                lit |= 1 << l;
            }
        }
        (f32x4::new(light), lit)
    }
}

/// The box as miniworld's `drawBox` draws it: a cube of `BOX_SIZE` on the floor, turned by its
/// yaw about +y (`glRotatef`).
fn box_view(scene: &Scene, lighting: &Lighting) -> BoxView {
    let g = scene.goal;
    let (c, s) = (core_math::cos(g.yaw), core_math::sin(g.yaw));
    let world = |[x, z]: [f64; 2]| [g.x + (x * c + z * s), g.z + (-x * s + z * c)];
    let turn = |[x, z]: [f64; 2]| [x * c + z * s, -x * s + z * c];
    let e = BOX_SIZE / 2.0;
    // Sides +x, −z, −x, +z: each runs from its first bottom corner to its second.
    let corners = [[e, e], [e, -e], [-e, -e], [-e, e]];
    let normals = [[1.0, 0.0], [0.0, -1.0], [-1.0, 0.0], [0.0, 1.0]];
    let paint = Paint::Flat(BOX_RED);
    let sides = std::array::from_fn(|i| {
        Upright::new(world(corners[i]), world(corners[(i + 1) % 4]), BOX_SIZE, turn(normals[i]), paint, lighting)
    });
    let top = [[-e, e], [e, e], [e, -e], [-e, -e]].map(world);
    let top_light = top.map(|[x, z]| lighting.intensity([x, BOX_SIZE, z], [0.0, 1.0, 0.0]));
    BoxView { sides, top: QuadLight::new(top, top_light), color: BOX_RED }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The band of a coordinate as the scalar code defined it before the four-lane version.
    fn reference_band(v: f32, n: usize) -> Option<usize> {
        const PITCH: f32 = (ROOM_SIZE + GAP_SIZE) as f32;
        if v.is_nan() || v < 0.0 {
            return None;
        }
        let cell = (v * (1.0 / PITCH)) as usize;
        let band = 2 * cell + usize::from(v - cell as f32 * PITCH > ROOM_SIZE as f32);
        (band < 2 * n).then_some(band)
    }

    #[test]
    fn four_lane_bands_are_the_scalar_bands() {
        let mut values = vec![f32::NAN, f32::INFINITY, f32::NEG_INFINITY, -0.0, 0.0, 3.0e9, -1e-7];
        // Every room and gap edge of a 5x5 maze, and around it, in steps of about 1 mm.
        values.extend((-100..17_300).map(|i| i as f32 * 0.000_97));
        values.extend((0..=6).flat_map(|c| {
            let edge = c as f32 * 3.25;
            [edge, edge + 3.0, edge.next_down(), (edge + 3.0).next_up()]
        }));
        for chunk in values.chunks_exact(4) {
            let lanes: [f32; 4] = chunk.try_into().unwrap();
            let (band, ok) = FloorGrid::band4(f32x4::new(lanes), 5);
            let (band, ok) = (band.to_array(), ok.to_bitmask());
            for l in 0..4 {
                let four = (ok & (1 << l) != 0).then_some(band[l] as usize);
                assert_eq!(four, reference_band(lanes[l], 5), "{}", lanes[l]);
            }
        }
    }

    #[test]
    fn four_lane_lighting_is_the_scalar_lighting() {
        // A positional light makes every vertex's intensity differ (the general path); the
        // reference's directional one makes faces flat (the constant path).
        let positional = Lighting { position: [1.0, 2.5, 1.0, 1.0], ..Lighting::default() };
        for lighting in [positional, Lighting::default()] {
            let wall = Upright::new([0.5, 0.25], [3.25, 0.25], WALL_HEIGHT, [0.0, 1.0], Paint::Wall, &lighting);
            let floor = [[0.0, 0.0], [3.0, 0.0], [3.0, 3.0], [0.0, 3.0]];
            let floor = QuadLight::new(floor, floor.map(|[x, z]| lighting.intensity([x, 0.0, z], [0.0, 1.0, 0.0])));
            for k in 0..200 {
                let t = k as f32 * 0.0173;
                let (x, y) = (f32x4::new([t, t * 2.0, 3.0 - t, t * 0.5]), f32x4::new([t * 0.7, 2.9 - t, t, 1.5]));
                let (xs, ys) = (x.to_array(), y.to_array());
                let four = floor.at4(x, y).to_array();
                let line = wall.light.line(xs[0]);
                let along = line.at4(y).to_array();
                for l in 0..4 {
                    assert_eq!(four[l].to_bits(), floor.at(xs[l], ys[l]).to_bits());
                    assert_eq!(along[l].to_bits(), line.at(ys[l]).to_bits());
                    assert_eq!(along[l].to_bits(), wall.light.at(xs[0], ys[l]).to_bits());
                }
            }
            // The constant path gives what the affine arithmetic gives.
            if let Some(c) = floor.constant {
                let t = &floor.triangles[0];
                assert_eq!((t.c + t.gx * 1.3 + t.gy * 2.7).to_bits(), c.to_bits());
            }
        }
    }
}
