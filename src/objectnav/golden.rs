//! Goldens of house runs (`vsn golden HOUSE_RUN`: the run's configuration, the test set's
//! fingerprint, the content hash and every episode's hash and measures) and the diff of a house
//! run with another house run or a golden (`vsn replay RUN --diff OTHER`), episode by episode,
//! step by step when both sides are runs.

use std::collections::BTreeMap;
use std::path::Path;

use super::run::{HouseRunConfig, RunEpisode, house_episode_rows, read_house_manifest};
use super::tables::HouseStepRow;
use crate::record::RecordError;
use crate::replay::{DiffReport, Divergence, EpisodeVerdict};

/// Schema of house golden files.
pub const HOUSE_GOLDEN_SCHEMA: &str = "vsn.house-golden/1";

/// A house run's golden summary.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct HouseGolden {
    /// [`HOUSE_GOLDEN_SCHEMA`].
    pub schema: String,
    /// What the run records.
    pub run: HouseRunConfig,
    /// The test set's fingerprint.
    pub fingerprint: String,
    /// The run's content hash (none for an incomplete run).
    pub content_hash: Option<String>,
    /// Every committed episode's hash and measures.
    pub episodes: Vec<RunEpisode>,
}

/// The golden summary of the house run in `dir`.
pub fn house_golden_of(dir: &Path) -> Result<HouseGolden, RecordError> {
    let m = read_house_manifest(dir)?;
    Ok(HouseGolden {
        schema: HOUSE_GOLDEN_SCHEMA.to_string(),
        run: m.run,
        fingerprint: m.fingerprint,
        content_hash: m.content_hash,
        episodes: m.episodes,
    })
}

/// Whether `path` is a house golden file (a JSON file of [`HOUSE_GOLDEN_SCHEMA`]).
pub fn is_house_golden(path: &Path) -> bool {
    std::fs::read(path)
        .ok()
        .and_then(|b| serde_json::from_slice::<serde_json::Value>(&b).ok())
        .is_some_and(|v| v["schema"] == HOUSE_GOLDEN_SCHEMA)
}

/// Loads a house golden file.
pub fn load_house_golden(path: &Path) -> Result<HouseGolden, RecordError> {
    let text = std::fs::read_to_string(path).map_err(|e| RecordError::io(path, e))?;
    let golden: HouseGolden = serde_json::from_str(&text)
        .map_err(|e| RecordError::corrupt(path, format!("not a vsn house golden file ({e})")))?;
    if golden.schema != HOUSE_GOLDEN_SCHEMA {
        return Err(RecordError::Version {
            path: path.display().to_string(),
            found: golden.schema,
            expected: HOUSE_GOLDEN_SCHEMA.to_string(),
        });
    }
    Ok(golden)
}

/// A side of a diff: a run folder's golden and its folder, or a golden file's.
fn open(path: &Path) -> Result<(HouseGolden, Option<&Path>), RecordError> {
    if path.is_dir() { Ok((house_golden_of(path)?, Some(path))) } else { Ok((load_house_golden(path)?, None)) }
}

/// The first step at which two episodes' rows differ, naming the field.
fn first_step_divergence(episode: usize, a: &[HouseStepRow], b: &[HouseStepRow]) -> Option<Divergence> {
    let at = |step: usize, field: &str, expected: String, got: String| Divergence {
        episode: episode as i64,
        step: Some(step as i64),
        field: field.to_string(),
        expected,
        got,
    };
    for (n, (x, y)) in a.iter().zip(b).enumerate() {
        if x == y {
            continue; // the fields are only formatted where rows differ
        }
        let (s, t) = (&x.step, &y.step);
        let fields: [(&str, String, String); 8] = [
            ("action", format!("{:?}", s.action), format!("{:?}", t.action)),
            ("position", format!("{:?}", s.position), format!("{:?}", t.position)),
            ("yaw", s.yaw.to_string(), t.yaw.to_string()),
            ("pitch", s.pitch.to_string(), t.pitch.to_string()),
            ("reward", s.reward.to_string(), t.reward.to_string()),
            ("dtg", s.dtg.to_string(), t.dtg.to_string()),
            (
                "done/success/collided",
                format!("{}/{}/{}", s.done, s.success, s.collided),
                format!("{}/{}/{}", t.done, t.success, t.collided),
            ),
            (
                "observation_hash",
                format!("{:?}", s.observation_hash.map(|h| crate::hash::hex(&h))),
                format!("{:?}", t.observation_hash.map(|h| crate::hash::hex(&h))),
            ),
        ];
        if let Some((field, e, g)) = fields.into_iter().find(|(_, e, g)| e != g) {
            return Some(at(n, field, e, g));
        }
        if x.image_png != y.image_png {
            return Some(at(n, "image_png", "an image".into(), "another image".into()));
        }
    }
    (a.len() != b.len()).then(|| at(a.len().min(b.len()), "steps", a.len().to_string(), b.len().to_string()))
}

