//! WAV records (tape tracks): one channel per accelerometer, named in file order by the
//! user or the spec. 32-bit float samples are in g; integer PCM (8 to 32 bits) is scaled by
//! a full scale the user gives: code `c` of a `b`-bit file is `c / 2^(b-1) · full_scale_g`
//! (the usual convention, so the lowest code is exactly −full scale). Integer codes at
//! either rail are reported as saturated. Sample `i` is at
//! `start_time_ns + round(i · 10⁹ / rate)`. The file is streamed (hound's buffered reader);
//! a file that ends inside its data keeps the complete frames before and is partial.

use super::json::extend_block_times_ns;
use super::{
    format_time_ns, Channel, FlightError, FlightRecord, Problem, ProblemKind, ReadOptions,
    RecordFormat,
};
use std::path::Path;

/// Reads a WAV record.
pub fn read_wav(path: &Path, options: &ReadOptions) -> Result<FlightRecord, FlightError> {
    let malformed = |problem: String| FlightError::malformed(path, "WAV header", problem);
    let mut reader = hound::WavReader::open(path).map_err(|e| match e {
        hound::Error::IoError(io) => FlightError::io(path, io),
        other => malformed(other.to_string()),
    })?;
    let spec = reader.spec();
    let count = usize::from(spec.channels);
    if spec.sample_rate == 0 || count == 0 {
        return Err(malformed(format!(
            "{} channels at {} Hz",
            spec.channels, spec.sample_rate
        )));
    }
    if options.channel_names.len() != count {
        let problem = format!(
            "{count} channel(s) in the file, {} name(s) given ({}): give one name per channel, in file order",
            options.channel_names.len(),
            options.channel_names.join(",")
        );
        return Err(FlightError::malformed(path, "channels", problem));
    }
    let scale = sample_scale(path, spec, options.full_scale_g)?;
    let mut record = FlightRecord::new(path, RecordFormat::Wav);
    record.read_mode = "streamed";
    let schema = match spec.sample_format {
        hound::SampleFormat::Float => format!("wav float{}", spec.bits_per_sample),
        hound::SampleFormat::Int => format!("wav pcm{}", spec.bits_per_sample),
    };
    record.channels = options
        .channel_names
        .iter()
        .map(|name| {
            let mut c = Channel::new(name, &schema);
            c.unit = Some("g".into());
            c.declared_rate_hz = Some(f64::from(spec.sample_rate));
            c
        })
        .collect();
    let rails = read_samples(&mut reader, scale, &mut record)?;
    finish(&mut record, spec, options.start_time_ns, rails);
    Ok(record)
}

/// How samples become g.
#[derive(Clone, Copy)]
enum Scale {
    Float,
    /// g per integer code, and the rail codes.
    Int {
        g_per_code: f64,
        min_code: i32,
        max_code: i32,
    },
}

fn sample_scale(
    path: &Path,
    spec: hound::WavSpec,
    full_scale_g: Option<f64>,
) -> Result<Scale, FlightError> {
    match spec.sample_format {
        hound::SampleFormat::Float if spec.bits_per_sample == 32 => Ok(Scale::Float),
        hound::SampleFormat::Float => Err(FlightError::malformed(
            path,
            "WAV header",
            format!(
                "{}-bit float samples (only 32-bit float is read)",
                spec.bits_per_sample
            ),
        )),
        hound::SampleFormat::Int => {
            let full_scale = full_scale_g
                .filter(|fs| fs.is_finite() && *fs > 0.0)
                .ok_or_else(|| {
                    FlightError::malformed(
                        path,
                        "WAV samples",
                        format!(
                            "{}-bit integer PCM needs a positive full scale in g (--full-scale)",
                            spec.bits_per_sample
                        ),
                    )
                })?;
            let half = 2f64.powi(i32::from(spec.bits_per_sample) - 1);
            Ok(Scale::Int {
                g_per_code: full_scale / half,
                min_code: -(half as i64) as i32,
                max_code: (half as i64 - 1) as i32,
            })
        }
    }
}

/// Reads interleaved samples; returns, per channel, the first frame at a rail and the
/// number of rail samples. Stops at the first incomplete frame (a truncated file).
fn read_samples<R: std::io::Read>(
    reader: &mut hound::WavReader<R>,
    scale: Scale,
    record: &mut FlightRecord,
) -> Result<Vec<Option<(usize, usize)>>, FlightError> {
    let count = record.channels.len();
    let mut rails: Vec<Option<(usize, usize)>> = vec![None; count];
    let mut frame = Vec::with_capacity(count);
    let mut truncated = false;
    let mut push = |frame: &[f64], at_rail: &[bool], record: &mut FlightRecord| {
        for (k, channel) in record.channels.iter_mut().enumerate() {
            if at_rail[k] {
                let entry = rails[k].get_or_insert((channel.values.len(), 0));
                entry.1 += 1;
            }
            channel.values.push(frame[k]);
        }
    };
    let mut at_rail = vec![false; count];
    macro_rules! drain {
        ($samples:expr, $convert:expr) => {
            for sample in $samples {
                let Ok(sample) = sample else {
                    truncated = true;
                    break;
                };
                let (value, rail) = $convert(sample);
                at_rail[frame.len()] = rail;
                frame.push(value);
                if frame.len() == count {
                    push(&frame, &at_rail, record);
                    frame.clear();
                }
            }
        };
    }
    match scale {
        Scale::Float => drain!(reader.samples::<f32>(), |s: f32| (f64::from(s), false)),
        Scale::Int {
            g_per_code,
            min_code,
            max_code,
        } => drain!(reader.samples::<i32>(), |s: i32| {
            (f64::from(s) * g_per_code, s <= min_code || s >= max_code)
        }),
    }
    if truncated || !frame.is_empty() {
        record.partial = true;
    }
    Ok(rails)
}

/// Time stamps, the truncation note and the saturation problems.
fn finish(
    record: &mut FlightRecord,
    spec: hound::WavSpec,
    start_time_ns: i64,
    rails: Vec<Option<(usize, usize)>>,
) {
    let rate_hz = f64::from(spec.sample_rate);
    let frames = record.channels[0].values.len();
    let mut times = Vec::with_capacity(frames);
    extend_block_times_ns(&mut times, start_time_ns, rate_hz, frames);
    for channel in &mut record.channels {
        channel.times_ns.clone_from(&times);
    }
    if record.partial {
        let last = times.last().copied();
        let kept = last.map_or("no complete frame".to_string(), |t| {
            format!("{frames} frames up to {}", format_time_ns(t))
        });
        record.problems.push(Problem {
            kind: ProblemKind::Truncated,
            channel: None,
            time_ns: last,
            message: format!(
                "the data end before the length the header gives; {kept} kept (partial record)"
            ),
        });
    }
    for (channel, rail) in record.channels.iter().zip(rails) {
        if let Some((first, count)) = rail {
            record.problems.push(Problem {
                kind: ProblemKind::Saturated,
                channel: Some(channel.name.clone()),
                time_ns: Some(times[first]),
                message: format!(
                    "{count} sample(s) at the {}-bit PCM rail (clipped)",
                    spec.bits_per_sample
                ),
            });
        }
    }
}

/// Whether a record's samples are integer PCM (its saturation is judged by the rails,
/// not by the full scale).
pub fn is_integer_pcm(record: &FlightRecord) -> bool {
    record.format == RecordFormat::Wav
        && record
            .channels
            .iter()
            .any(|c| c.schema.starts_with("wav pcm"))
}
