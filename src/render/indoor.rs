//! Houses as triangles: floors, ceilings and walls, and furniture built from boxes in code
//! (chairs with legs, seat and backrest; tables, desks, sofas, armchairs, beds, plants, TVs,
//! toilets), flat-shaded by one fixed light; the agent's view through [`rasterize`](super::rasterize) and a
//! top-down map of the house, its free space, the goal's view points and a path.

use super::Image;
use super::raster::{Camera, Frame, Mesh, Triangle, rasterize_some};
use super::rooms::{RoomCulling, camera_window};
use crate::house::{CAMERA_HEIGHT, Category, House, NavGrid, Obb, Object, RoomType, ViewPoint};

/// The horizontal field of view of the paper's Habitat camera, in degrees.
pub const HOUSE_HFOV_DEG: f64 = 79.0;
/// The colour where nothing is drawn (never seen inside a closed house).
const BACKGROUND: [u8; 3] = [0, 0, 0];
/// Direction towards the light (normalised when used).
const LIGHT: [f64; 3] = [0.35, 0.85, 0.4];
/// Wall and ceiling colours.
const WALL: [u8; 3] = [222, 216, 200];
const CEILING: [u8; 3] = [240, 240, 235];

/// The triangles of an indoor scene (a house, an imported scene), built once; frames from any
/// pose.
#[derive(Clone, Debug)]
pub struct IndoorRenderer {
    mesh: Mesh,
    /// A house's rooms, to draw only those the eye can see (`None`: any other mesh).
    rooms: Option<RoomCulling>,
}

impl IndoorRenderer {
    /// Builds a house's mesh.
    pub fn new(house: &House) -> Self {
        let (mesh, rooms_of) = house_mesh_by_room(house);
        IndoorRenderer { mesh, rooms: Some(RoomCulling::new(house, rooms_of)) }
    }

    /// A renderer of any mesh.
    pub fn from_mesh(mesh: Mesh) -> Self {
        IndoorRenderer { mesh, rooms: None }
    }

    /// The triangles.
    pub fn mesh(&self) -> &Mesh {
        &self.mesh
    }

    /// How many of the triangles a frame from `(x, z)` at the camera's height draws at most,
    /// whichever way it looks: those of the rooms that can be seen from there (every triangle
    /// where the mesh is not a house's, or the room test is off).
    pub fn drawn_triangles(&self, position: [f64; 2]) -> usize {
        match self.drawn([position[0], CAMERA_HEIGHT, position[1]], None) {
            Some(drawn) => drawn.iter().filter(|&&d| d).count(),
            None => self.mesh.triangles.len(),
        }
    }

    /// Which triangles a frame from `eye` draws (`None`: all of them), looking only where
    /// `camera` looks (`None`: all round).
    fn drawn(&self, eye: [f64; 3], camera: Option<&Camera>) -> Option<Vec<bool>> {
        let view = camera.and_then(|c| {
            let tan_h = core_math::tan(c.hfov_deg.to_radians() / 2.0);
            camera_window(c.yaw, c.pitch, tan_h, tan_h * c.height as f64 / c.width as f64)
        });
        self.rooms.as_ref().and_then(|r| r.drawn(eye, view))
    }

    /// The agent's view from `(x, z)` at `yaw` and `pitch` (radians), the camera at 0.88 m.
    pub fn render(&self, position: [f64; 2], yaw: f64, pitch: f64, size: [usize; 2]) -> Frame {
        self.render_from([position[0], CAMERA_HEIGHT, position[1]], yaw, pitch, size)
    }

    /// The view from the eye point `eye` (x, y, z) at the Habitat camera's field of view.
    pub fn render_from(&self, eye: [f64; 3], yaw: f64, pitch: f64, size: [usize; 2]) -> Frame {
        let camera = Camera { eye, yaw, pitch, hfov_deg: HOUSE_HFOV_DEG, width: size[0], height: size[1] };
        rasterize_some(&self.mesh, self.drawn(eye, Some(&camera)).as_deref(), &camera, BACKGROUND)
    }
}

/// Flat shading, the same for every indoor mesh: the colour times 0.55 + 0.45 · max(0, n · light).
pub fn shade(rgb: [u8; 3], normal: [f64; 3]) -> [u8; 3] {
    let len = (LIGHT[0] * LIGHT[0] + LIGHT[1] * LIGHT[1] + LIGHT[2] * LIGHT[2]).sqrt();
    let lambert = ((normal[0] * LIGHT[0] + normal[1] * LIGHT[1] + normal[2] * LIGHT[2]) / len).max(0.0);
    rgb.map(|c| (f64::from(c) * (0.55 + 0.45 * lambert)).round().min(255.0) as u8)
}

