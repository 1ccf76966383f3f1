//! Habitat's ObjectNav episode datasets (`ObjectNav-v1`, `objectnav.md` §1.7): a `.json.gz` (or
//! plain `.json`) with an `episodes` list; vsn reads each episode's scene, goal category, start
//! position and rotation, and the geodesic distance Habitat stored.

use std::io::Read;

use super::SceneError;

/// One Habitat episode, as far as vsn uses it.
#[derive(Clone, Debug, PartialEq)]
pub struct HabitatEpisode {
    /// `episode_id`.
    pub episode_id: String,
    /// `scene_id` (the scene file's path in Habitat's data folder).
    pub scene_id: String,
    /// `object_category`.
    pub object_category: String,
    /// `start_position` (x, y, z; Habitat's world frame: y up).
    pub start_position: [f64; 3],
    /// `start_rotation`, a quaternion (x, y, z, w).
    pub start_rotation: [f64; 4],
    /// `info.geodesic_distance`, when stored.
    pub geodesic_distance: Option<f64>,
}

impl HabitatEpisode {
    /// The start yaw in vsn's convention (yaw 0 faces +x): Habitat's agent faces −z, turned by
    /// θ = 2·atan2(q_y, q_w) about +y, which is vsn's θ + π/2.
    pub fn yaw(&self) -> f64 {
        let [_, y, _, w] = self.start_rotation;
        2.0 * core_math::atan2(y, w) + std::f64::consts::FRAC_PI_2
    }
}

#[derive(serde::Deserialize)]
struct RawEpisode {
    #[serde(default)]
    episode_id: serde_json::Value,
    #[serde(default)]
    scene_id: String,
    object_category: String,
    start_position: [f64; 3],
    start_rotation: [f64; 4],
    #[serde(default)]
    info: Option<RawInfo>,
}

#[derive(serde::Deserialize)]
struct RawInfo {
    #[serde(default)]
    geodesic_distance: Option<f64>,
}

#[derive(serde::Deserialize)]
struct RawDataset {
    episodes: Vec<RawEpisode>,
}

/// Reads an episode dataset (gzip-compressed when it starts with gzip's magic bytes).
pub fn parse_objectnav_episodes(bytes: &[u8], path: &str) -> Result<Vec<HabitatEpisode>, SceneError> {
    let text = if bytes.starts_with(&[0x1f, 0x8b]) {
        let mut out = String::new();
        flate2::read::GzDecoder::new(bytes)
            .read_to_string(&mut out)
            .map_err(|e| SceneError::malformed(path, format!("not a readable gzip file of JSON text ({e})")))?;
        out
    } else {
        String::from_utf8(bytes.to_vec())
            .map_err(|_| SceneError::malformed(path, "not UTF-8 JSON text (accepted: .json or .json.gz)"))?
    };
    let raw: RawDataset = serde_json::from_str(&text).map_err(|e| {
        SceneError::malformed(
            path,
            format!("not an ObjectNav episode dataset ({e}); accepted: Habitat's ObjectNav-v1 JSON"),
        )
    })?;
    raw.episodes
        .into_iter()
        .enumerate()
        .map(|(i, e)| {
            let finite = e.start_position.iter().chain(&e.start_rotation).all(|v| v.is_finite());
            if !finite {
                return Err(SceneError::malformed(
                    path,
                    format!("episode {i}: a start position or rotation is not finite"),
                ));
            }
            Ok(HabitatEpisode {
                episode_id: match e.episode_id {
                    serde_json::Value::String(s) => s,
                    serde_json::Value::Null => i.to_string(),
                    other => other.to_string(),
                },
                scene_id: e.scene_id,
                object_category: e.object_category,
                start_position: e.start_position,
                start_rotation: e.start_rotation,
                geodesic_distance: e.info.and_then(|i| i.geodesic_distance),
            })
        })
        .collect()
}
