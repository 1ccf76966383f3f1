//! Golden files (`vsn golden RUN --out FILE`, schema `vsn.golden/1`, one for every task): a
//! run's configuration, its test set's fingerprint, its content hash, and every episode's
//! index, measures (the task's, by name, in its order) and hash. What CI diffs new runs against.

use serde::de::{MapAccess, Visitor};
use serde::ser::SerializeMap;
use serde::{Deserialize, Deserializer, Serialize, Serializer};

use super::{RecordError, Run, read_committed_rows};
use crate::task::{EpisodeRecord, Measures, Task};

/// Schema of golden files.
pub const GOLDEN_SCHEMA: &str = "vsn.golden/1";

/// A golden file of a run whose configuration is `C`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(bound = "C: crate::task::RunSettings")]
pub struct Golden<C> {
    /// Schema ([`GOLDEN_SCHEMA`]).
    pub schema: String,
    /// The task's tag, as in its run's manifest (none for a maze run).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub task: Option<String>,
    /// The run's configuration, as in its manifest.
    pub config: C,
    /// Test-set fingerprint.
    pub testset_fingerprint: String,
    /// Content hash.
    pub content_hash: Option<String>,
    /// Episodes.
    pub episodes: Vec<GoldenEpisode>,
}

/// One golden episode: its index, measures and hash, written as one flat JSON object.
#[derive(Clone, Debug, PartialEq)]
pub struct GoldenEpisode {
    /// Episode index.
    pub episode_index: i64,
    /// Its measures, by name.
    pub measures: Measures,
    /// Episode hash.
    pub episode_hash: String,
}

impl Serialize for GoldenEpisode {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        let mut map = s.serialize_map(Some(self.measures.0.len() + 2))?;
        map.serialize_entry("episode_index", &self.episode_index)?;
        self.measures.serialize_into(&mut map)?;
        map.serialize_entry("episode_hash", &self.episode_hash)?;
        map.end()
    }
}

impl<'de> Deserialize<'de> for GoldenEpisode {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct Flat;
        impl<'de> Visitor<'de> for Flat {
            type Value = GoldenEpisode;
            fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
                f.write_str("a golden episode (episode_index, measures, episode_hash)")
            }
            fn visit_map<A: MapAccess<'de>>(self, mut map: A) -> Result<GoldenEpisode, A::Error> {
                use serde::de::Error;
                let (mut index, mut hash, mut measures) = (None, None, Vec::new());
                while let Some((key, value)) = map.next_entry::<String, serde_json::Value>()? {
                    match key.as_str() {
                        "episode_index" => index = value.as_i64(),
                        "episode_hash" => hash = value.as_str().map(str::to_string),
                        _ => measures.push((
                            key.clone(),
                            Measures::value_of(&value)
                                .ok_or_else(|| A::Error::custom(format!("measure '{key}' is {value}, not a number")))?,
                        )),
                    }
                }
                Ok(GoldenEpisode {
                    episode_index: index.ok_or_else(|| A::Error::missing_field("episode_index"))?,
                    measures: Measures(measures),
                    episode_hash: hash.ok_or_else(|| A::Error::missing_field("episode_hash"))?,
                })
            }
        }
        d.deserialize_map(Flat)
    }
}

impl GoldenEpisode {
    /// The golden episode of an episode row.
    pub fn of(row: &impl EpisodeRecord) -> Self {
        GoldenEpisode {
            episode_index: row.episode_index(),
            measures: row.measures(),
            episode_hash: row.episode_hash().to_string(),
        }
    }
}

/// The golden summary of `run`.
pub fn golden_of<T: Task>(run: &Run<T>) -> Result<Golden<T::Config>, RecordError> {
    let m = &run.manifest;
    let episodes = read_committed_rows(&run.dir, m)?.iter().map(GoldenEpisode::of).collect();
    Ok(Golden {
        schema: GOLDEN_SCHEMA.to_string(),
        task: T::TAG.map(str::to_string),
        config: m.config.clone(),
        testset_fingerprint: m.testset_fingerprint.clone(),
        content_hash: m.content_hash.clone(),
        episodes,
    })
}
