//! The limits every front end checks the same way: the CLI's flags and Python's keywords call
//! these with their own name for the value (`--threads`, `threads`), so a value out of range
//! gets the same one-line error, naming it and the accepted range, wherever it was given.

use thiserror::Error;

/// The most worker threads any command or binding accepts.
pub const MAX_THREADS: usize = 512;

/// The longest episode any task accepts, in steps.
pub const MAX_STEPS: usize = 100_000;

/// A value outside its accepted range.
#[derive(Clone, Debug, Error, PartialEq, Eq)]
#[error("{name}: {value} is out of range (accepted: {accepted})")]
pub struct OutOfRange {
    /// The flag or keyword the value was given as.
    pub name: String,
    /// The value given.
    pub value: String,
    /// What is accepted.
    pub accepted: String,
}

impl OutOfRange {
    /// `value`, given as `name`, is outside `accepted`.
    pub fn new(name: &str, value: impl std::fmt::Display, accepted: impl Into<String>) -> Self {
        OutOfRange { name: name.to_string(), value: value.to_string(), accepted: accepted.into() }
    }
}

/// A worker-thread count given as `name`: 0 (all cores) or 1 to [`MAX_THREADS`].
pub fn threads(name: &str, value: i64) -> Result<usize, OutOfRange> {
    usize::try_from(value)
        .ok()
        .filter(|&n| n <= MAX_THREADS)
        .ok_or_else(|| OutOfRange::new(name, value, format!("0 for all cores, or 1 to {MAX_THREADS}")))
}

/// A thread pool of the worker-thread count given as `name` ([`threads`]).
pub fn thread_pool(name: &str, value: i64) -> Result<rayon::ThreadPool, OutOfRange> {
    let n = threads(name, value)?;
    rayon::ThreadPoolBuilder::new()
        .num_threads(n)
        .build()
        .map_err(|e| OutOfRange::new(name, value, format!("a count the system can start ({e})")))
}

/// A step limit given as `name`: 1 to [`MAX_STEPS`].
pub fn max_steps(name: &str, value: i64) -> Result<usize, OutOfRange> {
    usize::try_from(value)
        .ok()
        .filter(|n| (1..=MAX_STEPS).contains(n))
        .ok_or_else(|| OutOfRange::new(name, value, format!("1 to {MAX_STEPS}")))
}

/// An index given as `name` into something that holds `count` items: 0 to `count - 1`.
pub fn index(name: &str, value: i64, count: usize) -> Result<usize, OutOfRange> {
    usize::try_from(value).ok().filter(|&k| k < count).ok_or_else(|| {
        OutOfRange::new(
            name,
            value,
            if count == 0 { "none: it is empty".to_string() } else { format!("0 to {}", count - 1) },
        )
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn each_limit_names_the_value_and_the_accepted_range() {
        assert_eq!(threads("--threads", 0), Ok(0));
        assert_eq!(threads("threads", 512), Ok(512));
        assert_eq!(
            threads("threads", 100_000).unwrap_err().to_string(),
            "threads: 100000 is out of range (accepted: 0 for all cores, or 1 to 512)"
        );
        assert_eq!(threads("threads", -1).unwrap_err().value, "-1");
        assert_eq!(max_steps("max_steps", 1), Ok(1));
        assert_eq!(
            max_steps("--max-steps", 0).unwrap_err().to_string(),
            "--max-steps: 0 is out of range (accepted: 1 to 100000)"
        );
        assert!(max_steps("max_steps", -5).is_err() && max_steps("max_steps", 100_001).is_err());
        assert_eq!(index("options['maze']", 99, 100), Ok(99));
        assert_eq!(
            index("options['maze']", -1, 100).unwrap_err().to_string(),
            "options['maze']: -1 is out of range (accepted: 0 to 99)"
        );
        assert!(index("options['maze']", 100, 100).is_err());
    }
}
