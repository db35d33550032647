//! Flight records: MCAP logs, WAV tape tracks, CSV tables and universal files (UFF
//! dataset 58, [`uff`]) of accelerometer channels,
//! their problems, and their conversion to joint angular acceleration.
//!
//! A [`FlightRecord`] is what a file holds once decoded: channels of samples (in g for
//! accelerometers) with integer time stamps in nanoseconds, the `flight` metadata, and the
//! problems found on the way (gaps, duplicate or non-monotonic time stamps, non-finite or
//! saturated samples, a truncated file). Problems are listed, not hidden: a truncated file
//! keeps the data read before the damage and is marked [`FlightRecord::partial`]; a problem
//! that would make a conversion dishonest (a gap, NaN, a duplicate or non-monotonic time)
//! makes [`convert::joint_accelerations`] refuse the channel, naming it and the time.
//!
//! Reading is liberal (any MCAP writer's `beco.Sample`/`beco.Block` JSON messages,
//! messages out of order, channels without metadata, WAV of any PCM depth, CSV with any
//! column order after `time_s`); writing is strict and standard (see [`mcap_write`]).

pub mod convert;
pub mod csv;
mod json;
mod mcap_bounds;
pub mod mcap_read;
pub mod mcap_write;
pub mod uff;
pub mod wav;

use std::collections::BTreeMap;
use std::fmt;
use std::path::Path;

pub use convert::{joint_accelerations, spring_torque, JointSeries, SpringSeries};
pub use mcap_write::{ChannelId, McapWriter, SampleTimes};

/// Schema name of one-sample-per-message channels: `{"value": x}`, time = `log_time`.
pub const SAMPLE_SCHEMA: &str = "beco.Sample";
/// Schema name of block channels: `{"start_time_ns", "sample_rate_hz", "values"}`.
pub const BLOCK_SCHEMA: &str = "beco.Block";
/// Name of the MCAP metadata record that describes the flight.
pub const FLIGHT_METADATA_NAME: &str = "flight";

/// Nanoseconds per second.
pub const NS_PER_S: i64 = 1_000_000_000;

/// Something wrong with a record, a channel or a conversion. Every variant names the file;
/// those about a channel name it and, where there is one, the time.
#[derive(Debug, thiserror::Error)]
pub enum FlightError {
    #[error("{file}: {source}")]
    Io {
        file: String,
        #[source]
        source: std::io::Error,
    },
    /// The file is not what it claims to be, or a part of it cannot be decoded.
    #[error("{file}: {place}: {problem}")]
    Malformed {
        file: String,
        place: String,
        problem: String,
    },
    /// A channel that cannot be used as asked.
    #[error("{file}: channel {channel}{}: {problem}", at_time(*time_ns))]
    Channel {
        file: String,
        channel: String,
        time_ns: Option<i64>,
        problem: String,
    },
    /// The record has no channel for a sensor of the spec.
    #[error("{file}: no channel for sensor {sensor} (topic {topic}); the record has: {available}")]
    MissingChannel {
        file: String,
        sensor: String,
        topic: String,
        available: String,
    },
    /// The spec declares no sensors (for a joint, or at all).
    #[error("{spec}: {problem}")]
    NoSensors { spec: String, problem: String },
    /// An output that cannot be written as asked (its data do not fit the format).
    #[error("{file}: {problem}")]
    Write { file: String, problem: String },
    /// An output that cannot be written (the file system refused it).
    #[error(transparent)]
    Output(#[from] crate::io::OutputError),
}

impl FlightError {
    pub(crate) fn io(file: impl AsRef<Path>, source: std::io::Error) -> Self {
        FlightError::Io {
            file: file.as_ref().display().to_string(),
            source,
        }
    }

