//! Files in and out: output files are written atomically (to a temporary file beside
//! the target, then renamed over it, so a failure never leaves a half-written result
//! that looks whole), and [`csv`] is the one CSV dialect every table is read and written
//! in ([`measured`]: measured-mode tables).
//!
//! Outputs are checked before any work ([`check_output_file`], [`check_distinct`],
//! [`OutputLock`]): the folder exists and takes files, no output is an input (the same
//! file by device and inode, whatever the path), no two outputs share a path, and an
//! output folder is used by one run at a time.

pub mod csv;
mod history;
pub mod measured;
mod spec;

use std::collections::HashMap;
use std::fs::{self, File, OpenOptions};
use std::io::{self, Read, Write};
use std::path::{Component, Path, PathBuf};

/// Why an output cannot be written where it was asked for. Every variant but
/// [`OutputError::Unwritable`] is found by the checks made before any work (the request
/// cannot be met as given); `Unwritable` is a write that failed during the run.
#[derive(Debug, thiserror::Error)]
pub enum OutputError {
    #[error("{path}: the folder {folder} does not exist; create it first or write elsewhere")]
    MissingFolder { path: String, folder: String },
    /// Found before any work: the place cannot take the output (a file where a folder is
    /// asked for, a folder that is read-only...).
    #[error("{path}: cannot be written: {problem}")]
    Refused { path: String, problem: String },
    /// A write that failed during the run (a full disk, a folder removed meanwhile...).
    #[error("{path}: cannot be written: {problem}")]
    Unwritable { path: String, problem: String },
    #[error(
        "{path}: this output is an input ({input}); it would be overwritten, so write elsewhere"
    )]
    IsInput { path: String, input: String },
    #[error("{path}: {first} and {second} would both be written there; give distinct outputs")]
    Collision {
        path: String,
        first: String,
        second: String,
    },
    #[error(
        "{folder}: in use by another beco run ({holder}); wait for it to end, or give \
         another output folder"
    )]
    Locked { folder: String, holder: String },
}

impl OutputError {
    /// `path` cannot be written, and why (an I/O error: a full disk, a folder made
    /// read-only or removed during the run...).
    pub fn unwritable(path: &Path, problem: impl std::fmt::Display) -> OutputError {
        OutputError::Unwritable {
            path: path.display().to_string(),
            problem: problem.to_string(),
        }
    }

    /// `path` cannot take the output, found by a check before any work.
    fn refused(path: &Path, problem: impl std::fmt::Display) -> OutputError {
        OutputError::Refused {
            path: path.display().to_string(),
            problem: problem.to_string(),
        }
    }
}

/// A file's identity: device and inode where the platform has them (a symlink, a hard
/// link or a second path to a file is the same file), its canonical path elsewhere,
/// and the path made absolute when it cannot be resolved.
#[derive(Debug, Clone, PartialEq, Eq, Hash)]
pub enum FileId {
    Inode { device: u64, inode: u64 },
    Path(PathBuf),
}

impl FileId {
    /// The identity of the file `path` leads to (symlinks followed).
    pub fn of(path: &Path) -> FileId {
        match fs::metadata(path) {
            Ok(metadata) => FileId::from_metadata(path, &metadata),
            Err(_) => FileId::Path(absolute(path)),
        }
    }

    #[cfg(unix)]
    fn from_metadata(_path: &Path, metadata: &fs::Metadata) -> FileId {
        use std::os::unix::fs::MetadataExt;
        FileId::Inode {
            device: metadata.dev(),
            inode: metadata.ino(),
        }
    }

    #[cfg(not(unix))]
    fn from_metadata(path: &Path, _metadata: &fs::Metadata) -> FileId {
        FileId::Path(fs::canonicalize(path).unwrap_or_else(|_| absolute(path)))
    }
}

/// `path` joined to the working directory, with `.` and `..` resolved lexically.
pub fn absolute(path: &Path) -> PathBuf {
    let joined = if path.is_absolute() {
        path.to_path_buf()
    } else {
        std::env::current_dir()
            .unwrap_or_else(|_| PathBuf::from("/"))
            .join(path)
    };
    let mut normal = PathBuf::new();
    for component in joined.components() {
        match component {
            Component::CurDir => {}
            Component::ParentDir => {
                normal.pop();
            }
            other => normal.push(other.as_os_str()),
        }
    }
    normal
}

