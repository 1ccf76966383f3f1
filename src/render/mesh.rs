//! Scene geometry as lit, textured triangles, the way miniworld draws it: one quad per floor,
//! ceiling and wall piece, the box as six untextured quads, lighting per vertex.

use crate::world::{BOX_SIZE, Scene, WALL_HEIGHT};

/// Which surface a triangle's colour comes from.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Material {
    /// Brick texture.
    Wall,
    /// Floor-tile texture.
    Floor,
    /// Ceiling texture.
    Ceiling,
    /// A flat colour (RGB in 0..=1), untextured.
    Flat([u8; 3]),
}

/// A vertex: world position, texture coordinates in metres along the surface, and its lit
/// intensity (ambient + diffuse, clamped to 1, as fixed-function GL computes it per vertex).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Vertex {
    /// Position (x, y, z), metres.
    pub pos: [f64; 3],
    /// Surface coordinates, metres (divided by the texture's span when sampled).
    pub uv: [f64; 2],
    /// Lit intensity in 0..=1.
    pub light: f64,
}

/// A triangle with its face normal (for back-face culling) and material.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Triangle {
    /// Corners.
    pub v: [Vertex; 3],
    /// Unit normal of the front face.
    pub normal: [f64; 3],
    /// Surface.
    pub material: Material,
}

/// Lighting of the reference (`miniworld.py`, `_render_static`): one positional light with
/// ambient and diffuse terms, GL's default global ambient, no attenuation.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Lighting {
    /// Light position (x, y, z).
    pub position: [f64; 3],
    /// The light's ambient intensity.
    pub ambient: f64,
    /// The light's diffuse intensity.
    pub diffuse: f64,
    /// `GL_LIGHT_MODEL_AMBIENT`, which the reference leaves at GL's default.
    pub global_ambient: f64,
}

impl Default for Lighting {
    fn default() -> Self {
        Lighting { position: [0.0, 2.5, 0.0], ambient: 0.45, diffuse: 0.7, global_ambient: 0.2 }
    }
}

impl Lighting {
    fn intensity(&self, p: [f64; 3], n: [f64; 3]) -> f64 {
        let l = sub(self.position, p);
        let len = dot(l, l).sqrt();
        let ndotl = if len > 0.0 { (dot(n, l) / len).max(0.0) } else { 0.0 };
        (self.global_ambient + self.ambient + self.diffuse * ndotl).min(1.0)
    }
}

/// The red of the goal box (`Box(color='red')`, no colour bias).
pub const BOX_RED: [u8; 3] = [255, 0, 0];

/// Builds the triangles of a maze scene.
pub fn maze_triangles(scene: &Scene, lighting: &Lighting) -> Vec<Triangle> {
    let mut out = Vec::new();
    let mut quad = |corners: [[f64; 3]; 4], uvs: [[f64; 2]; 4], normal: [f64; 3], material: Material| {
        let vs =
            [0, 1, 2, 3].map(|i| Vertex { pos: corners[i], uv: uvs[i], light: lighting.intensity(corners[i], normal) });
        out.push(Triangle { v: [vs[0], vs[1], vs[2]], normal, material });
        out.push(Triangle { v: [vs[0], vs[2], vs[3]], normal, material });
    };
    let h = WALL_HEIGHT;
    for r in &scene.floors {
        let xz = [[r.min_x, r.min_z], [r.max_x, r.min_z], [r.max_x, r.max_z], [r.min_x, r.max_z]];
        quad(xz.map(|[x, z]| [x, 0.0, z]), xz, [0.0, 1.0, 0.0], Material::Floor);
        quad(xz.map(|[x, z]| [x, h, z]), xz, [0.0, -1.0, 0.0], Material::Ceiling);
    }
    for w in &scene.walls {
        // The segment is stored as [s_p1, s_p0]; the polygon runs from s_p0 along the edge.
        let (p0, p1) = (w.b, w.a);
        let (dx, dz) = (p1[0] - p0[0], p1[1] - p0[1]);
        let len = (dx * dx + dz * dz).sqrt();
        // miniworld: normal = −(s_p1 − s_p0) × Y, normalised: into the room.
        let normal = [dz / len, 0.0, -dx / len];
        quad(
            [[p0[0], 0.0, p0[1]], [p0[0], h, p0[1]], [p1[0], h, p1[1]], [p1[0], 0.0, p1[1]]],
            [[0.0, 0.0], [0.0, h], [len, h], [len, 0.0]],
            normal,
            Material::Wall,
        );
    }
    // The box: a cube of BOX_SIZE on the floor, turned by its yaw about +y (glRotatef).
    let g = scene.goal;
    let (c, s) = (core_math::cos(g.yaw), core_math::sin(g.yaw));
    let world = |[x, y, z]: [f64; 3]| [g.x + (x * c + z * s), y, g.z + (-x * s + z * c)];
    let turn = |[x, y, z]: [f64; 3]| [x * c + z * s, y, -x * s + z * c];
    let e = BOX_SIZE / 2.0;
    let faces: [([f64; 3], [[f64; 3]; 4]); 6] = [
        ([1.0, 0.0, 0.0], [[e, 0.0, e], [e, 0.0, -e], [e, BOX_SIZE, -e], [e, BOX_SIZE, e]]),
        ([-1.0, 0.0, 0.0], [[-e, 0.0, -e], [-e, 0.0, e], [-e, BOX_SIZE, e], [-e, BOX_SIZE, -e]]),
        ([0.0, 0.0, 1.0], [[-e, 0.0, e], [e, 0.0, e], [e, BOX_SIZE, e], [-e, BOX_SIZE, e]]),
        ([0.0, 0.0, -1.0], [[e, 0.0, -e], [-e, 0.0, -e], [-e, BOX_SIZE, -e], [e, BOX_SIZE, -e]]),
        ([0.0, 1.0, 0.0], [[-e, BOX_SIZE, e], [e, BOX_SIZE, e], [e, BOX_SIZE, -e], [-e, BOX_SIZE, -e]]),
        ([0.0, -1.0, 0.0], [[-e, 0.0, -e], [e, 0.0, -e], [e, 0.0, e], [-e, 0.0, e]]),
    ];
    for (n, corners) in faces {
        quad(corners.map(world), [[0.0; 2]; 4], turn(n), Material::Flat(BOX_RED));
    }
    out
}

pub(crate) fn sub(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

pub(crate) fn dot(a: [f64; 3], b: [f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}
