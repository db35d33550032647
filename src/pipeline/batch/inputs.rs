//! What a batch runs on: files, directories (recursively) and manifests, each record
//! with its per-record options and a key (its path relative to the inputs' common
//! root, with `/` separators) that names it in the summary and in the output folder.

use super::BatchError;
use crate::flight::csv::parse_seconds_ns;
use crate::flight::RecordFormat;
pub use crate::io::absolute;
use crate::io::csv::Reader;
use crate::io::FileId;
use sha2::{Digest, Sha256};
use std::collections::{BTreeMap, HashMap, HashSet};
use std::fs;
use std::path::{Path, PathBuf};

/// Per-record options: how to read the record and which channel stands for which sensor.
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct RecordOptions {
    /// Sensor name → the record's channel (MCAP topic, CSV column or WAV channel name)
    /// that stands for it, instead of the spec's topic.
    pub map: BTreeMap<String, String>,
    /// WAV channel names in file order (default: the spec's sensor names, in order).
    pub channels: Vec<String>,
    /// Full scale in g (WAV integer PCM is scaled to it; samples at or beyond it are
    /// reported as saturated).
    pub full_scale_g: Option<f64>,
    /// Time of the first WAV sample, ns.
    pub start_time_ns: i64,
}

/// One record of a batch.
#[derive(Debug, Clone, PartialEq)]
pub struct Input {
    /// The file as found (the path given, or joined to a directory or manifest).
    pub path: PathBuf,
    /// The path relative to the root of all inputs, with `/` separators: the record's
    /// name in the summary and its output folder under `records/`.
    pub key: String,
    pub options: RecordOptions,
    /// A folder under the inputs that could not be read (why), not a record: it is
    /// reported as failed, since the records it may hold are unknown.
    pub unreadable: Option<String>,
}

/// Whether a `.csv` file is a manifest (its first header field is `path`) rather
/// than a record (`time_s`, ...).
pub fn is_manifest(path: &Path) -> bool {
    if RecordFormat::from_path(path) != Some(RecordFormat::Csv) {
        return false;
    }
    let Ok(text) = fs::read_to_string(path) else {
        return false;
    };
    let mut rows = Reader::new(text.as_bytes()).skip_comments();
    let header = rows.next_row().ok().flatten();
    header.is_some_and(|h| h.get(0).is_some_and(|f| f.eq_ignore_ascii_case("path")))
}

/// The records of `inputs`: files as given; directories searched recursively for
/// `.mcap`, `.wav` and `.csv` files (hidden entries and `exclude`, the output folder,
/// skipped; symlinks followed, but no folder entered twice, no file counted twice, by
/// device and inode, and no symlink to the folder that holds it or one above it
/// entered); manifests read (their paths relative to the manifest's folder). Every
/// record starts from `defaults`, which a manifest row overrides. Sorted by key, the
/// same file given twice (or reached by two paths) kept once. A folder under the
/// inputs that cannot be read becomes an input whose [`Input::unreadable`] says why
/// (its records cannot be known; the batch reports it).
pub fn collect_inputs(
    inputs: &[PathBuf],
    defaults: &RecordOptions,
    exclude: Option<&Path>,
) -> Result<Collected, BatchError> {
    let mut walker = Walker::new(exclude);
    let mut found: Vec<(PathBuf, RecordOptions, Option<String>)> = Vec::new();
    for input in inputs {
        let metadata = walker.input_metadata(input)?;
        if metadata.is_dir() {
            let before = walker.found.files.len();
            walker.dir(input);
            let files = walker.found.files.split_off(before);
            found.extend(files.into_iter().map(|f| (f, defaults.clone(), None)));
        } else if is_manifest(input) {
            found.extend(
                read_manifest(input, defaults)?
                    .into_iter()
                    .map(|(path, options)| (path, options, None)),
            );
        } else {
            found.push((input.clone(), defaults.clone(), None));
        }
    }
    let unreadable = std::mem::take(&mut walker.found.unreadable);
    let links_not_followed = std::mem::take(&mut walker.found.links_not_followed);
    if found.is_empty() {
        return Err(BatchError::Usage(nothing_found(&unreadable)));
    }
    found.extend(
        unreadable
            .into_iter()
            .map(|(path, why)| (path, defaults.clone(), Some(why))),
    );
    let absolutes: Vec<PathBuf> = found.iter().map(|(p, _, _)| absolute(p)).collect();
    let root = crate::io::common_folder(&absolutes);
    let mut records: Vec<(FileId, Input)> = found
        .into_iter()
        .zip(absolutes)
        .map(|((path, options, unreadable), abs)| {
            let key = relative_key(&abs, &root);
            let id = FileId::of(&path);
            let input = Input {
                path,
                key,
                options,
                unreadable,
            };
            (id, input)
        })
        .collect();
    records.sort_by(|a, b| a.1.key.cmp(&b.1.key));
    let mut first: HashMap<FileId, usize> = HashMap::new();
    let mut unique: Vec<Input> = Vec::with_capacity(records.len());
    for (id, input) in records {
        match first.get(&id) {
            Some(&at) if unique[at].options != input.options => {
                return Err(BatchError::Usage(format!(
                    "{} and {}: the same file, given twice with different options",
                    unique[at].key, input.key
                )));
            }
            Some(_) => {}
            None => {
                first.insert(id, unique.len());
                unique.push(input);
            }
        }
    }
    Ok(Collected {
        inputs: unique,
        links_not_followed,
    })
}