    pub(crate) fn malformed(
        file: impl AsRef<Path>,
        place: impl Into<String>,
        problem: impl fmt::Display,
    ) -> Self {
        FlightError::Malformed {
            file: file.as_ref().display().to_string(),
            place: place.into(),
            problem: problem.to_string(),
        }
    }
}

fn at_time(time_ns: Option<i64>) -> String {
    time_ns.map_or_else(String::new, |t| format!(" at {}", format_time_ns(t)))
}

/// `12.345678901 s` from integer nanoseconds, exactly.
pub fn format_time_ns(time_ns: i64) -> String {
    format!("{} s", format_seconds(time_ns))
}

/// Decimal seconds from integer nanoseconds, exact to the nanosecond: `-0.000000500`.
pub fn format_seconds(time_ns: i64) -> String {
    Seconds(time_ns).to_string()
}

/// Integer nanoseconds that display as [`format_seconds`] writes them, without
/// allocating: a CSV's time column writes one per row.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Seconds(pub i64);

impl std::fmt::Display for Seconds {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        // The longest, i64::MIN: "-9223372036.854775808", 21 bytes.
        let mut text = [0u8; 24];
        let mut at = text.len();
        let mut put = |byte: u8| {
            at -= 1;
            text[at] = byte;
        };
        let ns = NS_PER_S as u64;
        let (mut whole, mut fraction) = (self.0.unsigned_abs() / ns, self.0.unsigned_abs() % ns);
        for _ in 0..9 {
            put(b'0' + (fraction % 10) as u8);
            fraction /= 10;
        }
        put(b'.');
        loop {
            put(b'0' + (whole % 10) as u8);
            whole /= 10;
            if whole == 0 {
                break;
            }
        }
        if self.0 < 0 {
            put(b'-');
        }
        f.write_str(std::str::from_utf8(&text[at..]).unwrap_or_default())
    }
}

/// What the `flight` metadata record says. Keys: `vehicle`, `flight`, `event`,
/// `event_time_ns` (the event's log time); other keys are kept in `extra`.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct FlightMetadata {
    pub vehicle: Option<String>,
    pub flight: Option<String>,
    pub event: Option<String>,
    pub event_time_ns: Option<i64>,
    pub extra: BTreeMap<String, String>,
}

impl FlightMetadata {
    /// From the key/value map of an MCAP metadata record (unparseable times kept in `extra`).
    pub fn from_map(map: &BTreeMap<String, String>) -> Self {
        let mut flight = FlightMetadata::default();
        for (key, value) in map {
            match key.as_str() {
                "vehicle" => flight.vehicle = Some(value.clone()),
                "flight" => flight.flight = Some(value.clone()),
                "event" => flight.event = Some(value.clone()),
                "event_time_ns" if value.trim().parse::<i64>().is_ok() => {
                    flight.event_time_ns = value.trim().parse().ok();
                }
                _ => {
                    flight.extra.insert(key.clone(), value.clone());
                }
            }
        }
        flight
    }

    /// The key/value map written to an MCAP metadata record.
    pub fn to_map(&self) -> BTreeMap<String, String> {
        let mut map = self.extra.clone();
        let known = [
            ("vehicle", self.vehicle.clone()),
            ("flight", self.flight.clone()),
            ("event", self.event.clone()),
            ("event_time_ns", self.event_time_ns.map(|t| t.to_string())),
        ];
        for (key, value) in known {
            if let Some(value) = value {
                map.insert(key.to_string(), value);
            }
        }
        map
    }
}

/// The file format a record was read from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RecordFormat {
    Mcap,
    Wav,
    Csv,
    /// Arrays given by a caller ([`FlightRecord::from_channels`]), not a file.
    Memory,
    /// Universal File Format dataset 58 / 58b (`.uff`, `.unv`).
    Uff,
}

impl RecordFormat {
    /// From a file name's extension (`.mcap`, `.wav`, `.csv`, `.uff` or `.unv`, any case).
    pub fn from_path(path: &Path) -> Option<Self> {
        let ext = path.extension()?.to_string_lossy().to_ascii_lowercase();
        match ext.as_str() {
            "mcap" => Some(RecordFormat::Mcap),
            "wav" => Some(RecordFormat::Wav),
            "csv" => Some(RecordFormat::Csv),
            "uff" | "unv" => Some(RecordFormat::Uff),
            _ => None,
        }
    }

    pub fn name(self) -> &'static str {
        match self {
            RecordFormat::Mcap => "mcap",
            RecordFormat::Wav => "wav",
            RecordFormat::Csv => "csv",
            RecordFormat::Memory => "memory",
            RecordFormat::Uff => "uff",
        }
    }
}

