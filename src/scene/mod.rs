//! Scenes users bring: glTF/GLB files (plain, or HM3D's `.basis.glb` with Basis Universal
//! textures), Habitat's stage config for their axes and scale, and HM3D's `.semantic.txt`
//! categories, read into world-space triangles with colours and instance ids; and Habitat's
//! ObjectNav episode datasets.

mod episodes;
mod glb;
mod semantic;
mod stage;

pub use episodes::{HabitatEpisode, parse_objectnav_episodes};
pub use glb::{SceneTriangle, decode_basis, load_glb};
pub use semantic::{SemanticObject, parse_semantic_txt};
pub use stage::{StageAxes, parse_stage_config};

use thiserror::Error;

/// An imported scene: triangles in vsn's frame (y up, metres) and its instances.
#[derive(Clone, Debug, PartialEq)]
pub struct ImportedScene {
    /// Every triangle of every mesh node, transformed.
    pub triangles: Vec<SceneTriangle>,
    /// Mesh node names, by node index (`None` for unnamed nodes).
    pub node_names: Vec<Option<String>>,
    /// Textures decoded, by kind: (Basis, PNG, other images that were not decoded).
    pub textures: [usize; 3],
}

/// Errors of scene import: files a user can get wrong.
#[derive(Debug, Error, PartialEq, Eq)]
pub enum SceneError {
    /// A file that cannot be read.
    #[error("cannot read '{path}': {message}")]
    Read {
        /// The file.
        path: String,
        /// What went wrong.
        message: String,
    },
    /// A file that is not what it should be.
    #[error("{path}: {message}")]
    Malformed {
        /// The file.
        path: String,
        /// What is wrong, and what is accepted.
        message: String,
    },
}

impl SceneError {
    pub(crate) fn malformed(path: &str, message: impl Into<String>) -> Self {
        SceneError::Malformed { path: path.to_string(), message: message.into() }
    }
}
