//! The task on a scene a user brings (`vsn house import`): free space from the mesh, goal
//! instances from HM3D's semantics or from node labels, view points from the instance view,
//! and episodes sampled as for generated houses.
//!
//! Free space (single storey): a cell's floor is the lowest up-facing triangle (normal within
//! 45° of up) above its centre; the cell is free when no triangle, clipped to the band from
//! the floor + `max_climb` to the floor + the agent's height, comes within the agent's radius
//! of the centre in the floor plane (Recast's walkable-climb and height rules, on vsn's grid).
//! Motion follows Habitat's navmesh rule on that grid ([`GridCollider`]).

use std::sync::{Arc, OnceLock};

use rayon::prelude::*;

use super::world::{Collider, GridCollider, IndoorWorld};
use crate::house::{
    AGENT_RADIUS, CAMERA_HEIGHT, Category, Episode, GOAL_CATEGORIES, GRID_CELL, GoalSet, MAX_VIEW_DISTANCE, NavGrid,
    ViewPoint, nearest_instance, sample_start,
};
use crate::render::{IndoorRenderer, Mesh, Triangle, shade};
use crate::scene::{ImportedScene, SemanticObject};
use crate::seed::SeedTree;

/// Settings of the free-space rules.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ImportOptions {
    /// The highest step the agent climbs, in metres (Habitat's navmesh default 0.2).
    pub max_climb: f64,
    /// The agent's height, in metres (Habitat's ObjectNav agent 0.88).
    pub agent_height: f64,
}

impl Default for ImportOptions {
    fn default() -> Self {
        ImportOptions { max_climb: 0.2, agent_height: 0.88 }
    }
}

/// One goal-able object of an imported scene.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct SceneInstance {
    /// Its instance id.
    pub instance: u32,
    /// Its name (the raw semantic category, or the node's name).
    pub name: String,
    /// Its goal category, when its name maps to one.
    pub category: Option<Category>,
    /// Bounds of its triangles (x, y, z).
    pub min: [f64; 3],
    /// Bounds of its triangles (x, y, z).
    pub max: [f64; 3],
}

impl SceneInstance {
    /// The centre of its floor-plane bounds.
    pub fn centre(&self) -> [f64; 2] {
        [(self.min[0] + self.max[0]) / 2.0, (self.min[2] + self.max[2]) / 2.0]
    }
}

/// The goal category of a raw name, after HM3D's mapping to mpcat40 in spirit: any name with
/// "chair" is a chair, "bed", "plant", "toilet", "tv"/"monitor"/"television", "sofa"/"couch".
pub fn category_of_name(name: &str) -> Option<Category> {
    let n = name.to_ascii_lowercase();
    let has = |w: &str| n.contains(w);
    if has("chair") {
        Some(Category::Chair)
    } else if has("sofa") || has("couch") {
        Some(Category::Sofa)
    } else if has("bed") {
        Some(Category::Bed)
    } else if has("plant") {
        Some(Category::Plant)
    } else if has("toilet") {
        Some(Category::Toilet)
    } else if n == "tv" || has("tv_") || has("monitor") || has("television") {
        Some(Category::Tv)
    } else {
        None
    }
}

/// An imported scene made ready for the task.
#[derive(Debug)]
pub struct ImportedWorld {
    /// The free space.
    pub grid: Arc<NavGrid>,
    /// The objects that can be goals.
    pub instances: Vec<SceneInstance>,
    floor: Vec<f64>,
    rgb: Mesh,
    instance_mesh: Mesh,
    goals: [OnceLock<Option<GoalSet>>; GOAL_CATEGORIES.len()],
}

/// The largest grid accepted (cells), about 200 m × 200 m.
const MAX_CELLS: usize = 16_000_000;