/// Checks, before any work, that `path` can be written as an output file: its folder
/// exists and takes a new file, it is not a folder, and it is none of `inputs` (by
/// device and inode, so no path spelling or link makes an input an output).
pub fn check_output_file(path: &Path, inputs: &[PathBuf]) -> Result<(), OutputError> {
    let folder = match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p,
        _ => Path::new("."),
    };
    if !folder.is_dir() {
        return Err(OutputError::MissingFolder {
            path: path.display().to_string(),
            folder: folder.display().to_string(),
        });
    }
    if path.is_dir() {
        return Err(OutputError::refused(path, "it is a folder"));
    }
    check_not_input(path, inputs)?;
    // Writable: create and remove a temporary file beside it, as the atomic write will.
    let probe = temporary_beside(path);
    OpenOptions::new()
        .write(true)
        .create_new(true)
        .open(&probe)
        .map_err(|e| OutputError::refused(path, e))?;
    let _ = fs::remove_file(&probe);
    Ok(())
}

/// Checks, before any work, that `dir` can be an output folder: it is no file, takes
/// new files, and is none of `inputs` (files or folders, by device and inode). It need
/// not exist yet.
pub fn check_output_folder(dir: &Path, inputs: &[PathBuf]) -> Result<(), OutputError> {
    if !dir.exists() {
        return check_creatable(dir);
    }
    let id = FileId::of(dir);
    if let Some(input) = inputs.iter().find(|i| FileId::of(i) == id) {
        return Err(OutputError::IsInput {
            path: dir.display().to_string(),
            input: input.display().to_string(),
        });
    }
    if !dir.is_dir() {
        return Err(OutputError::refused(dir, "it is a file, not a folder"));
    }
    probe_folder(dir, dir)
}

/// Checks that the folder `dir`, which does not exist yet, can be created: the nearest
/// of its ancestors that exists is a folder that takes new entries.
fn check_creatable(dir: &Path) -> Result<(), OutputError> {
    let absolute_dir = absolute(dir);
    let Some(existing) = absolute_dir.ancestors().skip(1).find(|a| a.exists()) else {
        return Ok(());
    };
    if !existing.is_dir() {
        let problem = format!("{} is a file, not a folder", existing.display());
        return Err(OutputError::refused(dir, problem));
    }
    probe_folder(existing, dir)
}

/// Writable: create and remove a file in `folder`, as the run will; a failure is
/// reported against the output `named`.
fn probe_folder(folder: &Path, named: &Path) -> Result<(), OutputError> {
    let probe = folder.join(format!(".beco-probe-{}", std::process::id()));
    OpenOptions::new()
        .write(true)
        .create_new(true)
        .open(&probe)
        .map_err(|e| OutputError::refused(named, e))?;
    let _ = fs::remove_file(&probe);
    Ok(())
}

/// Checks that `path`, if it exists, is none of `inputs` (by device and inode).
pub fn check_not_input(path: &Path, inputs: &[PathBuf]) -> Result<(), OutputError> {
    if !path.exists() {
        return Ok(());
    }
    let id = FileId::of(path);
    match inputs.iter().find(|i| FileId::of(i) == id) {
        Some(input) => Err(OutputError::IsInput {
            path: path.display().to_string(),
            input: input.display().to_string(),
        }),
        None => Ok(()),
    }
}

/// Name of the list of the files a run wrote into a folder.
pub const WRITTEN_LIST: &str = ".beco-written";

/// Removes the files of `dir` that the previous run into it wrote (as its
/// [`WRITTEN_LIST`] says) and this one did not (`written`), then lists this run's: a
/// rerun leaves no output of a flight it no longer has, and never removes a file that
/// beco did not write. Returns how many were removed.
pub fn remove_previous(dir: &Path, written: &[PathBuf]) -> Result<usize, OutputError> {
    let list = dir.join(WRITTEN_LIST);
    let names: Vec<String> = written
        .iter()
        .filter(|p| p.parent() == Some(dir))
        .filter_map(|p| p.file_name().map(|n| n.to_string_lossy().into_owned()))
        .collect();
    let previous = fs::read_to_string(&list).unwrap_or_default();
    let mut removed = 0;
    for name in previous.lines().map(str::trim) {
        let plain = !name.is_empty() && !name.contains(['/', '\\']) && name != "..";
        if plain && !names.iter().any(|n| n == name) && dir.join(name).is_file() {
            let path = dir.join(name);
            fs::remove_file(&path).map_err(|e| OutputError::unwritable(&path, e))?;
            removed += 1;
        }
    }
    write_bytes(&list, (names.join("\n") + "\n").as_bytes())?;
    Ok(removed)
}

/// Checks that no two of `outputs` (path, what writes it) are one file.
pub fn check_distinct(outputs: &[(PathBuf, String)]) -> Result<(), OutputError> {
    let mut seen: HashMap<PathBuf, &str> = HashMap::new();
    for (path, what) in outputs {
        let key = fs::canonicalize(path).unwrap_or_else(|_| absolute(path));
        if let Some(first) = seen.insert(key, what) {
            return Err(OutputError::Collision {
                path: path.display().to_string(),
                first: first.to_string(),
                second: what.clone(),
            });
        }
    }
    Ok(())
}