/// What [`collect_inputs`] found: the records, and the symlinks it did not enter.
#[derive(Debug)]
pub struct Collected {
    pub inputs: Vec<Input>,
    /// Symlinks to the folder that holds them or to one above it (see
    /// [`links_not_followed_note`]).
    pub links_not_followed: Vec<PathBuf>,
}

/// What a walk of the inputs found.
#[derive(Debug, Default)]
pub struct Found {
    /// Record files, each once (by device and inode), folders in name order.
    pub files: Vec<PathBuf>,
    /// Folders (or entries) under the inputs that could not be read, with why.
    pub unreadable: Vec<(PathBuf, String)>,
    /// Symlinks to the folder that holds them or to one above it, not entered: they
    /// would walk that folder again or lead out of the inputs (`up -> ..` walks the
    /// whole tree around them, output folders included).
    pub links_not_followed: Vec<PathBuf>,
}

/// The one line that says which symlinks the walk did not enter, if any.
pub fn links_not_followed_note(links: &[PathBuf]) -> Option<String> {
    const SHOWN: usize = 3;
    if links.is_empty() {
        return None;
    }
    let mut named: Vec<String> = links
        .iter()
        .take(SHOWN)
        .map(|link| match fs::read_link(link) {
            Ok(target) => format!("{} -> {}", link.display(), target.display()),
            Err(_) => link.display().to_string(),
        })
        .collect();
    if links.len() > SHOWN {
        named.push(format!("and {} more", links.len() - SHOWN));
    }
    Some(format!(
        "not followed: {} symlink(s) to the folder that holds them or to one above it, \
         which would walk it again or leave the inputs: {}",
        links.len(),
        named.join(", ")
    ))
}

/// The record files of `inputs`: files as given, folders searched recursively (hidden
/// entries and `exclude`, an output folder, skipped; symlinks followed, no folder
/// entered twice and no file counted twice, by device and inode, no symlink to the
/// folder that holds it or to one above it entered), each folder's in name order; the
/// folders under them that could not be read, and the symlinks not entered.
pub fn record_files(inputs: &[PathBuf], exclude: Option<&Path>) -> Result<Found, BatchError> {
    let mut walker = Walker::new(exclude);
    for input in inputs {
        if walker.input_metadata(input)?.is_dir() {
            walker.dir(input);
        } else {
            walker.file(input);
        }
    }
    Ok(walker.found)
}

/// The message when the inputs hold no record.
fn nothing_found(unreadable: &[(PathBuf, String)]) -> String {
    let mut message =
        "no records found in the inputs (.mcap, .wav or .csv files, or a manifest)".to_string();
    for (path, why) in unreadable {
        message += &format!("; {} cannot be read: {why}", path.display());
    }
    message
}

/// A walk over folders that enters each folder once and lists each file once.
struct Walker {
    exclude: Option<FileId>,
    seen: HashSet<FileId>,
    found: Found,
}

impl Walker {
    fn new(exclude: Option<&Path>) -> Walker {
        Walker {
            exclude: exclude.filter(|e| e.exists()).map(FileId::of),
            seen: HashSet::new(),
            found: Found::default(),
        }
    }

    /// An input given on the command line: it must exist, and be a folder or a regular
    /// file (a FIFO or a device would be read for ever).
    fn input_metadata(&self, input: &Path) -> Result<fs::Metadata, BatchError> {
        let metadata = fs::metadata(input)
            .map_err(|e| BatchError::Usage(format!("{}: {e}", input.display())))?;
        if !(metadata.is_dir() || metadata.is_file()) {
            return Err(BatchError::Usage(format!(
                "{}: not a regular file (a FIFO, device or socket)",
                input.display()
            )));
        }
        Ok(metadata)
    }

    fn file(&mut self, path: &Path) {
        if self.seen.insert(FileId::of(path)) {
            self.found.files.push(path.to_path_buf());
        }
    }

