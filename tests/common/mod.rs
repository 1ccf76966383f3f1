//! Helpers shared by the integration tests.

use std::process::Output;

/// Asserts that a `vsn` run failed as bad input should: exit code 2, one stderr line that
/// contains every `needle`, and no panic.
pub fn assert_one_line_error(o: &Output, needles: &[&str]) {
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(!err.contains("panicked"), "{err}");
    assert_eq!(err.trim_end().lines().count(), 1, "one line, got {err}");
    for n in needles {
        assert!(err.contains(n), "'{n}' not in {err}");
    }
}