/// One channel of samples.
#[derive(Debug, Clone, PartialEq)]
pub struct Channel {
    /// The name sensors are matched by: the MCAP topic, the CSV column, the WAV channel name.
    pub name: String,
    /// The MCAP topic, if the record is MCAP.
    pub topic: Option<String>,
    /// The unit from the channel metadata (`g` for accelerometers), if the file says.
    pub unit: Option<String>,
    /// Where the samples came from: `beco.Sample`, `beco.Block`, `wav float32`, `csv`, ...
    pub schema: String,
    /// The rate a `beco.Block` or WAV declares; `None` where only time stamps are known.
    pub declared_rate_hz: Option<f64>,
    /// Sample times in ns (MCAP log time; WAV start time + i/rate; CSV `time_s`), sorted.
    pub times_ns: Vec<i64>,
    /// Sample values in the channel's unit.
    pub values: Vec<f64>,
}

impl Channel {
    /// An empty channel.
    pub fn new(name: impl Into<String>, schema: impl Into<String>) -> Self {
        Channel {
            name: name.into(),
            topic: None,
            unit: None,
            schema: schema.into(),
            declared_rate_hz: None,
            times_ns: Vec::new(),
            values: Vec::new(),
        }
    }

    pub fn len(&self) -> usize {
        self.values.len()
    }

    pub fn is_empty(&self) -> bool {
        self.values.is_empty()
    }

    /// The declared rate, or else the rate of the median sample interval.
    pub fn sample_rate_hz(&self) -> Option<f64> {
        self.declared_rate_hz
            .or_else(|| median_interval_ns(&self.times_ns).map(|dt| 1e9 / dt as f64))
    }

    /// Whether this channel stands for `sensor`: its topic or its name matches.
    pub fn matches(&self, sensor: &crate::model::Sensor) -> bool {
        self.topic.as_deref() == Some(sensor.topic.as_str())
            || self.name == sensor.topic
            || self.name == sensor.name
    }

    pub fn start_ns(&self) -> Option<i64> {
        self.times_ns.first().copied()
    }

    pub fn end_ns(&self) -> Option<i64> {
        self.times_ns.last().copied()
    }
}

/// The median of the positive intervals between successive time stamps.
///
/// Uniformly sampled times (the usual record) have one interval for more than half of
/// them; that value is then the median, found by counting in one pass with no copy. Only
/// other times are copied and partly sorted.
pub fn median_interval_ns(times_ns: &[i64]) -> Option<i64> {
    let intervals = || {
        times_ns
            .iter()
            .zip(&times_ns[1.min(times_ns.len())..])
            .map(|(a, b)| b - a)
    };
    let first = intervals().find(|&dt| dt > 0)?;
    let (positive, equal) = intervals().fold((0usize, 0usize), |(p, e), dt| {
        (p + usize::from(dt > 0), e + usize::from(dt == first))
    });
    if equal > positive / 2 {
        // A value that fills more than half of a sorted list fills its middle.
        return Some(first);
    }
    let mut positives: Vec<i64> = intervals().filter(|&dt| dt > 0).collect();
    let middle = positives.len() / 2;
    Some(*positives.select_nth_unstable(middle).1)
}

/// A channel of the file that is not a `beco` sample channel (other schema or encoding).
#[derive(Debug, Clone, PartialEq)]
pub struct OtherChannel {
    pub topic: String,
    pub schema: Option<String>,
    pub message_encoding: String,
    pub metadata: BTreeMap<String, String>,
    pub message_count: u64,
}

/// An attachment of an MCAP record (its content is not kept, except the spec's text).
#[derive(Debug, Clone, PartialEq)]
pub struct AttachmentInfo {
    pub name: String,
    pub media_type: String,
    pub log_time_ns: u64,
    pub create_time_ns: u64,
    pub size_bytes: u64,
}

/// A named metadata record of an MCAP file.
#[derive(Debug, Clone, PartialEq)]
pub struct MetadataRecord {
    pub name: String,
    pub metadata: BTreeMap<String, String>,
}

/// The kind of a problem; see [`ProblemKind::blocks_conversion`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ProblemKind {
    /// The file ends before its end: what came before is kept.
    Truncated,
    /// Samples missing: an interval much longer than the channel's usual one.
    Gap,
    /// Two samples at the same time.
    DuplicateTime,
    /// A time stamp earlier than the one before it (in a format where order is the time base).
    NonMonotonicTime,
    /// NaN or infinite samples.
    NonFinite,
    /// Samples at the channel's full scale (clipped).
    Saturated,
    /// MCAP messages out of log-time order in the file (sorted on reading: a note).
    Reordered,
    /// A channel that is not a `beco` sample channel, or an unreadable message of one.
    Skipped,
}