    /// Walks `dir` depth first, its entries in name order (a path is at most a few
    /// thousand bytes long, so the recursion is bounded).
    fn dir(&mut self, dir: &Path) {
        let id = FileId::of(dir);
        if self.exclude.as_ref() == Some(&id) || !self.seen.insert(id) {
            return; // the output folder, or a folder already walked (a loop)
        }
        let entries = match fs::read_dir(dir) {
            Ok(entries) => entries,
            Err(e) => {
                self.found
                    .unreadable
                    .push((dir.to_path_buf(), e.to_string()));
                return;
            }
        };
        let mut paths = Vec::new();
        for entry in entries {
            match entry {
                Ok(entry) => paths.push(entry.path()),
                Err(e) => self
                    .found
                    .unreadable
                    .push((dir.to_path_buf(), e.to_string())),
            }
        }
        paths.retain(|p| {
            !p.file_name()
                .is_some_and(|n| n.to_string_lossy().starts_with('.'))
        });
        paths.sort();
        let here = fs::canonicalize(dir).ok();
        for path in paths {
            let is_record = RecordFormat::from_path(&path).is_some();
            match fs::metadata(&path) {
                Ok(m) if m.is_dir() && leads_up(&path, here.as_deref()) => {
                    self.found.links_not_followed.push(path)
                }
                Ok(m) if m.is_dir() => self.dir(&path),
                Ok(m) if is_record && !m.is_file() => self
                    .found
                    .unreadable
                    .push((path, "not a regular file (a FIFO, device or socket)".into())),
                Ok(_) if is_record => self.file(&path),
                Err(e) if is_record => self.found.unreadable.push((path, e.to_string())),
                _ => {} // not a record, or a broken link to something that is none
            }
        }
    }
}

/// Whether `path` is a symlink to `here` (the folder that holds it, canonical) or to
/// a folder above it.
fn leads_up(path: &Path, here: Option<&Path>) -> bool {
    let is_link = fs::symlink_metadata(path).is_ok_and(|m| m.file_type().is_symlink());
    is_link && here.is_some_and(|here| fs::canonicalize(path).is_ok_and(|to| here.starts_with(to)))
}

/// Reads a manifest: a CSV with a header; `path` (required, relative to the manifest's
/// folder), and optionally `map` (`SENSOR=CHANNEL` pairs separated by `;`), `channels`
/// (WAV channel names separated by `;`), `full_scale_g`, `start_time_s`. Blank lines
/// and lines starting with `#` are skipped; an empty cell keeps the default.
pub fn read_manifest(
    path: &Path,
    defaults: &RecordOptions,
) -> Result<Vec<(PathBuf, RecordOptions)>, BatchError> {
    let text = fs::read_to_string(path)
        .map_err(|e| BatchError::Usage(format!("{}: {e}", path.display())))?;
    let base = path.parent().unwrap_or_else(|| Path::new(""));
    let problem = |line: usize, message: String| {
        BatchError::Usage(format!("{}: line {line}: {message}", path.display()))
    };
    let mut lines = Reader::new(text.as_bytes()).skip_comments();
    let next = |lines: &mut Reader<&[u8]>| -> Result<Option<(usize, Vec<String>)>, BatchError> {
        let row = lines
            .next_row()
            .map_err(|e| BatchError::Usage(format!("{}: {e}", path.display())))?;
        Ok(row.map(|r| (r.line, r.iter().map(String::from).collect())))
    };
    let Some((_, header)) = next(&mut lines)? else {
        return Err(problem(1, "empty manifest".into()));
    };
    let columns: Vec<String> = header.iter().map(|c| c.to_ascii_lowercase()).collect();
    const KNOWN: [&str; 5] = ["path", "map", "channels", "full_scale_g", "start_time_s"];
    if let Some(unknown) = columns.iter().find(|c| !KNOWN.contains(&c.as_str())) {
        return Err(problem(
            1,
            format!("unknown column `{unknown}` (known: {})", KNOWN.join(", ")),
        ));
    }
    let mut rows = Vec::new();
    while let Some((number, fields)) = next(&mut lines)? {
        if fields.len() > columns.len() {
            return Err(problem(
                number,
                format!("{} fields, the header has {}", fields.len(), columns.len()),
            ));
        }
        let mut options = defaults.clone();
        let mut record = None;
        for (column, value) in columns.iter().zip(&fields) {
            let value = value.trim();
            if value.is_empty() {
                continue;
            }
            match column.as_str() {
                "path" => record = Some(base.join(value)),
                "map" => {
                    for (sensor, channel) in parse_map(value).map_err(|m| problem(number, m))? {
                        options.map.insert(sensor, channel);
                    }
                }
                "channels" => {
                    options.channels = value
                        .split(';')
                        .map(|s| s.trim().to_string())
                        .filter(|s| !s.is_empty())
                        .collect();
                }
                "full_scale_g" => {
                    let fs = value
                        .parse::<f64>()
                        .ok()
                        .filter(|v| v.is_finite() && *v > 0.0)
                        .ok_or_else(|| {
                            problem(
                                number,
                                format!("full_scale_g `{value}`: not a positive number"),
                            )
                        })?;
                    options.full_scale_g = Some(fs);
                }
                "start_time_s" => {
                    options.start_time_ns = parse_seconds_ns(value).ok_or_else(|| {
                        problem(
                            number,
                            format!("start_time_s `{value}`: not a time in seconds"),
                        )
                    })?;
                }
                _ => unreachable!("columns are checked against KNOWN"),
            }
        }
        let record = record.ok_or_else(|| problem(number, "no path".into()))?;
        rows.push((record, options));
    }
    Ok(rows)
}

