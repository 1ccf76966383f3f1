//! An episode's measures by name ([`Measures`]: what goldens store and diffs compare, in the
//! task's order) and a results table's summary over episodes ([`Summary`]).

use serde::de::{MapAccess, Visitor};
use serde::ser::SerializeMap;
use serde::{Deserialize, Deserializer, Serialize, Serializer};

use super::{EpisodeRecord, SummaryLine};
use crate::env::Stat;

/// One measure's value.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Measure {
    /// A count (steps, collisions).
    Count(i64),
    /// A real number (return, SPL, DTG).
    Real(f64),
    /// A flag (success).
    Flag(bool),
}

impl Measure {
    /// The value as a number (a flag as 0 or 1).
    pub fn as_f64(self) -> f64 {
        match self {
            Measure::Count(n) => n as f64,
            Measure::Real(x) => x,
            Measure::Flag(b) => f64::from(u8::from(b)),
        }
    }
}

impl std::fmt::Display for Measure {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Measure::Count(n) => write!(f, "{n}"),
            Measure::Real(x) => write!(f, "{x}"),
            Measure::Flag(b) => write!(f, "{b}"),
        }
    }
}

impl Serialize for Measure {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        match *self {
            Measure::Count(n) => s.serialize_i64(n),
            Measure::Real(x) => s.serialize_f64(x),
            Measure::Flag(b) => s.serialize_bool(b),
        }
    }
}

/// An episode's measures, by name, in the task's order.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Measures(pub Vec<(String, Measure)>);

impl Measures {
    /// Measures from `(name, value)` pairs, in order.
    pub fn of(pairs: impl IntoIterator<Item = (&'static str, Measure)>) -> Self {
        Measures(pairs.into_iter().map(|(n, v)| (n.to_string(), v)).collect())
    }

    /// The measure named `name`.
    pub fn get(&self, name: &str) -> Option<Measure> {
        self.0.iter().find(|(n, _)| n == name).map(|(_, v)| *v)
    }

    /// Right minus left of every numeric measure both have, in left's order.
    pub fn deltas(&self, right: &Measures) -> Vec<(String, f64)> {
        self.0.iter().filter_map(|(n, a)| right.get(n).map(|b| (n.clone(), b.as_f64() - a.as_f64()))).collect()
    }

    /// Serialises the measures as entries of an open map (a golden episode's fields).
    pub(crate) fn serialize_into<M: SerializeMap>(&self, map: &mut M) -> Result<(), M::Error> {
        for (name, value) in &self.0 {
            map.serialize_entry(name, value)?;
        }
        Ok(())
    }

    /// Reads a measure's JSON value (an integer, a number or a flag).
    pub(crate) fn value_of(v: &serde_json::Value) -> Option<Measure> {
        match v {
            serde_json::Value::Bool(b) => Some(Measure::Flag(*b)),
            serde_json::Value::Number(n) if n.is_i64() => n.as_i64().map(Measure::Count),
            serde_json::Value::Number(n) => n.as_f64().map(Measure::Real),
            _ => None,
        }
    }
}

impl Serialize for Measures {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        let mut map = s.serialize_map(Some(self.0.len()))?;
        self.serialize_into(&mut map)?;
        map.end()
    }
}

impl<'de> Deserialize<'de> for Measures {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct InOrder;
        impl<'de> Visitor<'de> for InOrder {
            type Value = Measures;
            fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
                f.write_str("a map of measures (numbers or flags)")
            }
            fn visit_map<A: MapAccess<'de>>(self, mut map: A) -> Result<Measures, A::Error> {
                let mut out = Vec::new();
                while let Some((name, value)) = map.next_entry::<String, serde_json::Value>()? {
                    let v = Measures::value_of(&value).ok_or_else(|| {
                        serde::de::Error::custom(format!("measure '{name}' is {value}, not a number"))
                    })?;
                    out.push((name, v));
                }
                Ok(Measures(out))
            }
        }
        d.deserialize_map(InOrder)
    }
}

/// A results table over episodes: each line's key, label and mean ± std, in order.
#[derive(Clone, Debug, PartialEq)]
pub struct Summary {
    /// Episodes summarised.
    pub episodes: usize,
    /// Key, label and statistic of every line.
    pub lines: Vec<(&'static str, &'static str, Stat)>,
}

impl Summary {
    /// The summary of `rows` (in order) by `lines`.
    pub fn of<E: EpisodeRecord>(rows: &[E], lines: &[SummaryLine<E>]) -> Self {
        let lines = lines
            .iter()
            .map(|l| (l.key, l.label, Stat::of(&rows.iter().map(|r| (l.value)(r)).collect::<Vec<_>>())))
            .collect();
        Summary { episodes: rows.len(), lines }
    }

    /// The statistic keyed `key`.
    pub fn get(&self, key: &str) -> Option<Stat> {
        self.lines.iter().find(|(k, _, _)| *k == key).map(|(_, _, s)| *s)
    }

    /// The lines as `{key: {mean, std}}`, in order.
    pub fn to_json(&self) -> serde_json::Map<String, serde_json::Value> {
        self.lines.iter().map(|(k, _, s)| (k.to_string(), serde_json::to_value(s).unwrap_or_default())).collect()
    }
}