impl ProblemKind {
    /// Whether a channel with this problem must not be converted (the result would be
    /// silently wrong); the others are reported with the result.
    pub fn blocks_conversion(self) -> bool {
        matches!(
            self,
            ProblemKind::Gap
                | ProblemKind::DuplicateTime
                | ProblemKind::NonMonotonicTime
                | ProblemKind::NonFinite
        )
    }

    pub fn name(self) -> &'static str {
        match self {
            ProblemKind::Truncated => "truncated",
            ProblemKind::Gap => "gap",
            ProblemKind::DuplicateTime => "duplicate time",
            ProblemKind::NonMonotonicTime => "non-monotonic time",
            ProblemKind::NonFinite => "non-finite samples",
            ProblemKind::Saturated => "saturated samples",
            ProblemKind::Reordered => "reordered",
            ProblemKind::Skipped => "skipped",
        }
    }
}

/// A problem of a record: what, on which channel, at what time.
#[derive(Debug, Clone, PartialEq)]
pub struct Problem {
    pub kind: ProblemKind,
    pub channel: Option<String>,
    /// The (first) time it happens, in ns on the record's clock.
    pub time_ns: Option<i64>,
    pub message: String,
}

impl fmt::Display for Problem {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}", self.kind.name())?;
        if let Some(channel) = &self.channel {
            write!(f, ", channel {channel}")?;
        }
        if let Some(time_ns) = self.time_ns {
            write!(f, ", at {}", format_time_ns(time_ns))?;
        }
        write!(f, ": {}", self.message)
    }
}

/// A decoded flight record.
#[derive(Debug, Clone, PartialEq)]
pub struct FlightRecord {
    /// The file it was read from.
    pub source: String,
    pub format: RecordFormat,
    pub flight: FlightMetadata,
    pub channels: Vec<Channel>,
    pub other_channels: Vec<OtherChannel>,
    pub metadata: Vec<MetadataRecord>,
    pub attachments: Vec<AttachmentInfo>,
    /// The text of an attached model spec (`spec.toml`), if any.
    pub spec_text: Option<String>,
    pub problems: Vec<Problem>,
    /// The file was damaged (truncated): only the data before the damage is here.
    pub partial: bool,
    /// How the file was read: MCAP `indexed` (from the summary's chunk indexes) or
    /// `linear`; WAV and CSV `streamed`.
    pub read_mode: &'static str,
}

impl FlightRecord {
    pub(crate) fn new(source: &Path, format: RecordFormat) -> Self {
        FlightRecord {
            source: source.display().to_string(),
            format,
            flight: FlightMetadata::default(),
            channels: Vec::new(),
            other_channels: Vec::new(),
            metadata: Vec::new(),
            attachments: Vec::new(),
            spec_text: None,
            problems: Vec::new(),
            partial: false,
            read_mode: "linear",
        }
    }

    /// A record of `channels` that came from no file (arrays from a caller, a
    /// simulation), named `source` in messages, with its channels checked as a read
    /// record's are ([`check_channels`]).
    pub fn from_channels(
        source: &str,
        flight: FlightMetadata,
        channels: Vec<Channel>,
        full_scale_g: Option<f64>,
    ) -> FlightRecord {
        let mut record = FlightRecord::new(Path::new(source), RecordFormat::Memory);
        record.flight = flight;
        record.channels = channels;
        record.read_mode = "memory";
        check_channels(&mut record, full_scale_g);
        record
    }

    pub fn channel(&self, name: &str) -> Option<&Channel> {
        self.channels
            .iter()
            .find(|c| c.name == name || c.topic.as_deref() == Some(name))
    }

    /// The first sample time over all channels (the origin of `time_s` in CSV output).
    pub fn start_ns(&self) -> Option<i64> {
        self.channels.iter().filter_map(Channel::start_ns).min()
    }

    pub fn end_ns(&self) -> Option<i64> {
        self.channels.iter().filter_map(Channel::end_ns).max()
    }

    /// The problems of one channel.
    pub fn channel_problems<'a>(&'a self, name: &'a str) -> impl Iterator<Item = &'a Problem> {
        self.problems
            .iter()
            .filter(move |p| p.channel.as_deref() == Some(name))
    }
}

