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
