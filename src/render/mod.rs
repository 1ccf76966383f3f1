//! Deterministic CPU rendering: the agent's egocentric RGB view of a scene (textured walls,
//! floors and ceilings, the lit box, per-vertex lighting, exact anti-aliasing) and a top-down map.

#[cfg(target_arch = "x86_64")]
mod avx2;
mod columns;
mod image;
mod indoor;
mod raster;
mod rooms;
mod texture;
mod topdown;
mod view;

use std::sync::{Arc, OnceLock};

pub use image::{EpisodePngs, Image, ImageCompression, distinct_pngs};
pub use indoor::{
    HOUSE_HFOV_DEG, IndoorRenderer, house_mesh, instance_colour, map_colour, render_grid_top_down,
    render_house_top_down, shade,
};
pub use raster::{Camera, Frame, Mesh, Triangle, rasterize};
pub use texture::{ColumnSampler, Layout, MINIWORLD_TEXTURES, MazeTextures, TEXELS_PER_METRE, Texture};
pub use topdown::render_top_down;
pub use view::{BOX_RED, Lighting};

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
    /// A file could not be read or is not what it should be.
    #[error("cannot read '{path}': {message}")]
    Read {
        /// The file.
        path: String,
        /// What went wrong.
        message: String,
    },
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
/// `obs_height=60`, `cam_fov_y=60`, `cam_height=1.5`, near 0.04, far 100). The camera is always
/// level: the reference's pitch is 0 (its domain randomisation, which `vsn` only replays as
/// draws, is the one thing that tilts it).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RenderSettings {
    /// Image width, pixels.
    pub width: usize,
    /// Image height, pixels.
    pub height: usize,
    /// Anti-aliasing: rays per pixel across (each traced exactly; coverage down a column is exact).
    pub supersample: usize,
    /// Vertical field of view, degrees.
    pub fov_y_deg: f64,
    /// Eye height above the floor, metres.
    pub eye_height: f64,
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
            supersample: 4,
            fov_y_deg: 60.0,
            eye_height: 1.5,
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
}

/// The sky colour behind everything, `(0.25, 0.82, 1.0)` in 8 bits.
pub const SKY: [u8; 3] = [64, 209, 255];

/// The textures every maze uses: generated once per process from the fixed texture seed.
pub fn default_textures() -> Arc<MazeTextures> {
    static TEXTURES: OnceLock<Arc<MazeTextures>> = OnceLock::new();
    TEXTURES.get_or_init(|| Arc::new(MazeTextures::generate(&SeedTree::new(0).child("textures")))).clone()
}

/// The SIMD paths this process's renderers take: `"avx512+avx2"` on x86-64 CPUs with AVX-512
/// F, DQ and VL (the house rasteriser on AVX-512, the maze renderer on AVX2; unless
/// [`force_no_avx512`] is on), `"avx2"` on CPUs with AVX2 (unless [`force_portable`] is on),
/// otherwise `"four-lane"` (SSE2 on x86-64, NEON on ARM). Every path gives the same pixels.
pub fn simd_paths() -> &'static str {
    #[cfg(target_arch = "x86_64")]
    {
        if avx2::avx512_available() {
            return "avx512+avx2";
        }
        if avx2::available() {
            return "avx2";
        }
    }
    "four-lane"
}

/// Makes this process's renderers leave AVX-512 alone (the AVX2 paths instead), or lets them
/// take it again: the pixels are the same either way, for measuring the AVX-512 paths and
/// checking that they agree.
pub fn force_no_avx512(on: bool) {
    #[cfg(target_arch = "x86_64")]
    avx2::force_no_avx512(on);
    #[cfg(not(target_arch = "x86_64"))]
    let _ = on;
}

/// Makes this process's house renderers draw every triangle (or, off again, only those of the
/// rooms the eye can see): the pixels are the same either way, for measuring the room test and
/// checking that it leaves every frame as it is.
pub fn force_no_room_culling(on: bool) {
    rooms::force_off(on);
}

/// Makes this process's renderers take the four-lane paths even where AVX2 is available (or
/// lets them take AVX2 again): the pixels are the same either way, so this only changes speed,
/// for measuring the AVX2 paths (`vsn bench`) and checking that they agree.
pub fn force_portable(on: bool) {
    #[cfg(target_arch = "x86_64")]
    avx2::force_portable(on);
    #[cfg(not(target_arch = "x86_64"))]
    let _ = on;
}

/// Renders the egocentric views of one scene.
pub struct Renderer {
    view: view::SceneView,
    tables: columns::Tables,
    textures: Arc<MazeTextures>,
    settings: RenderSettings,
}

impl Renderer {
    /// A renderer for `scene` with the reference's lighting.
    pub fn new(scene: &Scene, textures: Arc<MazeTextures>, settings: RenderSettings) -> Self {
        Renderer {
            view: view::SceneView::new(scene, &Lighting::default()),
            tables: columns::Tables::new(&settings),
            textures,
            settings,
        }
    }

    /// The settings.
    pub fn settings(&self) -> &RenderSettings {
        &self.settings
    }

    /// The view from the agent's camera at `pose`.
    pub fn render(&self, pose: &AgentPose) -> Image {
        columns::render(&self.view, &self.textures, &self.settings, &self.tables, pose)
    }
}