/// A box face's corners, each as (a, b, y) indices into the box's ranges.
type FaceCorners = [(usize, usize, usize); 4];

/// Adds the box `a × b × y` of `frame`'s local coordinates (forward, right, up) to `mesh`.
fn push_box(mesh: &mut Mesh, frame: &Obb, a: [f64; 2], b: [f64; 2], y: [f64; 2], rgb: [u8; 3], instance: u32) {
    let (f, r) = frame.axes();
    let point = |ai: usize, bi: usize, yi: usize| {
        let p = frame.to_world([a[ai], b[bi]]);
        [p[0], y[yi], p[1]]
    };
    // Faces as (four corners by (a, b, y) index, outward normal).
    let faces: [(FaceCorners, [f64; 3]); 6] = [
        ([(1, 0, 0), (1, 1, 0), (1, 1, 1), (1, 0, 1)], [f[0], 0.0, f[1]]),
        ([(0, 1, 0), (0, 0, 0), (0, 0, 1), (0, 1, 1)], [-f[0], 0.0, -f[1]]),
        ([(1, 1, 0), (0, 1, 0), (0, 1, 1), (1, 1, 1)], [r[0], 0.0, r[1]]),
        ([(0, 0, 0), (1, 0, 0), (1, 0, 1), (0, 0, 1)], [-r[0], 0.0, -r[1]]),
        ([(0, 0, 1), (1, 0, 1), (1, 1, 1), (0, 1, 1)], [0.0, 1.0, 0.0]),
        ([(0, 0, 0), (0, 1, 0), (1, 1, 0), (1, 0, 0)], [0.0, -1.0, 0.0]),
    ];
    for (corners, normal) in faces {
        if normal[1] < 0.0 && y[0] <= 0.0 {
            continue; // the bottom of a box on the floor is never seen
        }
        let [p0, p1, p2, p3] = corners.map(|(i, j, k)| point(i, j, k));
        let rgb = shade(rgb, normal);
        mesh.triangles.push(Triangle { v: [p0, p1, p2], normal, rgb, instance });
        mesh.triangles.push(Triangle { v: [p0, p2, p3], normal, rgb, instance });
    }
}

/// A horizontal rectangle at height `y`.
fn push_flat(mesh: &mut Mesh, min: [f64; 2], max: [f64; 2], y: f64, rgb: [u8; 3], up: bool) {
    let normal = [0.0, if up { 1.0 } else { -1.0 }, 0.0];
    let rgb = shade(rgb, normal);
    let (a, b, c, d) = ([min[0], y, min[1]], [max[0], y, min[1]], [max[0], y, max[1]], [min[0], y, max[1]]);
    mesh.triangles.push(Triangle { v: [a, b, c], normal, rgb, instance: 0 });
    mesh.triangles.push(Triangle { v: [a, c, d], normal, rgb, instance: 0 });
}

/// The floor colour of a room type.
fn floor_colour(kind: RoomType) -> [u8; 3] {
    match kind {
        RoomType::Living => [170, 132, 92],
        RoomType::Kitchen => [196, 196, 186],
        RoomType::Bedroom => [146, 116, 88],
        RoomType::Bathroom => [206, 218, 224],
        RoomType::Office => [136, 138, 148],
    }
}

/// Every triangle of a house: floors and ceilings per room, walls, then furniture.
pub fn house_mesh(house: &House) -> Mesh {
    house_mesh_by_room(house).0
}

