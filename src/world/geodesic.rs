//! Shortest-path (geodesic) distances to the goal for a disc of the agent's radius, around
//! the zero-thickness walls: the distance the paper's text means and Habitat's metrics use.
//!
//! The free space for the agent's centre is the floor minus every wall grown by the radius.
//! Shortest paths in it are straight lines that bend only around the grown walls' convex
//! corners (circles of the radius around wall endpoints). Each such circle is replaced by the
//! vertices of a circumscribed 16-gon; a visibility graph over those vertices and the goal,
//! solved once per scene by Dijkstra, answers queries by the best visible vertex. The polygon
//! makes every path slightly longer than the true one, by at most
//! `r·(1/cos(π/16) − 1) ≈ 0.8 cm` per corner it bends around, and never shorter.

use super::scene::{Scene, WallSegment};

/// Vertices of the polygon that stands in for each corner's circle.
const CORNER_VERTICES: usize = 16;
/// Slack on clearance tests, so paths that touch a wall at exactly the radius count as free.
const CLEARANCE_EPS: f64 = 1e-9;

/// Geodesic distances to one scene's goal.
#[derive(Clone, Debug)]
pub struct GeodesicField {
    walls: Vec<WallSegment>,
    radius: f64,
    nodes: Vec<[f64; 2]>,
    to_goal: Vec<f64>,
}

impl GeodesicField {
    /// Builds the field for `scene` and a body of `radius` metres.
    pub fn new(scene: &Scene, radius: f64) -> Self {
        let walls = scene.walls.clone();
        let goal = [scene.goal.x, scene.goal.z];
        let [ext_x, ext_z] = scene.extent();
        let ring = radius / (std::f64::consts::PI / CORNER_VERTICES as f64).cos() + 1e-6;
        let mut nodes = vec![goal];
        for corner in convex_corners(&walls) {
            for k in 0..CORNER_VERTICES {
                let angle = (k as f64 + 0.5) * std::f64::consts::TAU / CORNER_VERTICES as f64;
                let p = [corner[0] + ring * core_math::cos(angle), corner[1] + ring * core_math::sin(angle)];
                let inside = p[0] > 0.0 && p[1] > 0.0 && p[0] < ext_x && p[1] < ext_z;
                if inside && clearance(&walls, p) >= radius - CLEARANCE_EPS {
                    nodes.push(p);
                }
            }
        }
        let mut field = GeodesicField { walls, radius, to_goal: vec![f64::INFINITY; nodes.len()], nodes };
        field.solve();
        field
    }

    /// Dijkstra from the goal (node 0) over the visibility graph, O(V²).
    fn solve(&mut self) {
        let n = self.nodes.len();
        let mut done = vec![false; n];
        self.to_goal[0] = 0.0;
        for _ in 0..n {
            let Some(u) = (0..n)
                .filter(|&i| !done[i] && self.to_goal[i].is_finite())
                .min_by(|&a, &b| self.to_goal[a].total_cmp(&self.to_goal[b]).then(a.cmp(&b)))
            else {
                break;
            };
            done[u] = true;
            let (pu, du) = (self.nodes[u], self.to_goal[u]);
            let relaxed: Vec<(usize, f64)> = (0..n)
                .filter(|&v| !done[v])
                .filter_map(|v| {
                    let d = du + dist(pu, self.nodes[v]);
                    (d < self.to_goal[v] && self.visible(pu, self.nodes[v])).then_some((v, d))
                })
                .collect();
            for (v, d) in relaxed {
                self.to_goal[v] = d;
            }
        }
    }

    /// Whether a disc of the radius can slide straight from `p` to `q`.
    fn visible(&self, p: [f64; 2], q: [f64; 2]) -> bool {
        let r = self.radius - CLEARANCE_EPS;
        // Walls outside the segment's bounding box grown by the radius cannot touch it.
        let (lo_x, hi_x) = (p[0].min(q[0]) - r, p[0].max(q[0]) + r);
        let (lo_z, hi_z) = (p[1].min(q[1]) - r, p[1].max(q[1]) + r);
        self.walls.iter().all(|w| {
            w.a[0].max(w.b[0]) < lo_x
                || w.a[0].min(w.b[0]) > hi_x
                || w.a[1].max(w.b[1]) < lo_z
                || w.a[1].min(w.b[1]) > hi_z
                || segment_distance(p, q, w.a, w.b) >= r
        })
    }

    /// The geodesic distance from `p` to the goal's centre; infinite if no path exists.
    pub fn distance(&self, p: [f64; 2]) -> f64 {
        let mut order: Vec<(f64, usize)> = (0..self.nodes.len())
            .filter(|&i| self.to_goal[i].is_finite())
            .map(|i| (dist(p, self.nodes[i]) + self.to_goal[i], i))
            .collect();
        order.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
        order.into_iter().find(|&(_, i)| self.visible(p, self.nodes[i])).map_or(f64::INFINITY, |(d, _)| d)
    }
}

fn dist(p: [f64; 2], q: [f64; 2]) -> f64 {
    let (dx, dz) = (q[0] - p[0], q[1] - p[1]);
    (dx * dx + dz * dz).sqrt()
}