/// Compares a house run with another house run or a house golden file, episode by episode
/// (and step by step when both are runs).
pub fn diff_house(left: &Path, right: &Path) -> Result<DiffReport, RecordError> {
    let ((ga, da), (gb, db)) = (open(left)?, open(right)?);
    let mut config_differences = Vec::new();
    let (ca, cb) =
        (serde_json::to_value(&ga.run).unwrap_or_default(), serde_json::to_value(&gb.run).unwrap_or_default());
    for key in ["testset", "agent", "policy", "seed", "config", "episode_count", "shard", "images"] {
        if ca.get(key) != cb.get(key) {
            let show = |v: &serde_json::Value, k| v.get(k).cloned().unwrap_or_default();
            config_differences.push(format!("{key}: {} vs {}", show(&ca, key), show(&cb, key)));
        }
    }
    if ga.fingerprint != gb.fingerprint {
        config_differences.push(format!("fingerprint: {} vs {}", ga.fingerprint, gb.fingerprint));
    }
    let by_index = |g: &HouseGolden| g.episodes.iter().map(|e| (e.episode, e.clone())).collect::<BTreeMap<_, _>>();
    let (ea, eb) = (by_index(&ga), by_index(&gb));
    let indices: std::collections::BTreeSet<usize> = ea.keys().chain(eb.keys()).copied().collect();
    let (ma, mb) = match (da, db) {
        (Some(a), Some(b)) => (Some(read_house_manifest(a)?), Some(read_house_manifest(b)?)),
        _ => (None, None),
    };
    let mut episodes = Vec::with_capacity(indices.len());
    for k in indices {
        let verdict = |v: &str, divergence: Option<Divergence>, deltas: Option<[f64; 5]>| EpisodeVerdict {
            episode: k as i64,
            verdict: v.into(),
            divergence,
            deltas,
        };
        episodes.push(match (ea.get(&k), eb.get(&k)) {
            (Some(a), Some(b)) => {
                let steps = match (da, db, &ma, &mb) {
                    (Some(x), Some(y), Some(mx), Some(my)) => {
                        first_step_divergence(k, &house_episode_rows(x, mx, a)?, &house_episode_rows(y, my, b)?)
                    }
                    _ => None,
                };
                if a == b && steps.is_none() {
                    verdict("same", None, None)
                } else {
                    let (ra, rb) = (&a.result, &b.result);
                    let deltas = [
                        rb.reward - ra.reward,
                        rb.steps as f64 - ra.steps as f64,
                        f64::from(u8::from(rb.success)) - f64::from(u8::from(ra.success)),
                        rb.spl - ra.spl,
                        rb.dtg - ra.dtg,
                    ];
                    let divergence = steps.unwrap_or(Divergence {
                        episode: k as i64,
                        step: None,
                        field: "episode_hash".into(),
                        expected: a.episode_hash.clone(),
                        got: b.episode_hash.clone(),
                    });
                    verdict("different", Some(divergence), Some(deltas))
                }
            }
            (Some(_), None) => verdict("only-left", None, None),
            (None, _) => verdict("only-right", None, None),
        });
    }
    let identical = config_differences.is_empty() && episodes.iter().all(|e| e.verdict == "same");
    Ok(DiffReport { episodes, config_differences, identical })
}