/// A distinct name for each of `paths`, to name its outputs: its file stem where that
/// is unique; else its path below the folder all share, `/` and `.` turned into `_`
/// (`a/r.mcap`, `b/r.mcap` → `a_r`, `b_r`; `r.mcap`, `r.csv` → `r_mcap`, `r_csv`).
pub fn unique_stems(paths: &[PathBuf]) -> Vec<String> {
    let stem = |p: &PathBuf| {
        p.file_stem().map_or_else(
            || "record".to_string(),
            |s| s.to_string_lossy().into_owned(),
        )
    };
    let absolutes: Vec<PathBuf> = paths.iter().map(|p| absolute(p)).collect();
    let root = common_folder(&absolutes);
    let relative = |p: &PathBuf, keep_extension: bool| {
        let below = p.strip_prefix(&root).unwrap_or(p);
        let below = if keep_extension {
            below.to_path_buf()
        } else {
            below.with_extension("")
        };
        below
            .components()
            .map(|c| c.as_os_str().to_string_lossy().replace('.', "_"))
            .collect::<Vec<_>>()
            .join("_")
    };
    let mut names: Vec<String> = paths.iter().map(stem).collect();
    for keep_extension in [false, true] {
        let repeated = repeated_names(&names);
        for (i, name) in names.iter_mut().enumerate() {
            if repeated.contains(name.as_str()) {
                *name = relative(&absolutes[i], keep_extension);
            }
        }
    }
    // The same path twice: number them.
    let repeated = repeated_names(&names);
    for (i, name) in names.iter_mut().enumerate() {
        if repeated.contains(name.as_str()) {
            *name = format!("{name}_{}", i + 1);
        }
    }
    names
}

fn repeated_names(names: &[String]) -> std::collections::HashSet<String> {
    let mut count: HashMap<&str, usize> = HashMap::new();
    for name in names {
        *count.entry(name).or_default() += 1;
    }
    count
        .into_iter()
        .filter(|&(_, n)| n > 1)
        .map(|(name, _)| name.to_string())
        .collect()
}

/// The deepest folder that holds every one of `files` (absolute paths).
pub fn common_folder(files: &[PathBuf]) -> PathBuf {
    let Some(first) = files.first() else {
        return PathBuf::new();
    };
    let mut root: Vec<Component> = first
        .parent()
        .map(|p| p.components().collect())
        .unwrap_or_default();
    for file in &files[1..] {
        let parent: Vec<Component> = file
            .parent()
            .map(|p| p.components().collect())
            .unwrap_or_default();
        let same = root.iter().zip(&parent).take_while(|(a, b)| a == b).count();
        root.truncate(same);
    }
    root.iter().map(|c| c.as_os_str()).collect()
}

/// Name of the lock file of an output folder, where the folder itself cannot be locked.
pub const LOCK_FILE: &str = ".beco.lock";

/// An exclusive lock on an output folder, held while a run writes into it, so that a
/// second run into the same folder is refused instead of mixing its files with the
/// first's.
///
/// The lock is the operating system's advisory lock (`flock`) on the folder itself;
/// where a file system cannot lock a folder (NFS, which emulates `flock` with record
/// locks that need a file open for writing), on a file `DIR/.beco.lock` instead, which
/// then holds the holder's process id, host and command. Either lock is released when
/// the holding process ends, however it ends: a run killed with `kill -9` leaves no
/// lock behind, so there is no stale lock to detect or to time out (on NFS the server
/// releases a dead client's lock when its lease expires, about 90 s).
#[derive(Debug)]
pub struct OutputLock {
    _held: File,
}

impl OutputLock {
    /// Creates `dir` (and its parents) if needed and locks it; refuses a folder that is
    /// one of `inputs`, a file, or held by another run.
    pub fn acquire(dir: &Path, inputs: &[PathBuf]) -> Result<OutputLock, OutputError> {
        check_output_folder(dir, inputs)?;
        create_dir_all(dir)?;
        let locked = |holder: String| OutputError::Locked {
            folder: dir.display().to_string(),
            holder,
        };
        if let Ok(folder) = File::open(dir) {
            match try_lock(&folder) {
                Ok(true) => return Ok(OutputLock { _held: folder }),
                Ok(false) => return Err(locked("the folder is locked".into())),
                Err(_) => {} // no folder locks here: a lock file
            }
        }
        let path = dir.join(LOCK_FILE);
        let mut file = OpenOptions::new()
            .read(true)
            .write(true)
            .create(true)
            .truncate(false)
            .open(&path)
            .map_err(|e| OutputError::refused(dir, e))?;
        match try_lock(&file) {
            Ok(true) => {}
            Ok(false) => {
                let mut holder = String::new();
                let _ = (&file).take(1000).read_to_string(&mut holder);
                return Err(locked(format!("{LOCK_FILE}: {}", holder.trim())));
            }
            Err(e) => return Err(OutputError::refused(&path, format!("cannot lock: {e}"))),
        }
        let command: Vec<String> = std::env::args().collect();
        let text = format!(
            "pid {} on {}, `{}`\n",
            std::process::id(),
            host_name(),
            command.join(" ")
        );
        file.set_len(0)
            .and_then(|()| file.write_all(text.as_bytes()))
            .map_err(|e| OutputError::unwritable(&path, e))?;
        Ok(OutputLock { _held: file })
    }
}