/// How to read a record whose file does not say everything (WAV, CSV).
#[derive(Debug, Clone, Default)]
pub struct ReadOptions {
    /// WAV channel names, in file order (from the user or the spec's sensors).
    pub channel_names: Vec<String>,
    /// Full scale in g: WAV integer PCM is scaled to it; any sample at or beyond it is
    /// reported as saturated.
    pub full_scale_g: Option<f64>,
    /// WAV start time, in ns.
    pub start_time_ns: i64,
    /// Names of a universal file's time histories, in file order, in place of their ID
    /// line 1 (see [`uff`]).
    pub dataset_names: Vec<String>,
}

impl ReadOptions {
    /// The options for records of `model`'s sensors: WAV channels named by the spec's
    /// `[[sensors]]`, in order (what `deconvolve`, `qualify`, `batch` and `srs` assume
    /// without `--channels`).
    pub fn for_sensors(model: &crate::model::Model) -> ReadOptions {
        ReadOptions {
            channel_names: model.sensors().iter().map(|s| s.name.clone()).collect(),
            ..ReadOptions::default()
        }
    }
}

/// Reads a record by its extension (`.mcap`, `.wav`, `.csv`, `.uff`/`.unv`) and checks
/// its channels.
pub fn read_record(path: &Path, options: &ReadOptions) -> Result<FlightRecord, FlightError> {
    // The name is checked first: a file beco cannot read is refused for what it is,
    // whether or not it exists.
    type Reader = fn(&Path, &ReadOptions) -> Result<FlightRecord, FlightError>;
    let read: Reader = match RecordFormat::from_path(path) {
        Some(RecordFormat::Mcap) => |path, _| mcap_read::read_mcap(path),
        Some(RecordFormat::Wav) => wav::read_wav,
        Some(RecordFormat::Csv) => |path, _| csv::read_csv(path),
        Some(RecordFormat::Uff) => uff::read_uff_record,
        // No file name says "memory".
        Some(RecordFormat::Memory) | None => {
            return Err(FlightError::malformed(
                path,
                "file name",
                "unknown record format: expected .mcap, .wav, .csv, .uff or .unv",
            ))
        }
    };
    let metadata = std::fs::metadata(path).map_err(|e| FlightError::io(path, e))?;
    if !metadata.is_file() {
        // A FIFO or a device would be read for ever (or block), a folder not at all.
        return Err(FlightError::malformed(
            path,
            "file",
            "not a regular file (a folder, FIFO, device or socket)",
        ));
    }
    let mut record = read(path, options)?;
    let full_scale_g = options
        .full_scale_g
        .filter(|_| !wav::is_integer_pcm(&record));
    check_channels(&mut record, full_scale_g);
    Ok(record)
}

/// Interval ratio beyond which a pause between samples counts as a gap.
const GAP_FACTOR: f64 = 1.5;
/// Consecutive samples at the extreme value that count as clipping.
const SATURATION_RUN: usize = 3;

/// Adds the problems of each channel: non-finite samples, duplicate and non-monotonic time
/// stamps, gaps, and saturation (samples at or beyond `full_scale_g`, or a run of
/// three or more samples at the extreme value of a channel that otherwise varies,
/// the mark of a clipped signal).
pub fn check_channels(record: &mut FlightRecord, full_scale_g: Option<f64>) {
    let mut problems = Vec::new();
    for channel in &record.channels {
        check_times(channel, &mut problems);
        check_values(channel, full_scale_g, &mut problems);
    }
    record.problems.extend(problems);
}

fn problem(kind: ProblemKind, channel: &Channel, time_ns: i64, message: String) -> Problem {
    Problem {
        kind,
        channel: Some(channel.name.clone()),
        time_ns: Some(time_ns),
        message,
    }
}

