//! Outputs written whole or not at all: a file or folder a command makes (an export, a report)
//! is written under a temporary name beside its final path and renamed into place only once it
//! is complete, so a failure, a kill or Ctrl-C never leaves a partial output at the final path.

use std::path::{Path, PathBuf};

/// Where the output `out` is written until it is complete: `.NAME.partial` beside it.
pub fn partial_path(out: &Path) -> PathBuf {
    let name = out.file_name().map_or_else(|| "output".into(), |n| n.to_string_lossy().into_owned());
    out.with_file_name(format!(".{name}.partial"))
}

/// Removes what an unfinished write of `out` left at its temporary path (nothing if none).
pub fn remove_partial(out: &Path) {
    let partial = partial_path(out);
    let _ = std::fs::remove_file(&partial);
    let _ = std::fs::remove_dir_all(&partial);
}

/// Runs `write` into the temporary path of `out`, then renames it to `out`; when `write` fails,
/// what it left is removed and `out` is never created. `io` turns an I/O error on a path into
/// the caller's error type.
pub fn write_whole<T, E>(
    out: &Path,
    write: impl FnOnce(&Path) -> Result<T, E>,
    io: impl Fn(&Path, std::io::Error) -> E,
) -> Result<T, E> {
    // A write that was killed earlier leaves its temporary path: start from nothing.
    remove_partial(out);
    let partial = partial_path(out);
    let result = write(&partial).and_then(|done| match std::fs::rename(&partial, out) {
        Ok(()) => Ok(done),
        Err(e) => Err(io(out, e)),
    });
    if result.is_err() {
        remove_partial(out);
    }
    result
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_failed_write_leaves_nothing_and_a_finished_one_is_renamed() {
        let dir = std::env::temp_dir().join(format!("vsn-output-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let out = dir.join("data.rrd");
        assert_eq!(partial_path(&out), dir.join(".data.rrd.partial"));
        let failed: Result<(), String> = write_whole(
            &out,
            |p| {
                std::fs::write(p, b"half").unwrap();
                Err("stopped".to_string())
            },
            |p, e| format!("{}: {e}", p.display()),
        );
        assert_eq!(failed, Err("stopped".to_string()));
        assert!(!out.exists() && !partial_path(&out).exists());
        // A stale temporary folder from a killed write does not get in the way.
        std::fs::create_dir_all(partial_path(&out).join("x")).unwrap();
        let done: Result<usize, String> = write_whole(
            &out,
            |p| std::fs::write(p, b"whole").map(|()| 5).map_err(|e| e.to_string()),
            |p, e| format!("{}: {e}", p.display()),
        );
        assert_eq!(done, Ok(5));
        assert_eq!(std::fs::read(&out).unwrap(), b"whole");
        assert!(!partial_path(&out).exists());
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
