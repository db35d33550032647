//! The record folders a rerun into the same output folder leaves behind: those of
//! records no longer among the inputs. Only folders beco wrote are removed (each known
//! by its `record.json`), and in them only the files that `record.json` lists; a file of
//! the user's keeps its folder, and nothing outside `OUT/records/` is touched.

use super::{BatchError, Input, RecordFile, RECORDS_DIR, RECORD_JSON};
use crate::io::OutputError;
use std::fs;
use std::path::{Path, PathBuf};

/// Removes from `out` the record folders of records that are not among `inputs` (a
/// folder of the inputs that could not be read keeps the folders below its key), and
/// the folders left empty by it; returns the keys of the records removed, sorted.
pub fn remove_stale(out: &Path, inputs: &[Input]) -> Result<Vec<String>, BatchError> {
    let records = out.join(RECORDS_DIR);
    let mut found = Vec::new();
    record_folders(&records, &mut found);
    let mut removed = Vec::new();
    for (dir, file) in found {
        let key = key_of(&records, &dir);
        if inputs.iter().any(|input| keeps(input, &key)) {
            continue;
        }
        remove_record_folder(&dir, &file, &records)?;
        removed.push(key);
    }
    removed.sort();
    Ok(removed)
}

/// Whether `input` keeps the record folder `key`: it is that record, or a folder of
/// the inputs that could not be read and holds it.
fn keeps(input: &Input, key: &str) -> bool {
    input.key == key
        || (input.unreadable.is_some()
            && key
                .strip_prefix(input.key.as_str())
                .is_some_and(|rest| rest.starts_with('/')))
}

/// The folders below `dir` (no symlink followed, no hidden name) that hold a
/// `record.json` beco wrote, with what it says.
fn record_folders(dir: &Path, found: &mut Vec<(PathBuf, RecordFile)>) {
    let Ok(entries) = fs::read_dir(dir) else {
        return;
    };
    for entry in entries.flatten() {
        let hidden = entry.file_name().to_string_lossy().starts_with('.');
        if hidden || !entry.file_type().is_ok_and(|t| t.is_dir()) {
            continue;
        }
        let path = entry.path();
        let written = fs::read_to_string(path.join(RECORD_JSON))
            .ok()
            .and_then(|text| serde_json::from_str::<RecordFile>(&text).ok());
        match written {
            Some(file) => found.push((path, file)),
            None => record_folders(&path, found),
        }
    }
}

/// The key of the record folder `dir` below `records`: its path there, `/`-separated.
fn key_of(records: &Path, dir: &Path) -> String {
    let below = dir.strip_prefix(records).unwrap_or(dir);
    below
        .components()
        .map(|c| c.as_os_str().to_string_lossy())
        .collect::<Vec<_>>()
        .join("/")
}

/// Removes the files `file` lists and `record.json` from `dir`, then `dir` and its
/// parents up to `records` where that leaves them empty.
fn remove_record_folder(dir: &Path, file: &RecordFile, records: &Path) -> Result<(), BatchError> {
    let plain = |name: &String| !name.is_empty() && !name.contains(['/', '\\']) && name != "..";
    let record_json = RECORD_JSON.to_string();
    for name in file.files.iter().chain([&record_json]).filter(|n| plain(n)) {
        let path = dir.join(name);
        if fs::symlink_metadata(&path).is_ok_and(|m| m.is_file()) {
            fs::remove_file(&path).map_err(|e| OutputError::unwritable(&path, e))?;
        }
    }
    let mut folder = Some(dir);
    while let Some(d) = folder.filter(|d| d.starts_with(records) && *d != records) {
        if fs::remove_dir(d).is_err() {
            break; // not empty: something of the user's is in it
        }
        folder = d.parent();
    }
    Ok(())
}