/// `SENSOR=CHANNEL` pairs separated by `;`, `,` or white space.
pub fn parse_map(text: &str) -> Result<Vec<(String, String)>, String> {
    text.split([';', ',', ' ', '\t'])
        .map(str::trim)
        .filter(|s| !s.is_empty())
        .map(|pair| match pair.split_once('=') {
            Some((sensor, channel)) if !sensor.trim().is_empty() && !channel.trim().is_empty() => {
                Ok((sensor.trim().to_string(), channel.trim().to_string()))
            }
            _ => Err(format!(
                "channel map `{pair}`: write SENSOR=CHANNEL, e.g. ch11=/telemetry/a11"
            )),
        })
        .collect()
}

fn relative_key(file: &Path, root: &Path) -> String {
    let relative = file.strip_prefix(root).unwrap_or(file);
    relative
        .components()
        .map(|c| c.as_os_str().to_string_lossy().into_owned())
        .collect::<Vec<_>>()
        .join("/")
}

/// Parses `K/N` (1 ≤ K ≤ N).
pub fn parse_shard(text: &str) -> Result<(usize, usize), BatchError> {
    let parsed = text.split_once('/').and_then(|(k, n)| {
        Some((
            k.trim().parse::<usize>().ok()?,
            n.trim().parse::<usize>().ok()?,
        ))
    });
    match parsed {
        Some((k, n)) if k >= 1 && k <= n => Ok((k, n)),
        _ => Err(BatchError::Usage(format!(
            "--shard `{text}`: give K/N with 1 ≤ K ≤ N, e.g. 2/8"
        ))),
    }
}

/// The shard (1-based) a record belongs to among `count`: from the SHA-256 of its key,
/// so that a record stays in its shard however the other inputs change.
pub fn shard_of(key: &str, count: usize) -> usize {
    let digest = Sha256::digest(key.as_bytes());
    let mut head = [0u8; 8];
    head.copy_from_slice(&digest[..8]);
    (u64::from_be_bytes(head) % count as u64) as usize + 1
}

/// The records of shard `index` of `count`.
pub fn select_shard(inputs: &[Input], index: usize, count: usize) -> Vec<Input> {
    inputs
        .iter()
        .filter(|i| shard_of(&i.key, count) == index)
        .cloned()
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn keys_are_relative_to_the_common_root() {
        let files = [
            PathBuf::from("/data/a/x.mcap"),
            PathBuf::from("/data/b/y.mcap"),
        ];
        let root = crate::io::common_folder(&files);
        assert_eq!(root, PathBuf::from("/data"));
        assert_eq!(relative_key(&files[0], &root), "a/x.mcap");
        let single = [PathBuf::from("/data/a/x.mcap")];
        assert_eq!(
            relative_key(&single[0], &crate::io::common_folder(&single)),
            "x.mcap"
        );
        assert_eq!(absolute(Path::new("/a/./b/../c")), PathBuf::from("/a/c"));
    }

    #[test]
    fn csv_fields_and_maps() {
        assert_eq!(
            parse_map("ch11=/x/a; ch12=/x/b").unwrap(),
            [
                ("ch11".to_string(), "/x/a".to_string()),
                ("ch12".to_string(), "/x/b".to_string())
            ]
        );
        assert!(parse_map("ch11").is_err());
    }

    #[test]
    fn shards_partition() {
        assert_eq!(parse_shard("2/3").unwrap(), (2, 3));
        assert!(parse_shard("0/3").is_err() && parse_shard("4/3").is_err());
        for n in 1..5 {
            for key in ["a", "b/c.mcap", "z"] {
                let s = shard_of(key, n);
                assert!((1..=n).contains(&s));
            }
        }
    }
}