impl ImportedWorld {
    /// Builds the world of `scene`. Instances come from `semantic` (HM3D's semantic mesh and
    /// its `.semantic.txt`) when given, else from `labels` (node name → category).
    pub fn build(
        scene: &ImportedScene,
        semantic: Option<(&ImportedScene, &[SemanticObject])>,
        labels: &[(String, Category)],
        options: ImportOptions,
    ) -> Result<Self, String> {
        if scene.triangles.is_empty() {
            return Err("the scene has no triangles".to_string());
        }
        let node_label = |node: usize| {
            let name = scene.node_names.get(node)?.as_deref()?;
            labels.iter().position(|(n, _)| n == name).map(|k| (k, name))
        };
        // Instances: semantic triangles by their vertex colour, or labelled render nodes.
        let mut instances: Vec<SceneInstance> = Vec::new();
        let mut instance_mesh = Mesh::default();
        let grow = |instances: &mut Vec<SceneInstance>, id: u32, name: &str, category, v: &[[f64; 3]; 3]| {
            let k = match instances.iter().position(|i| i.instance == id) {
                Some(k) => k,
                None => {
                    instances.push(SceneInstance {
                        instance: id,
                        name: name.to_string(),
                        category,
                        min: [f64::INFINITY; 3],
                        max: [f64::NEG_INFINITY; 3],
                    });
                    instances.len() - 1
                }
            };
            for p in v {
                for (a, &x) in p.iter().enumerate() {
                    instances[k].min[a] = instances[k].min[a].min(x);
                    instances[k].max[a] = instances[k].max[a].max(x);
                }
            }
        };
        match semantic {
            Some((mesh, objects)) => {
                for t in &mesh.triangles {
                    let object = t.vertex_rgb.and_then(|c| objects.iter().find(|o| o.rgb == c));
                    let id = object.map_or(0, |o| o.id);
                    if let Some(o) = object.filter(|o| o.id != 0) {
                        grow(&mut instances, o.id, &o.category, category_of_name(&o.category), &t.v);
                    }
                    instance_mesh.triangles.push(Triangle { v: t.v, normal: [0.0; 3], rgb: [0, 0, 0], instance: id });
                }
            }
            None => {
                for t in &scene.triangles {
                    let id = match node_label(t.node) {
                        Some((k, name)) => {
                            grow(&mut instances, t.node as u32 + 1, name, Some(labels[k].1), &t.v);
                            t.node as u32 + 1
                        }
                        None => 0,
                    };
                    instance_mesh.triangles.push(Triangle { v: t.v, normal: [0.0; 3], rgb: [0, 0, 0], instance: id });
                }
            }
        }
        instances.sort_by_key(|i| i.instance);
        let rgb = Mesh {
            triangles: scene
                .triangles
                .iter()
                .zip(instance_mesh.triangles.iter().map(|t| t.instance).chain(std::iter::repeat(0)))
                .map(|(t, id)| {
                    let n = normal(&t.v);
                    // Two-sided (imported windings vary); lit as if facing the light.
                    let lit = if n[1] < 0.0 { [-n[0], -n[1], -n[2]] } else { n };
                    Triangle {
                        v: t.v,
                        normal: [0.0; 3],
                        rgb: shade(t.rgb, lit),
                        instance: if semantic.is_some() { 0 } else { id },
                    }
                })
                .collect(),
        };
        let (grid, floor) = free_space(scene, options)?;
        Ok(ImportedWorld { grid: Arc::new(grid), instances, floor, rgb, instance_mesh, goals: Default::default() })
    }

    /// Whether cell `[c, r]` has a floor under it.
    pub fn has_floor(&self, cell: [usize; 2]) -> bool {
        self.floor[cell[1] * self.grid.cols + cell[0]].is_finite()
    }

    /// The scene's RGB mesh.
    pub fn mesh(&self) -> &Mesh {
        &self.rgb
    }

    /// The floor height of the cell holding `p` (or of the nearest cell with a floor within
    /// 0.1 m), 0 where there is none.
    pub fn floor_at(&self, p: [f64; 2]) -> f64 {
        let Some([c, r]) = self.grid.cell_of(p) else { return 0.0 };
        let mut best: Option<(usize, f64)> = None;
        for dr in -2isize..=2 {
            for dc in -2isize..=2 {
                let (cc, rr) = (c as isize + dc, r as isize + dr);
                if cc < 0 || rr < 0 || cc as usize >= self.grid.cols || rr as usize >= self.grid.rows {
                    continue;
                }
                let h = self.floor[rr as usize * self.grid.cols + cc as usize];
                let d = (dc * dc + dr * dr) as usize;
                if h.is_finite() && best.is_none_or(|(bd, _)| d < bd) {
                    best = Some((d, h));
                }
            }
        }
        best.map_or(0.0, |(_, h)| h)
    }