/// Takes an exclusive advisory lock on `file` without waiting: `Ok(false)` when another
/// open file holds it. (`flock`; on platforms without it, every lock is granted.)
fn try_lock(file: &File) -> io::Result<bool> {
    #[cfg(unix)]
    {
        use std::os::unix::io::AsRawFd;
        // SAFETY: flock on a descriptor this `File` owns; it touches no memory.
        if unsafe { libc::flock(file.as_raw_fd(), libc::LOCK_EX | libc::LOCK_NB) } == 0 {
            return Ok(true);
        }
        let error = io::Error::last_os_error();
        if error.raw_os_error() == Some(libc::EWOULDBLOCK) {
            return Ok(false);
        }
        Err(error)
    }
    #[cfg(not(unix))]
    {
        let _ = file;
        Ok(true)
    }
}

/// This machine's name, for a lock's holder.
fn host_name() -> String {
    #[cfg(unix)]
    {
        let mut buffer = [0u8; 256];
        // SAFETY: the buffer is valid for its length; gethostname writes at most that.
        if unsafe { libc::gethostname(buffer.as_mut_ptr().cast(), buffer.len()) } == 0 {
            let end = buffer.iter().position(|&b| b == 0).unwrap_or(buffer.len());
            return String::from_utf8_lossy(&buffer[..end]).into_owned();
        }
    }
    "this host".into()
}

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

/// Writes `bytes` to `path` atomically; a failure names `path`.
pub fn write_bytes(path: &Path, bytes: &[u8]) -> Result<(), OutputError> {
    write_atomically(path, |temporary| fs::write(temporary, bytes))
        .map_err(|e| OutputError::unwritable(path, e))
}

/// Creates the output folder `dir` and its parents; a failure names `dir`.
pub fn create_dir_all(dir: &Path) -> Result<(), OutputError> {
    fs::create_dir_all(dir).map_err(|e| OutputError::unwritable(dir, e))
}

/// The SHA-256 of `bytes`, lower-case hex.
pub fn sha256_hex(bytes: &[u8]) -> String {
    use sha2::Digest;
    hex(&sha2::Sha256::digest(bytes))
}

/// Lower-case hex of `bytes`.
pub fn hex(bytes: &[u8]) -> String {
    use std::fmt::Write;
    bytes.iter().fold(String::new(), |mut s, b| {
        let _ = write!(s, "{b:02x}");
        s
    })
}

/// Today's date, UTC, as `YYYY-MM-DD`; `SOURCE_DATE_EPOCH` (seconds), where set, is
/// taken as now, so that a written file can be reproduced byte for byte.
pub fn utc_date() -> String {
    let seconds = std::env::var("SOURCE_DATE_EPOCH")
        .ok()
        .and_then(|s| s.trim().parse::<i64>().ok())
        .unwrap_or_else(|| {
            std::time::SystemTime::now()
                .duration_since(std::time::UNIX_EPOCH)
                .map_or(0, |d| d.as_secs() as i64)
        });
    let (y, m, d) = civil_from_days(seconds.div_euclid(86_400));
    format!("{y:04}-{m:02}-{d:02}")
}

/// The proleptic Gregorian date of a day count from 1970-01-01 (H. Hinnant's
/// `civil_from_days`).
fn civil_from_days(days: i64) -> (i64, u32, u32) {
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z.rem_euclid(146_097);
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = (doy - (153 * mp + 2) / 5 + 1) as u32;
    let m = if mp < 10 { mp + 3 } else { mp - 9 } as u32;
    let y = yoe + era * 400 + i64::from(m <= 2);
    (y, m, d)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn dates_from_day_counts() {
        assert_eq!(civil_from_days(0), (1970, 1, 1));
        assert_eq!(civil_from_days(11_016), (2000, 2, 29));
        assert_eq!(civil_from_days(20_437), (2025, 12, 15));
        assert_eq!(civil_from_days(-1), (1969, 12, 31));
    }

    #[test]
    fn sha256_of_abc() {
        assert_eq!(
            sha256_hex(b"abc"),
            "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad"
        );
    }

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