fn check_times(channel: &Channel, problems: &mut Vec<Problem>) {
    let times = &channel.times_ns;
    let steps = || times.iter().zip(&times[1.min(times.len())..]);
    // Counted in one pass; the first place looked for only where there is one.
    let (earlier, same) = steps().fold((0usize, 0usize), |(e, s), (a, b)| {
        (e + usize::from(b < a), s + usize::from(b == a))
    });
    let first_time = |predicate: fn(i64, i64) -> bool| {
        let (_, b) = steps().find(|(a, b)| predicate(**a, **b)).expect("counted");
        *b
    };
    if earlier > 0 {
        let message = format!("{earlier} time stamp(s) earlier than the one before");
        let t = first_time(|a, b| b < a);
        problems.push(problem(ProblemKind::NonMonotonicTime, channel, t, message));
    }
    if same > 0 {
        let message = format!("{same} sample(s) at the same time as the one before");
        let t = first_time(|a, b| b == a);
        problems.push(problem(ProblemKind::DuplicateTime, channel, t, message));
    }
    let Some(dt_ns) = median_interval_ns(times) else {
        return;
    };
    let limit = (dt_ns as f64 * GAP_FACTOR) as i64;
    let gaps = steps().filter(|(a, b)| *b - *a > limit).count();
    if gaps > 0 {
        let (start, end) = steps().find(|(a, b)| *b - *a > limit).expect("a gap");
        let missing_s = (end - start) as f64 / 1e9;
        let message = format!(
            "{gaps} gap(s); the first lasts {missing_s:.6} s (usual interval {:.6} s), from {}",
            dt_ns as f64 / 1e9,
            format_time_ns(*start),
        );
        problems.push(problem(ProblemKind::Gap, channel, *start, message));
    }
}

fn check_values(channel: &Channel, full_scale_g: Option<f64>, problems: &mut Vec<Problem>) {
    let count = channel.values.iter().filter(|v| !v.is_finite()).count();
    if count > 0 {
        let i = channel
            .values
            .iter()
            .position(|v| !v.is_finite())
            .expect("one");
        let message = format!("{count} NaN or infinite sample(s)");
        problems.push(problem(
            ProblemKind::NonFinite,
            channel,
            channel.times_ns[i],
            message,
        ));
    }
    if channel.schema.starts_with("wav pcm") {
        return; // judged by the PCM rails on reading
    }
    if channel.unit.as_deref().is_some_and(|unit| unit != "g") {
        // Only accelerometer channels (unit g, or unknown) go through a converter that
        // clips; a derived torque that settles at its extreme is not saturated.
        return;
    }
    if let Some((i, count, why)) = saturation(&channel.values, full_scale_g) {
        let message = format!("{count} sample(s) {why}");
        problems.push(problem(
            ProblemKind::Saturated,
            channel,
            channel.times_ns[i],
            message,
        ));
    }
}

/// The first saturated sample, how many there are, and why they count as saturated.
fn saturation(values: &[f64], full_scale_g: Option<f64>) -> Option<(usize, usize, String)> {
    if let Some(full_scale) = full_scale_g {
        let over = |v: &&f64| v.abs() >= full_scale;
        if let Some(first) = values.iter().position(|v| over(&v)) {
            let count = values.iter().filter(over).count();
            return Some((
                first,
                count,
                format!("at or beyond the full scale {full_scale} g"),
            ));
        }
    }
    // The largest finite |value|, as the largest bit pattern with the sign cleared
    // (finite doubles order as their bits do; infinities and NaN are counted as 0): an
    // integer maximum, which vectorizes.
    const MAGNITUDE: u64 = !(1 << 63);
    let extreme = values
        .iter()
        .map(|v| v.to_bits() & MAGNITUDE)
        .map(|bits| {
            if bits < f64::INFINITY.to_bits() {
                bits
            } else {
                0
            }
        })
        .max()
        .map_or(0.0, f64::from_bits);
    let varies = values.iter().any(|v| v.abs() < 0.5 * extreme);
    if extreme == 0.0 || !varies {
        return None; // a constant signal is not clipped
    }
    let mut first = None;
    let mut count = 0;
    for (start, run) in runs(values, |v| v.abs() == extreme) {
        if run >= SATURATION_RUN {
            first.get_or_insert(start);
            count += run;
        }
    }
    first.map(|i| {
        (
            i,
            count,
            format!("flat at the extreme |value| {extreme} (clipped)"),
        )
    })
}