/// [`house_mesh`], with the rooms each triangle can be seen from (a bit each): a room's floor
/// and ceiling and the furniture standing wholly inside it, that room; a wall piece, every
/// room whose rectangle its footprint touches (each point of a wall's surface lies in one of
/// them). A house of more than [`super::rooms::MAX_ROOMS`] rooms is drawn whole.
fn house_mesh_by_room(house: &House) -> (Mesh, Vec<u64>) {
    let mut mesh = Mesh::default();
    let mut rooms_of = Vec::new();
    let mut tag = |mesh: &Mesh, rooms: u64| rooms_of.resize(mesh.triangles.len(), rooms);
    let bit = |i: usize| 1u64.checked_shl(i as u32).unwrap_or(0);
    for (i, room) in house.rooms.iter().enumerate() {
        push_flat(&mut mesh, room.min, room.max, 0.0, floor_colour(room.kind), true);
        push_flat(&mut mesh, room.min, room.max, house.wall_height, CEILING, false);
        tag(&mesh, bit(i));
    }
    for wall in &house.walls {
        let fp = wall.footprint();
        push_box(
            &mut mesh,
            &fp,
            [-fp.half[0], fp.half[0]],
            [-fp.half[1], fp.half[1]],
            [0.0, house.wall_height],
            WALL,
            0,
        );
        let touches =
            |r: &&crate::house::Room| (0..2).all(|k| r.min[k] <= wall.max[k] + 1e-9 && wall.min[k] - 1e-9 <= r.max[k]);
        let rooms = house.rooms.iter().enumerate().filter(|(_, r)| touches(r)).fold(0, |m, (i, _)| m | bit(i));
        tag(&mesh, rooms);
    }
    for object in &house.objects {
        push_object(&mut mesh, object);
        let within =
            house.rooms.get(object.room).is_some_and(|r| object.footprint.corners().iter().all(|&c| r.contains(c)));
        // Furniture reaching out of its room is seen from wherever its walls are.
        tag(&mesh, if within { bit(object.room) } else { u64::MAX });
    }
    (mesh, rooms_of)
}

/// One of four colours by the object's variant.
fn variant(palette: [[u8; 3]; 4], object: &Object) -> [u8; 3] {
    palette[object.variant as usize % 4]
}

/// An object's boxes, in its footprint's frame (forward a, right b; its front faces +a).
fn push_object(mesh: &mut Mesh, o: &Object) {
    let fp = o.footprint;
    let [ha, hb] = fp.half;
    let (h, id) = (o.height, o.instance);
    let mut add = |a: [f64; 2], b: [f64; 2], y: [f64; 2], rgb: [u8; 3]| push_box(mesh, &fp, a, b, y, rgb, id);
    let legs = |add: &mut dyn FnMut([f64; 2], [f64; 2], [f64; 2], [u8; 3]), top: f64, t: f64, rgb: [u8; 3]| {
        for (sa, sb) in [(-1.0, -1.0), (-1.0, 1.0), (1.0, -1.0), (1.0, 1.0)] {
            let (ca, cb) = (sa * (ha - t), sb * (hb - t));
            add([ca - t, ca + t], [cb - t, cb + t], [0.0, top], rgb);
        }
    };
    match o.category {
        Category::Chair => {
            let rgb = variant([[150, 40, 30], [70, 45, 30], [40, 60, 125], [35, 35, 35]], o);
            let seat = 0.45;
            legs(&mut add, seat - 0.04, 0.02, rgb);
            add([-ha, ha], [-hb, hb], [seat - 0.04, seat], rgb);
            add([-ha, -ha + 0.05], [-hb, hb], [seat, h], rgb);
        }
        Category::Table | Category::Desk => {
            let rgb = variant([[120, 80, 50], [95, 65, 40], [160, 120, 80], [80, 80, 80]], o);
            legs(&mut add, h - 0.04, 0.03, rgb);
            add([-ha, ha], [-hb, hb], [h - 0.04, h], rgb);
        }
        Category::Sofa | Category::Armchair => {
            let rgb = variant([[80, 90, 115], [115, 60, 55], [95, 105, 80], [130, 120, 105]], o);
            let arm = 0.15f64.min(hb / 3.0);
            add([-ha, ha], [-hb, hb], [0.0, 0.42], rgb);
            add([-ha, -ha + 0.2], [-hb, hb], [0.42, h], rgb);
            add([-ha + 0.2, ha], [-hb, -hb + arm], [0.42, 0.62], rgb);
            add([-ha + 0.2, ha], [hb - arm, hb], [0.42, 0.62], rgb);
        }
        Category::Bed => {
            let frame = variant([[100, 70, 50], [70, 50, 40], [140, 110, 80], [60, 60, 70]], o);
            let sheet = variant([[230, 230, 240], [200, 215, 235], [235, 220, 200], [215, 235, 215]], o);
            add([-ha, ha], [-hb, hb], [0.0, 0.32], frame);
            add([-ha + 0.05, ha], [-hb + 0.02, hb - 0.02], [0.32, 0.55], sheet);
            add([-ha, -ha + 0.06], [-hb, hb], [0.0, h], frame);
            add([-ha + 0.1, -ha + 0.45], [-hb + 0.15, hb - 0.15], [0.55, 0.66], [245, 245, 245]);
        }
        Category::Plant => {
            add([-ha * 0.6, ha * 0.6], [-hb * 0.6, hb * 0.6], [0.0, 0.35], [150, 80, 50]);
            let green = variant([[40, 130, 50], [60, 150, 40], [30, 110, 70], [80, 140, 60]], o);
            add([-ha, ha], [-hb, hb], [0.35, h - 0.2], green);
            add([-ha * 0.6, ha * 0.6], [-hb * 0.6, hb * 0.6], [h - 0.2, h], green);
        }
        Category::Tv => {
            add([-ha, ha], [-hb, hb], [0.0, 0.5], [60, 60, 60]);
            add([-0.03, 0.03], [-hb, hb], [0.55, h], [12, 12, 16]);
            add([-0.06, 0.0], [-0.1, 0.1], [0.5, 0.6], [40, 40, 40]);
        }
        Category::Toilet => {
            let white = [245, 245, 245];
            add([-ha + 0.15, ha], [-hb, hb], [0.0, 0.42], white);
            add([-ha, -ha + 0.18], [-hb, hb], [0.0, h], white);
        }
    }
}