    /// View points of one instance: lattice cells of the main component within 1 m of its
    /// floor-plane bounds from which the instance view shows it at pitch −30°, 0° or +30°.
    fn view_points_of(&self, instance: &SceneInstance) -> Vec<ViewPoint> {
        let renderer = IndoorRenderer::from_mesh(self.instance_mesh.clone());
        let (lo, hi) = ([instance.min[0], instance.min[2]], [instance.max[0], instance.max[2]]);
        let box_distance = |p: [f64; 2]| {
            let dx = (lo[0] - p[0]).max(p[0] - hi[0]).max(0.0);
            let dz = (lo[1] - p[1]).max(p[1] - hi[1]).max(0.0);
            (dx * dx + dz * dz).sqrt()
        };
        let centre = instance.centre();
        let candidates: Vec<[usize; 2]> = self
            .grid
            .main_cells()
            .into_iter()
            .filter(|c| c[0] % 2 == 0 && c[1] % 2 == 0 && box_distance(self.grid.centre(*c)) <= MAX_VIEW_DISTANCE)
            .collect();
        candidates
            .par_iter()
            .filter_map(|&cell| {
                let p = self.grid.centre(cell);
                let yaw = core_math::atan2(-(centre[1] - p[1]), centre[0] - p[0]);
                let eye = [p[0], self.floor_at(p) + CAMERA_HEIGHT, p[1]];
                let seen = [-30f64, 0.0, 30.0].iter().any(|pitch| {
                    renderer.render_from(eye, yaw, pitch.to_radians(), [64, 64]).instances.contains(&instance.instance)
                });
                seen.then_some(ViewPoint { cell, position: p, yaw, instance: instance.instance })
            })
            .collect()
    }

    /// `count` episodes for `category`, drawn from seed-tree node `import/episodes` of root
    /// `seed`, with geodesic start distances in `band`.
    pub fn episodes(&self, category: Category, count: usize, seed: u64, band: (f64, f64)) -> Vec<Episode> {
        let Some(goal) = self.goal(category) else { return Vec::new() };
        let mut rng = SeedTree::new(seed).child("import").child("episodes").stream();
        let centre_of =
            |i: u32| self.instances.iter().find(|s| s.instance == i).map_or([0.0; 2], SceneInstance::centre);
        let cells = self.grid.main_cells();
        (0..count).filter_map(|_| sample_start(&mut rng, &self.grid, &cells, goal, &centre_of, band, 0)).collect()
    }
}

impl ImportedWorld {
    /// Habitat's episodes as vsn episodes: the start (x, z) and yaw, the goal category of the
    /// episode's `object_category`, and vsn's own geodesic start distance (compare it with the
    /// dataset's `info.geodesic_distance`); episodes whose category has no goal here are left out.
    pub fn episodes_from_habitat(&self, episodes: &[crate::scene::HabitatEpisode]) -> Vec<Episode> {
        episodes
            .iter()
            .filter_map(|h| {
                let category = category_of_name(&h.object_category)?;
                let goal = self.goal(category)?;
                let start = [h.start_position[0], h.start_position[2]];
                let geodesic = goal.distance(&self.grid, start);
                let centre_of =
                    |i: u32| self.instances.iter().find(|s| s.instance == i).map_or([0.0; 2], SceneInstance::centre);
                let (euclidean, closest_goal) = nearest_instance(goal, &centre_of, start);
                Some(Episode { house: 0, start, yaw: h.yaw(), category, geodesic, euclidean, closest_goal })
            })
            .collect()
    }
}

impl IndoorWorld for ImportedWorld {
    fn grid(&self) -> &NavGrid {
        &self.grid
    }

    fn goal(&self, category: Category) -> Option<&GoalSet> {
        let slot = &self.goals[category.goal_id()?];
        slot.get_or_init(|| {
            let chosen: Vec<&SceneInstance> = self.instances.iter().filter(|i| i.category == Some(category)).collect();
            let mut ids = Vec::new();
            let mut points = Vec::new();
            for instance in chosen {
                let v = self.view_points_of(instance);
                if !v.is_empty() {
                    ids.push(instance.instance);
                    points.extend(v);
                }
            }
            GoalSet::from_view_points(&self.grid, category, ids, points)
        })
        .as_ref()
    }