/// The runs of values that satisfy `flag`: (start, length), in order.
fn runs<'a>(
    values: &'a [f64],
    flag: impl Fn(f64) -> bool + 'a,
) -> impl Iterator<Item = (usize, usize)> + 'a {
    let mut at = 0;
    std::iter::from_fn(move || {
        let start = at + values[at..].iter().position(|&v| flag(v))?;
        let length = values[start..].iter().take_while(|&&v| flag(v)).count();
        at = start + length;
        Some((start, length))
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Oracle: `format!` of the whole seconds and of the nanoseconds padded to nine
    /// digits.
    #[test]
    fn seconds_display_as_format_writes_them() {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let mut times: Vec<i64> = (0..100_000).map(|_| rng.random()).collect();
        times.extend((0..100_000).map(|_| rng.random_range(-10_000_000_000..10_000_000_000)));
        times.extend([
            0,
            1,
            -1,
            500,
            -500,
            999_999_999,
            NS_PER_S,
            -NS_PER_S,
            i64::MIN,
            i64::MAX,
        ]);
        for t in times {
            let sign = if t < 0 { "-" } else { "" };
            let (m, ns) = (t.unsigned_abs(), NS_PER_S as u64);
            let expected = format!("{sign}{}.{:09}", m / ns, m % ns);
            assert_eq!(Seconds(t).to_string(), expected);
            assert_eq!(format_seconds(t), expected);
        }
    }

    fn channel(times_ns: Vec<i64>, values: Vec<f64>) -> FlightRecord {
        let mut record = FlightRecord::new(Path::new("test.csv"), RecordFormat::Csv);
        let mut c = Channel::new("ch12", "csv");
        c.times_ns = times_ns;
        c.values = values;
        record.channels.push(c);
        record
    }

    fn kinds(record: &FlightRecord) -> Vec<ProblemKind> {
        record.problems.iter().map(|p| p.kind).collect()
    }

    #[test]
    fn seconds_are_exact() {
        assert_eq!(format_seconds(1_500_000_001), "1.500000001");
        assert_eq!(format_seconds(-500), "-0.000000500");
    }

    #[test]
    fn finds_gap_duplicate_and_nan_with_times() {
        let mut r = channel(
            vec![0, 10, 20, 20, 60, 70],
            vec![0.1, 0.2, f64::NAN, 0.1, 0.2, 0.1],
        );
        check_channels(&mut r, None);
        assert_eq!(
            kinds(&r),
            [
                ProblemKind::DuplicateTime,
                ProblemKind::Gap,
                ProblemKind::NonFinite
            ]
        );
        assert_eq!(r.problems[1].time_ns, Some(20));
        assert_eq!(r.problems[2].time_ns, Some(20));
    }

    proptest::proptest! {
        /// Oracle: every positive interval sorted, the middle one taken. Times mostly
        /// uniform (where the counting shortcut answers) and not (where it must not).
        #[test]
        fn median_interval_is_the_sorted_middle(
            steps in proptest::collection::vec(proptest::prop_oneof![
                4 => proptest::strategy::Just(100i64),
                1 => -5i64..300,
            ], 0..60),
        ) {
            let times: Vec<i64> = steps.iter().scan(0i64, |t, dt| { *t += dt; Some(*t) }).collect();
            let mut positive: Vec<i64> = times.windows(2).map(|w| w[1] - w[0]).filter(|&d| d > 0).collect();
            positive.sort_unstable();
            let expected = positive.get(positive.len() / 2).copied();
            proptest::prop_assert_eq!(median_interval_ns(&times), expected);
        }
    }

    #[test]
    fn finds_clipping() {
        let mut r = channel(
            (0..8).collect(),
            vec![0.1, 2.0, 2.0, -2.0, 0.5, 0.1, 0.0, 1.0],
        );
        check_channels(&mut r, None);
        assert_eq!(kinds(&r), [ProblemKind::Saturated]);
        assert_eq!(r.problems[0].time_ns, Some(1));
        // The extreme is the largest finite |value|: NaN and infinities are not clipping.
        let mut r = channel(
            (0..8).collect(),
            vec![f64::INFINITY, -3.0, -3.0, 3.0, f64::NAN, 0.1, 0.0, 1.0],
        );
        check_channels(&mut r, None);
        let saturated = r.problems.iter().find(|p| p.kind == ProblemKind::Saturated);
        assert_eq!(saturated.and_then(|p| p.time_ns), Some(1));
        let mut r = channel((0..3).collect(), vec![0.1, 0.9, 0.2]);
        check_channels(&mut r, Some(0.8));
        assert_eq!(r.problems[0].time_ns, Some(1));
    }
}
