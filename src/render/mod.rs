//! Deterministic CPU rendering: the agent's egocentric RGB view of a scene (textured
//! triangles, per-vertex lighting, depth buffer, supersampling) and a top-down map.

mod image;
mod mesh;
mod raster;
mod texture;
mod topdown;

use std::sync::{Arc, OnceLock};

pub use image::Image;
pub use mesh::{Lighting, Material, Triangle, Vertex, maze_triangles};
pub use raster::Camera;
pub use texture::{MazeTextures, TEXELS_PER_METRE, Texture};
pub use topdown::render_top_down;

use thiserror::Error;

use crate::seed::SeedTree;
use crate::sim::AgentPose;
use crate::world::Scene;

/// Errors of the render stage.
#[derive(Debug, Error, PartialEq, Eq)]
pub enum RenderError {
    /// An image size that does not parse or is out of range.
    #[error("bad image size '{0}' (accepted: WIDTHxHEIGHT, each 1 to 4096, e.g. 80x60 or 224x224)")]
    BadSize(String),
    /// A file could not be written.
    #[error("cannot write '{path}': {message}")]
    Io {
        /// The file.
        path: String,
        /// What went wrong.
        message: String,
    },
}

/// Parses `WIDTHxHEIGHT`.
pub fn parse_size(text: &str) -> Result<(usize, usize), RenderError> {
    let bad = || RenderError::BadSize(text.to_string());
    let (w, h) = text.split_once(['x', 'X']).ok_or_else(bad)?;
    let (w, h): (usize, usize) = (w.parse().map_err(|_| bad())?, h.parse().map_err(|_| bad())?);
    if !(1..=4096).contains(&w) || !(1..=4096).contains(&h) {
        return Err(bad());
    }
    Ok((w, h))
}

/// Camera and image settings; the defaults are the reference's (`obs_width=80`,
/// `obs_height=60`, `cam_fov_y=60`, `cam_height=1.5`, pitch 0, near 0.04, far 100).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RenderSettings {
    /// Image width, pixels.
    pub width: usize,
    /// Image height, pixels.
    pub height: usize,
    /// Samples per pixel along each axis (2 → 4 samples per pixel).
    pub supersample: usize,
    /// Vertical field of view, degrees.
    pub fov_y_deg: f64,
    /// Eye height above the floor, metres.
    pub eye_height: f64,
    /// Camera pitch, degrees (positive looks up).
    pub pitch_deg: f64,
    /// Near clipping distance.
    pub near: f64,
    /// Far clipping distance.
    pub far: f64,
}

impl Default for RenderSettings {
    fn default() -> Self {
        RenderSettings {
            width: 80,
            height: 60,
            supersample: 2,
            fov_y_deg: 60.0,
            eye_height: 1.5,
            pitch_deg: 0.0,
            near: 0.04,
            far: 100.0,
        }
    }
}

impl RenderSettings {
    /// The default settings at another image size.
    pub fn sized(width: usize, height: usize) -> Self {
        RenderSettings { width, height, ..RenderSettings::default() }
    }

    /// The agent's camera at `pose`: eye at `eye_height`, looking along the heading, pitched.
    pub fn camera(&self, pose: &AgentPose) -> Camera {
        let (c, s) = (core_math::cos(pose.dir), core_math::sin(pose.dir));
        let pitch = self.pitch_deg.to_radians();
        let (cp, sp) = (core_math::cos(pitch), core_math::sin(pitch));
        Camera {
            eye: [pose.x, self.eye_height, pose.z],
            forward: [cp * c, sp, -cp * s],
            right: [s, 0.0, c],
            up: [-sp * c, cp, sp * s],
            fov_y_deg: self.fov_y_deg,
            near: self.near,
            far: self.far,
        }
    }
}

/// The sky colour behind everything, `(0.25, 0.82, 1.0)` in 8 bits.
pub const SKY: [u8; 3] = [64, 209, 255];

/// The textures every maze uses: generated once per process from the fixed texture seed.
pub fn default_textures() -> Arc<MazeTextures> {
    static TEXTURES: OnceLock<Arc<MazeTextures>> = OnceLock::new();
    TEXTURES.get_or_init(|| Arc::new(MazeTextures::generate(&SeedTree::new(0).child("textures")))).clone()
}

/// Renders the egocentric views of one scene.
pub struct Renderer {
    triangles: Vec<Triangle>,
    textures: Arc<MazeTextures>,
    settings: RenderSettings,
}

impl Renderer {
    /// A renderer for `scene` with the reference's lighting.
    pub fn new(scene: &Scene, textures: Arc<MazeTextures>, settings: RenderSettings) -> Self {
        Renderer { triangles: maze_triangles(scene, &Lighting::default()), textures, settings }
    }

    /// The settings.
    pub fn settings(&self) -> &RenderSettings {
        &self.settings
    }

    /// The view from the agent's camera at `pose`.
    pub fn render(&self, pose: &AgentPose) -> Image {
        let s = &self.settings;
        raster::render(&self.triangles, &self.textures, &s.camera(pose), (s.width, s.height, s.supersample.max(1)), SKY)
    }
}