    fn renderer(&self) -> IndoorRenderer {
        IndoorRenderer::from_mesh(self.rgb.clone())
    }

    fn eye_height(&self, p: [f64; 2]) -> f64 {
        self.floor_at(p) + CAMERA_HEIGHT
    }

    fn collider(&self) -> Box<dyn Collider> {
        Box::new(GridCollider::new(self.grid.clone()))
    }
}

/// A triangle's unit normal by its winding (zero for a degenerate one).
fn normal(v: &[[f64; 3]; 3]) -> [f64; 3] {
    let (a, b) = (
        [v[1][0] - v[0][0], v[1][1] - v[0][1], v[1][2] - v[0][2]],
        [v[2][0] - v[0][0], v[2][1] - v[0][1], v[2][2] - v[0][2]],
    );
    let n = [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]];
    let len = (n[0] * n[0] + n[1] * n[1] + n[2] * n[2]).sqrt();
    if len == 0.0 { [0.0; 3] } else { n.map(|x| x / len) }
}

/// The grid and per-cell floor heights of a scene (see the module's rules).
fn free_space(scene: &ImportedScene, options: ImportOptions) -> Result<(NavGrid, Vec<f64>), String> {
    let (mut min, mut max) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
    for t in &scene.triangles {
        for p in &t.v {
            min = [min[0].min(p[0]), min[1].min(p[2])];
            max = [max[0].max(p[0]), max[1].max(p[2])];
        }
    }
    let origin = [min[0] - 0.25, min[1] - 0.25];
    let cols = ((max[0] - origin[0] + 0.25) / GRID_CELL).ceil() as usize;
    let rows = ((max[1] - origin[1] + 0.25) / GRID_CELL).ceil() as usize;
    if cols.saturating_mul(rows) > MAX_CELLS || !(min[0].is_finite() && max[1].is_finite()) {
        return Err(format!(
            "the scene spans {:.1} m × {:.1} m (accepted: up to about 200 m across, in metres: check the stage config's scale)",
            max[0] - min[0],
            max[1] - min[1]
        ));
    }
    // Triangles by 1 m buckets of the floor plane (each listed in every bucket its bounds,
    // grown by the radius, touch).
    const BUCKET: f64 = 1.0;
    let (bc, br) =
        (((cols as f64 * GRID_CELL) / BUCKET).ceil() as usize, ((rows as f64 * GRID_CELL) / BUCKET).ceil() as usize);
    let mut buckets: Vec<Vec<u32>> = vec![Vec::new(); bc * br];
    for (k, t) in scene.triangles.iter().enumerate() {
        let lo = [0, 2].map(|a| t.v.iter().map(|p| p[a]).fold(f64::INFINITY, f64::min) - AGENT_RADIUS);
        let hi = [0, 2].map(|a| t.v.iter().map(|p| p[a]).fold(f64::NEG_INFINITY, f64::max) + AGENT_RADIUS);
        let b = |v: f64, o: f64, n: usize| (((v - o) / BUCKET).floor().max(0.0) as usize).min(n - 1);
        for r in b(lo[1], origin[1], br)..=b(hi[1], origin[1], br) {
            for c in b(lo[0], origin[0], bc)..=b(hi[0], origin[0], bc) {
                buckets[r * bc + c].push(k as u32);
            }
        }
    }
    let cos45 = std::f64::consts::FRAC_1_SQRT_2;
    let normals: Vec<[f64; 3]> = scene.triangles.iter().map(|t| normal(&t.v)).collect();
    let cells: Vec<(bool, f64)> = (0..rows * cols)
        .into_par_iter()
        .map(|i| {
            let (c, r) = (i % cols, i / cols);
            let p = [origin[0] + (c as f64 + 0.5) * GRID_CELL, origin[1] + (r as f64 + 0.5) * GRID_CELL];
            let bucket = &buckets[(((p[1] - origin[1]) / BUCKET) as usize).min(br - 1) * bc
                + (((p[0] - origin[0]) / BUCKET) as usize).min(bc - 1)];
            let floor = bucket
                .iter()
                .filter(|&&k| normals[k as usize][1] >= cos45)
                .filter_map(|&k| height_above(&scene.triangles[k as usize].v, p))
                .fold(f64::INFINITY, f64::min);
            if !floor.is_finite() {
                return (false, f64::NAN);
            }
            let band = (floor + options.max_climb, floor + options.agent_height);
            let blocked = bucket.iter().any(|&k| {
                let poly = clip_band(&scene.triangles[k as usize].v, band);
                poly.len() >= 2 && polygon_distance(&poly, p) <= AGENT_RADIUS
            });
            (!blocked, floor)
        })
        .collect();
    let free = cells.iter().map(|c| c.0).collect();
    let floor = cells.iter().map(|c| c.1).collect();
    Ok((NavGrid::from_free(origin, cols, rows, AGENT_RADIUS, free), floor))
}