/// Colours of the top-down map.
const MAP_OUTSIDE: [u8; 3] = [32, 32, 36];
const MAP_WALL: [u8; 3] = [20, 20, 20];
const MAP_PATH: [u8; 3] = [30, 90, 230];

/// The top-down map: rooms (floor colours), the free space of the main component (lighter),
/// furniture (chairs red, goal instances outlined by their view points in green), a path in
/// blue from its start (a white dot), `scale` pixels per metre.
pub fn render_house_top_down(
    house: &House,
    grid: &NavGrid,
    view_points: &[ViewPoint],
    path: &[[f64; 2]],
    scale: f64,
) -> Image {
    let (w, h) = ((house.extent[0] * scale).ceil() as usize, (house.extent[1] * scale).ceil() as usize);
    let mut image = Image::filled(w, h, MAP_OUTSIDE);
    let walls: Vec<Obb> = house.walls.iter().map(|wall| wall.footprint()).collect();
    let put = |image: &mut Image, x: usize, y: usize, rgb: [u8; 3]| {
        let i = (y * w + x) * 3;
        image.rgb[i..i + 3].copy_from_slice(&rgb);
    };
    for y in 0..h {
        for x in 0..w {
            let p = [(x as f64 + 0.5) / scale, (y as f64 + 0.5) / scale];
            let mut rgb = match house.room_at(p) {
                Some(r) => {
                    let base = floor_colour(house.rooms[r].kind);
                    let free = grid.cell_of(p).is_some_and(|c| grid.is_main(c));
                    if free { base.map(|c| c / 2 + 128) } else { base.map(|c| c / 2) }
                }
                None => MAP_OUTSIDE,
            };
            if let Some(o) = house.objects.iter().rev().find(|o| o.footprint.distance(p) == 0.0) {
                rgb = map_colour(o.category);
            }
            if walls.iter().any(|wall| wall.distance(p) == 0.0) {
                rgb = MAP_WALL;
            }
            put(&mut image, x, y, rgb);
        }
    }
    draw_marks(&mut image, view_points, path, scale);
    image
}

