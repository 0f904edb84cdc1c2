//! Output files: paths derived by suffix and writes that leave no partial file behind
//! (temporary files in the same directory, then renames).

/// `path` with `suffix` appended (`plan.bin` -> `plan.bin.json`).
pub fn with_suffix(path: &std::path::Path, suffix: &str) -> std::path::PathBuf {
    let mut p = path.as_os_str().to_owned();
    p.push(suffix);
    std::path::PathBuf::from(p)
}

/// Writes every `(path, bytes)` to a temporary file beside it, then renames them all;
/// on an error the temporary files are removed, so no path holds a partial file.
pub fn write_files(files: &[(std::path::PathBuf, Vec<u8>)]) -> std::io::Result<()> {
    let tmps: Vec<_> = files.iter().map(|(p, _)| with_suffix(p, ".tmp")).collect();
    let cleanup = |tmps: &[std::path::PathBuf]| {
        for t in tmps {
            let _ = std::fs::remove_file(t);
        }
    };
    for ((_, bytes), tmp) in files.iter().zip(&tmps) {
        if let Err(e) = std::fs::write(tmp, bytes) {
            cleanup(&tmps);
            return Err(e);
        }
    }
    for ((path, _), tmp) in files.iter().zip(&tmps) {
        if let Err(e) = std::fs::rename(tmp, path) {
            cleanup(&tmps);
            return Err(e);
        }
    }
    Ok(())
}

/// Writes `bytes` to `path` through a temporary file in the same directory.
pub fn write_atomic(path: &std::path::Path, bytes: &[u8]) -> std::io::Result<()> {
    let mut tmp = path.as_os_str().to_owned();
    tmp.push(".tmp");
    let tmp = std::path::PathBuf::from(tmp);
    std::fs::write(&tmp, bytes)?;
    std::fs::rename(&tmp, path).inspect_err(|_| {
        let _ = std::fs::remove_file(&tmp);
    })
}

/// Fills a fresh directory beside `dir` with `fill`, then puts it in `dir`'s place.
/// A failure leaves `dir` as it was (absent, or its previous contents), never half
/// written; the temporary directory is removed.
pub fn replace_dir<T, E: From<std::io::Error>>(
    dir: &std::path::Path,
    fill: impl FnOnce(&std::path::Path) -> Result<T, E>,
) -> Result<T, E> {
    let tmp = with_suffix(dir, ".tmp");
    let old = with_suffix(dir, ".old");
    let _ = std::fs::remove_dir_all(&tmp);
    std::fs::create_dir_all(&tmp)?;
    let value = match fill(&tmp) {
        Ok(v) => v,
        Err(e) => {
            let _ = std::fs::remove_dir_all(&tmp);
            return Err(e);
        }
    };
    let had_old = dir.exists();
    if had_old {
        let _ = std::fs::remove_dir_all(&old);
        if let Err(e) = std::fs::rename(dir, &old) {
            let _ = std::fs::remove_dir_all(&tmp);
            return Err(e.into());
        }
    }
    if let Err(e) = std::fs::rename(&tmp, dir) {
        if had_old {
            let _ = std::fs::rename(&old, dir);
        }
        let _ = std::fs::remove_dir_all(&tmp);
        return Err(e.into());
    }
    if had_old {
        let _ = std::fs::remove_dir_all(&old);
    }
    Ok(value)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn scratch(name: &str) -> std::path::PathBuf {
        let d = std::env::temp_dir().join(format!("planner-files-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).unwrap();
        d
    }

    #[test]
    fn a_failed_fill_leaves_the_directory_as_it_was() {
        let root = scratch("replace");
        let dir = root.join("report");
        // Absent before: absent after a failure, no temporary left.
        let failed: Result<(), std::io::Error> = replace_dir(&dir, |d| {
            std::fs::write(d.join("a.svg"), b"half")?;
            Err(std::io::Error::other("plot failed"))
        });
        assert!(failed.is_err());
        let left: Vec<_> = std::fs::read_dir(&root).unwrap().collect();
        assert!(left.is_empty(), "{left:?}");
        // A success puts the new contents in place.
        replace_dir(&dir, |d| std::fs::write(d.join("a.svg"), b"first")).unwrap();
        assert_eq!(std::fs::read(dir.join("a.svg")).unwrap(), b"first");
        // A failure after that keeps the previous report whole.
        let failed: Result<(), std::io::Error> = replace_dir(&dir, |d| {
            std::fs::write(d.join("a.svg"), b"second")?;
            Err(std::io::Error::other("plot failed"))
        });
        assert!(failed.is_err());
        assert_eq!(std::fs::read(dir.join("a.svg")).unwrap(), b"first");
        let names: Vec<_> = std::fs::read_dir(&root)
            .unwrap()
            .map(|e| e.unwrap().file_name())
            .collect();
        assert_eq!(names, ["report"]);
        // And a later success replaces it, dropping files the new one does not have.
        std::fs::write(dir.join("stale.md"), b"old").unwrap();
        replace_dir(&dir, |d| std::fs::write(d.join("a.svg"), b"third")).unwrap();
        assert_eq!(std::fs::read(dir.join("a.svg")).unwrap(), b"third");
        assert!(!dir.join("stale.md").exists());
        let _ = std::fs::remove_dir_all(&root);
    }
}
