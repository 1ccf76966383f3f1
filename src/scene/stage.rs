//! Habitat's stage config (`*.stage_config.json`): which way is up and front in the asset, and
//! its scale. vsn's frame is Habitat's: y up, front −z, right +x.

use super::SceneError;

/// The asset's axes and scale.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StageAxes {
    /// The asset's up direction (Habitat's default: +y).
    pub up: [f64; 3],
    /// The asset's front direction (Habitat's default: −z).
    pub front: [f64; 3],
    /// Scale per asset axis, applied before the axes are turned.
    pub scale: [f64; 3],
}

impl Default for StageAxes {
    fn default() -> Self {
        StageAxes { up: [0.0, 1.0, 0.0], front: [0.0, 0.0, -1.0], scale: [1.0; 3] }
    }
}

fn dot(a: [f64; 3], b: [f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

impl StageAxes {
    /// An asset-space point in vsn's frame: scaled, then x along `front × up`, y along `up`,
    /// z against `front`.
    pub fn to_world(&self, p: [f64; 3]) -> [f64; 3] {
        let s = [p[0] * self.scale[0], p[1] * self.scale[1], p[2] * self.scale[2]];
        let (u, f) = (self.up, self.front);
        let right = [f[1] * u[2] - f[2] * u[1], f[2] * u[0] - f[0] * u[2], f[0] * u[1] - f[1] * u[0]];
        [dot(s, right), dot(s, u), -dot(s, f)]
    }
}

/// Reads `up`, `front` and `scale` (each optional) of a stage config; `up` and `front` must be
/// orthogonal unit axes, `scale` positive.
pub fn parse_stage_config(text: &str, path: &str) -> Result<StageAxes, SceneError> {
    let doc: serde_json::Value =
        serde_json::from_str(text).map_err(|e| SceneError::malformed(path, format!("not JSON ({e})")))?;
    let vector = |key: &str, default: [f64; 3]| -> Result<[f64; 3], SceneError> {
        match doc.get(key) {
            None => Ok(default),
            Some(v) => {
                let a = v.as_array().filter(|a| a.len() == 3);
                let nums: Option<Vec<f64>> =
                    a.map(|a| a.iter().filter_map(|x| x.as_f64().filter(|f| f.is_finite())).collect());
                match nums {
                    Some(n) if n.len() == 3 => Ok([n[0], n[1], n[2]]),
                    _ => Err(SceneError::malformed(path, format!("'{key}' must be three finite numbers, got {v}"))),
                }
            }
        }
    };
    let d = StageAxes::default();
    let axes =
        StageAxes { up: vector("up", d.up)?, front: vector("front", d.front)?, scale: vector("scale", d.scale)? };
    let unit = |v: [f64; 3]| (dot(v, v) - 1.0).abs() < 1e-6;
    if !unit(axes.up) || !unit(axes.front) || dot(axes.up, axes.front).abs() > 1e-6 {
        return Err(SceneError::malformed(
            path,
            "'up' and 'front' must be orthogonal unit vectors, e.g. [0,0,1] and [0,1,0]",
        ));
    }
    if axes.scale.iter().any(|&s| s <= 0.0) {
        return Err(SceneError::malformed(path, "'scale' must be positive"));
    }
    Ok(axes)
}