/// View points (green dots) and a path (blue, from a white start dot) over a map whose
/// origin is the world's (0, 0), `scale` pixels per metre.
fn draw_marks(image: &mut Image, view_points: &[ViewPoint], path: &[[f64; 2]], scale: f64) {
    let (w, h) = (image.width, image.height);
    let put = |image: &mut Image, x: usize, y: usize, rgb: [u8; 3]| {
        let i = (y * w + x) * 3;
        image.rgb[i..i + 3].copy_from_slice(&rgb);
    };
    let dot = |image: &mut Image, p: [f64; 2], radius: f64, rgb: [u8; 3]| {
        let (cx, cy) = (p[0] * scale, p[1] * scale);
        let r = radius * scale;
        let (x0, x1) = ((cx - r).floor().max(0.0) as usize, ((cx + r).ceil() as usize).min(w));
        let (y0, y1) = ((cy - r).floor().max(0.0) as usize, ((cy + r).ceil() as usize).min(h));
        for y in y0..y1 {
            for x in x0..x1 {
                let (dx, dy) = (x as f64 + 0.5 - cx, y as f64 + 0.5 - cy);
                if dx * dx + dy * dy <= r * r {
                    put(image, x, y, rgb);
                }
            }
        }
    };
    for v in view_points {
        dot(image, v.position, 0.025, [40, 200, 60]);
    }
    for pair in path.windows(2) {
        let (a, b) = (pair[0], pair[1]);
        let len = ((b[0] - a[0]) * (b[0] - a[0]) + (b[1] - a[1]) * (b[1] - a[1])).sqrt();
        let n = (len * scale).ceil().max(1.0) as usize;
        for k in 0..=n {
            let t = k as f64 / n as f64;
            dot(image, [a[0] + (b[0] - a[0]) * t, a[1] + (b[1] - a[1]) * t], 0.03, MAP_PATH);
        }
    }
    if let (Some(&first), Some(&last)) = (path.first(), path.last()) {
        dot(image, last, 0.09, MAP_PATH);
        dot(image, first, 0.12, [255, 255, 255]);
    }
}

/// The top-down map of a grid (an imported scene's free space): the main component light,
/// other free cells grey, cells with a floor but blocked dark, no floor black; `boxes` (floor
/// bounds and a colour, e.g. goal instances) drawn over it; view points and a path as in
/// [`render_house_top_down`]. `has_floor` tells the floor cells.
pub fn render_grid_top_down(
    grid: &NavGrid,
    has_floor: &dyn Fn([usize; 2]) -> bool,
    boxes: &[([f64; 2], [f64; 2], [u8; 3])],
    view_points: &[ViewPoint],
    path: &[[f64; 2]],
    scale: f64,
) -> Image {
    let (ex, ez) = (grid.cols as f64 * crate::house::GRID_CELL, grid.rows as f64 * crate::house::GRID_CELL);
    let (w, h) = ((ex * scale).ceil() as usize, (ez * scale).ceil() as usize);
    let mut image = Image::filled(w, h, [0, 0, 0]);
    let to_world = |x: f64, y: f64| [grid.origin[0] + x / scale, grid.origin[1] + y / scale];
    for y in 0..h {
        for x in 0..w {
            let p = to_world(x as f64 + 0.5, y as f64 + 0.5);
            let rgb = match grid.cell_of(p) {
                Some(c) if grid.is_main(c) => [215, 215, 205],
                Some(c) if grid.is_free(c) => [140, 140, 135],
                Some(c) if has_floor(c) => [70, 70, 75],
                _ => [0, 0, 0],
            };
            let rgb = boxes
                .iter()
                .rev()
                .find(|(lo, hi, _)| (lo[0]..=hi[0]).contains(&p[0]) && (lo[1]..=hi[1]).contains(&p[1]))
                .map_or(rgb, |b| b.2);
            let i = (y * w + x) * 3;
            image.rgb[i..i + 3].copy_from_slice(&rgb);
        }
    }
    let shifted = |q: [f64; 2]| [q[0] - grid.origin[0], q[1] - grid.origin[1]];
    let marks: Vec<ViewPoint> = view_points.iter().map(|v| ViewPoint { position: shifted(v.position), ..*v }).collect();
    let path: Vec<[f64; 2]> = path.iter().map(|&q| shifted(q)).collect();
    draw_marks(&mut image, &marks, &path, scale);
    image
}

/// A category's colour on the top-down map (and on the MCAP log's house).
pub fn map_colour(category: Category) -> [u8; 3] {
    match category {
        Category::Chair => [220, 40, 40],
        Category::Table | Category::Desk => [120, 80, 50],
        Category::Sofa | Category::Armchair => [90, 100, 140],
        Category::Bed => [200, 200, 215],
        Category::Plant => [50, 150, 60],
        Category::Tv => [20, 20, 24],
        Category::Toilet => [250, 250, 250],
    }
}

/// A colour per instance id for the instance view (0, the structure, is black).
pub fn instance_colour(instance: u32) -> [u8; 3] {
    if instance == 0 {
        return [0, 0, 0];
    }
    let h = instance.wrapping_mul(2_654_435_761);
    [(h >> 24) as u8 | 64, (h >> 16) as u8 | 64, (h >> 8) as u8 | 64]
}