fn point_segment_distance(p: [f64; 2], a: [f64; 2], b: [f64; 2]) -> f64 {
    let ab = [b[0] - a[0], b[1] - a[1]];
    let ap = [p[0] - a[0], p[1] - a[1]];
    let len2 = ab[0] * ab[0] + ab[1] * ab[1];
    let t = if len2 > 0.0 { ((ap[0] * ab[0] + ap[1] * ab[1]) / len2).clamp(0.0, 1.0) } else { 0.0 };
    dist(p, [a[0] + t * ab[0], a[1] + t * ab[1]])
}

fn cross(o: [f64; 2], a: [f64; 2], b: [f64; 2]) -> f64 {
    (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])
}

fn segment_distance(p: [f64; 2], q: [f64; 2], a: [f64; 2], b: [f64; 2]) -> f64 {
    let (d1, d2) = (cross(p, q, a), cross(p, q, b));
    let (d3, d4) = (cross(a, b, p), cross(a, b, q));
    if d1 * d2 < 0.0 && d3 * d4 < 0.0 {
        return 0.0;
    }
    point_segment_distance(p, a, b)
        .min(point_segment_distance(q, a, b))
        .min(point_segment_distance(a, p, q))
        .min(point_segment_distance(b, p, q))
}

fn clearance(walls: &[WallSegment], p: [f64; 2]) -> f64 {
    walls.iter().map(|w| point_segment_distance(p, w.a, w.b)).fold(f64::INFINITY, f64::min)
}

/// Wall endpoints around which free space spans more than 180°, in a fixed order.
fn convex_corners(walls: &[WallSegment]) -> Vec<[f64; 2]> {
    let mut points: Vec<[f64; 2]> = walls.iter().flat_map(|w| [w.a, w.b]).collect();
    points.sort_by(|p, q| p[0].total_cmp(&q[0]).then(p[1].total_cmp(&q[1])));
    points.dedup();
    points
        .into_iter()
        .filter(|&p| {
            let mut angles: Vec<f64> = walls
                .iter()
                .filter_map(|w| {
                    let other = if w.a == p {
                        w.b
                    } else if w.b == p {
                        w.a
                    } else {
                        return None;
                    };
                    Some(core_math::atan2(other[1] - p[1], other[0] - p[0]))
                })
                .collect();
            angles.sort_by(f64::total_cmp);
            let widest = angles
                .windows(2)
                .map(|w| w[1] - w[0])
                .chain(angles.first().zip(angles.last()).map(|(f, l)| f + std::f64::consts::TAU - l))
                .fold(0.0, f64::max);
            widest > std::f64::consts::PI + 1e-9
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::world::{AGENT_RADIUS, Cell, MazeLayout, TestSet, TestSetName};

    /// A connection as ((row, col), (row, col)).
    type Link = ((usize, usize), (usize, usize));

    fn layout(rows: usize, cols: usize, links: &[Link]) -> MazeLayout {
        let connections =
            links.iter().map(|&((r0, c0), (r1, c1))| (Cell { row: r0, col: c0 }, Cell { row: r1, col: c1 })).collect();
        MazeLayout { rows, cols, connections }
    }

    #[test]
    fn straight_corridor_is_the_straight_line() {
        let scene = Scene::new(&layout(2, 1, &[((0, 0), (1, 0))]), 0.0);
        let field = GeodesicField::new(&scene, AGENT_RADIUS);
        assert!((field.distance(scene.start) - 3.25).abs() < 1e-12);
    }

    #[test]
    fn bend_matches_the_exact_tangent_and_arc_path() {
        // (0,0) → (0,1) → (1,1): the path wraps the corner at (3.25, 3.0).
        let scene = Scene::new(&layout(2, 2, &[((0, 0), (0, 1)), ((0, 1), (1, 1))]), 0.0);
        let field = GeodesicField::new(&scene, AGENT_RADIUS);
        let (c, r) = ([3.25, 3.0], AGENT_RADIUS);
        let (p, g) = (scene.start, [scene.goal.x, scene.goal.z]);
        let (dp, dg) = (dist(p, c), dist(g, c));
        let ap = (p[1] - c[1]).atan2(p[0] - c[0]).rem_euclid(std::f64::consts::TAU);
        let ag = (g[1] - c[1]).atan2(g[0] - c[0]).rem_euclid(std::f64::consts::TAU) + std::f64::consts::TAU;
        let arc = (ag - ap) - (r / dp).acos() - (r / dg).acos();
        assert!(arc > 0.0);
        let exact = (dp * dp - r * r).sqrt() + (dg * dg - r * r).sqrt() + r * arc;
        let got = field.distance(p);
        assert!(got >= exact - 1e-9 && got - exact < 0.01, "{got} vs exact {exact}");
    }

    #[test]
    fn test_mazes_lie_between_the_straight_line_and_the_room_centreline() {
        for name in ["paper-s3", "paper-s5"] {
            let set = TestSet::generate(TestSetName::parse(name).unwrap());
            for m in set.mazes.iter().take(20) {
                let scene = Scene::new(&m.layout, m.box_yaw);
                let d = GeodesicField::new(&scene, AGENT_RADIUS).distance(scene.start);
                let straight = dist(scene.start, [scene.goal.x, scene.goal.z]);
                let centreline = 3.25 * (m.layout.solution_rooms() - 1) as f64;
                assert!(d >= straight - 1e-9 && d <= centreline + 1e-9, "{name}: {straight} <= {d} <= {centreline}");
            }
        }
    }
}
