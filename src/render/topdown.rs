//! The top-down map: floors, walls, the box, the agent's trajectory and pose. Integer-free of
//! any platform maths: plain f64 tests per pixel centre.

use super::image::Image;
use crate::sim::AgentPose;
use crate::world::{AGENT_RADIUS, Scene};

const BACKGROUND: [u8; 3] = [40, 40, 40];
const FLOOR: [u8; 3] = [225, 225, 215];
const WALL: [u8; 3] = [20, 20, 20];
const BOX: [u8; 3] = [220, 30, 30];
const TRAIL: [u8; 3] = [40, 110, 230];
const AGENT: [u8; 3] = [20, 150, 60];

/// Draws the map of `scene` at `pixels_per_metre`, with the path through `trajectory` (poses
/// in order) and the last pose as a disc with a heading tick. x runs right, z runs down.
pub fn render_top_down(scene: &Scene, trajectory: &[AgentPose], pixels_per_metre: f64) -> Image {
    let [ext_x, ext_z] = scene.extent();
    let margin = 0.25;
    let width = ((ext_x + 2.0 * margin) * pixels_per_metre).ceil().max(1.0) as usize;
    let height = ((ext_z + 2.0 * margin) * pixels_per_metre).ceil().max(1.0) as usize;
    let mut img = Image::filled(width, height, BACKGROUND);
    let to_world = |px: usize, py: usize| {
        ((px as f64 + 0.5) / pixels_per_metre - margin, (py as f64 + 0.5) / pixels_per_metre - margin)
    };
    let pixel = 1.0 / pixels_per_metre;
    // The pixels whose centre is within `reach` of a segment: each segment tests the pixels of
    // its bounding box widened by the reach and a pixel more (no pixel outside can be that
    // near), with the test every pixel of the map once made against every segment.
    let near = |segments: &mut dyn Iterator<Item = ([f64; 2], [f64; 2])>, reach: f64| -> Vec<bool> {
        let mut mask = vec![false; width * height];
        let span = |lo: f64, hi: f64, n: usize| {
            let first = ((lo - reach + margin) * pixels_per_metre - 0.5).floor() - 1.0;
            let last = ((hi + reach + margin) * pixels_per_metre - 0.5).ceil() + 1.0;
            (first.max(0.0) as usize)..(last.max(-1.0) + 1.0).min(n as f64) as usize
        };
        for (a, b) in segments {
            for py in span(a[1].min(b[1]), a[1].max(b[1]), height) {
                for px in span(a[0].min(b[0]), a[0].max(b[0]), width) {
                    let (x, z) = to_world(px, py);
                    let i = py * width + px;
                    mask[i] = mask[i] || segment_distance(x, z, a, b) <= reach;
                }
            }
        }
        mask
    };
    let trail = near(&mut trajectory.windows(2).map(|p| ([p[0].x, p[0].z], [p[1].x, p[1].z])), 1.5 * pixel);
    let walls = near(&mut scene.walls.iter().map(|w| (w.a, w.b)), 1.5 * pixel);
    let goal = scene.goal;
    let (gc, gs) = (core_math::cos(goal.yaw), core_math::sin(goal.yaw));
    let last = trajectory.last().map(|p| {
        let (c, s) = (core_math::cos(p.dir), core_math::sin(p.dir));
        (p, [p.x + c * AGENT_RADIUS * 1.6, p.z - s * AGENT_RADIUS * 1.6])
    });
    for py in 0..height {
        for px in 0..width {
            let (x, z) = to_world(px, py);
            let i = py * width + px;
            let mut color = None;
            if scene.floors.iter().any(|r| x >= r.min_x && x <= r.max_x && z >= r.min_z && z <= r.max_z) {
                color = Some(FLOOR);
            }
            // The box's square, in its own frame (the inverse of glRotatef about +y).
            let (dx, dz) = (x - goal.x, z - goal.z);
            let (bx, bz) = (dx * gc - dz * gs, dx * gs + dz * gc);
            if bx.abs() <= 0.4 && bz.abs() <= 0.4 {
                color = Some(BOX);
            }
            if trail[i] {
                color = Some(TRAIL);
            }
            if let Some((p, tip)) = last {
                let r2 = (x - p.x) * (x - p.x) + (z - p.z) * (z - p.z);
                if r2 <= AGENT_RADIUS * AGENT_RADIUS || segment_distance(x, z, [p.x, p.z], tip) <= 2.0 * pixel {
                    color = Some(AGENT);
                }
            }
            if walls[i] {
                color = Some(WALL);
            }
            if let Some(c) = color {
                img.rgb[i * 3..i * 3 + 3].copy_from_slice(&c);
            }
        }
    }
    img
}

fn segment_distance(x: f64, z: f64, a: [f64; 2], b: [f64; 2]) -> f64 {
    let (abx, abz) = (b[0] - a[0], b[1] - a[1]);
    let len2 = abx * abx + abz * abz;
    let t = if len2 > 0.0 { (((x - a[0]) * abx + (z - a[1]) * abz) / len2).clamp(0.0, 1.0) } else { 0.0 };
    let (dx, dz) = (a[0] + t * abx - x, a[1] + t * abz - z);
    (dx * dx + dz * dz).sqrt()
}