/// The height of the triangle's plane at `p` (x, z) when `p` lies inside its floor-plane
/// projection.
fn height_above(v: &[[f64; 3]; 3], p: [f64; 2]) -> Option<f64> {
    let (a, b, c) = (v[0], v[1], v[2]);
    let det = (b[2] - c[2]) * (a[0] - c[0]) + (c[0] - b[0]) * (a[2] - c[2]);
    if det == 0.0 {
        return None;
    }
    let l1 = ((b[2] - c[2]) * (p[0] - c[0]) + (c[0] - b[0]) * (p[1] - c[2])) / det;
    let l2 = ((c[2] - a[2]) * (p[0] - c[0]) + (a[0] - c[0]) * (p[1] - c[2])) / det;
    let l3 = 1.0 - l1 - l2;
    (l1 >= 0.0 && l2 >= 0.0 && l3 >= 0.0).then(|| l1 * a[1] + l2 * b[1] + l3 * c[1])
}

/// The part of a triangle between two heights, as floor-plane points (x, z).
fn clip_band(v: &[[f64; 3]; 3], (lo, hi): (f64, f64)) -> Vec<[f64; 2]> {
    let clip = |poly: Vec<[f64; 3]>, keep: &dyn Fn(f64) -> bool, level: f64| -> Vec<[f64; 3]> {
        let mut out = Vec::with_capacity(poly.len() + 1);
        for i in 0..poly.len() {
            let (a, b) = (poly[i], poly[(i + 1) % poly.len()]);
            if keep(a[1]) {
                out.push(a);
            }
            if keep(a[1]) != keep(b[1]) {
                let t = (level - a[1]) / (b[1] - a[1]);
                out.push([a[0] + (b[0] - a[0]) * t, level, a[2] + (b[2] - a[2]) * t]);
            }
        }
        out
    };
    let poly = clip(v.to_vec(), &|y| y >= lo, lo);
    if poly.is_empty() {
        return Vec::new();
    }
    clip(poly, &|y| y <= hi, hi).into_iter().map(|p| [p[0], p[2]]).collect()
}

/// Distance from `p` to a convex polygon (0 inside; a degenerate one counts by its edges).
fn polygon_distance(poly: &[[f64; 2]], p: [f64; 2]) -> f64 {
    let n = poly.len();
    let mut sign = 0.0f64;
    let mut inside = n >= 3;
    let mut best = f64::INFINITY;
    for i in 0..n {
        let (a, b) = (poly[i], poly[(i + 1) % n]);
        let (ex, ez) = (b[0] - a[0], b[1] - a[1]);
        let cross = ex * (p[1] - a[1]) - ez * (p[0] - a[0]);
        if cross != 0.0 {
            if sign == 0.0 {
                sign = cross.signum();
            } else if cross.signum() != sign {
                inside = false;
            }
        }
        let len2 = ex * ex + ez * ez;
        let t = if len2 == 0.0 { 0.0 } else { (((p[0] - a[0]) * ex + (p[1] - a[1]) * ez) / len2).clamp(0.0, 1.0) };
        let (dx, dz) = (p[0] - a[0] - t * ex, p[1] - a[1] - t * ez);
        best = best.min((dx * dx + dz * dz).sqrt());
    }
    if inside && sign != 0.0 { 0.0 } else { best }
}
