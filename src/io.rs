//! Output files are written atomically: to a temporary file beside the target, then
//! renamed over it, so a failure never leaves a half-written result that looks whole.

use std::fs;
use std::io;
use std::path::{Path, PathBuf};

/// A temporary path beside `path` that keeps its extension (plotters picks the image
/// format from it): `dir/.name.tmp-PID.ext`.
pub fn temporary_beside(path: &Path) -> PathBuf {
    let dir = path.parent().unwrap_or_else(|| Path::new(""));
    let stem = path
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default();
    let name = match path.extension() {
        Some(ext) => format!(
            ".{stem}.tmp-{}.{}",
            std::process::id(),
            ext.to_string_lossy()
        ),
        None => format!(".{stem}.tmp-{}", std::process::id()),
    };
    dir.join(name)
}

/// Runs `write` on a temporary path beside `path`, then renames it into place. On any
/// error the temporary file is removed and `path` is left as it was.
pub fn write_atomically<E: From<io::Error>>(
    path: &Path,
    write: impl FnOnce(&Path) -> Result<(), E>,
) -> Result<(), E> {
    let temporary = temporary_beside(path);
    let result = write(&temporary).and_then(|()| fs::rename(&temporary, path).map_err(E::from));
    if result.is_err() {
        let _ = fs::remove_file(&temporary);
    }
    result
}

/// Writes `bytes` to `path` atomically.
pub fn write_bytes(path: &Path, bytes: &[u8]) -> io::Result<()> {
    write_atomically(path, |temporary| fs::write(temporary, bytes))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn failed_write_leaves_target_untouched() {
        let dir = std::env::temp_dir().join(format!("beco-io-{}", std::process::id()));
        fs::create_dir_all(&dir).unwrap();
        let target = dir.join("result.csv");
        fs::write(&target, "old").unwrap();
        let result: io::Result<()> = write_atomically(&target, |tmp| {
            fs::write(tmp, "half")?;
            Err(io::Error::other("disk full"))
        });
        assert!(result.is_err());
        assert_eq!(fs::read_to_string(&target).unwrap(), "old");
        assert_eq!(fs::read_dir(&dir).unwrap().count(), 1, "temporary removed");
        write_bytes(&target, b"new").unwrap();
        assert_eq!(fs::read_to_string(&target).unwrap(), "new");
        fs::remove_dir_all(&dir).unwrap();
    }
}
