//! Channel conversion (TM 33-277 Section II-A-4): the angular acceleration of a joint is
//! the mean over its sensors of `polarity · ratio · g · a / radius` (a in g, g and radius
//! in the spec's units), which for the Ranger spec's ch12 and ch11 at joint 43 is
//! `(g/d)(a12 + (3.5/4.4)·a11) ≈ 6.4·a12 + 5.1·a11` rad/s².
//!
//! **Time base.** Sensors of a joint that share their time stamps are combined sample by
//! sample. Otherwise (offset clocks, a slightly different rate) every sensor is brought
//! onto the time stamps of the joint's first sensor, within the interval all of them
//! cover, by linear interpolation. Linear interpolation at a fraction f of the interval
//! attenuates a sine of frequency F sampled at rate R by at most |cos(πF/R)| (half an
//! interval), that is under 0.01 % for 150 Hz at 10 kHz: it is honest when the rates
//! are high against the band of interest and nearly equal. So it is refused when the
//! rates differ by more than [`MAX_RATE_MISMATCH`] (that would need an anti-alias filter
//! or a decimation the user should choose), when a channel is not uniformly sampled (a
//! gap), and when the channels do not overlap in time.

use super::{format_time_ns, median_interval_ns, Channel, FlightError, FlightRecord};
use crate::model::{JointId, Model, Sensor};

/// Largest relative difference of sample rates that interpolation may bridge.
pub const MAX_RATE_MISMATCH: f64 = 0.01;

/// A joint's angular acceleration derived from its sensors.
#[derive(Debug, Clone, PartialEq)]
pub struct JointSeries {
    pub joint: JointId,
    /// Column and topic stem: `theta43_ddot`.
    pub name: String,
    /// Names of the channels it was made from, in the spec's sensor order.
    pub sensors: Vec<String>,
    /// Whether some sensor had to be interpolated onto the common time base.
    pub resampled: bool,
    pub times_ns: Vec<i64>,
    pub accel_rad_s2: Vec<f64>,
}

impl JointSeries {
    /// The CSV column name, with its unit: `theta43_ddot_rad_s2`.
    pub fn column_name(&self) -> String {
        format!("{}_rad_s2", self.name)
    }

    /// The MCAP topic: `/derived/theta43_ddot`.
    pub fn topic(&self) -> String {
        format!("/derived/{}", self.name)
    }
}

/// `polarity · ratio · g / radius`: angular acceleration per g of the sensor.
pub fn sensor_gain(model: &Model, sensor: &Sensor) -> f64 {
    sensor.polarity * sensor.ratio * model.units.g / sensor.radius
}

/// The joints the spec's sensors stand for, in order of first appearance.
pub fn sensor_joints(model: &Model) -> Vec<JointId> {
    let mut joints: Vec<JointId> = Vec::new();
    for sensor in &model.sensors {
        if !joints.contains(&sensor.joint) {
            joints.push(sensor.joint);
        }
    }
    joints
}

/// Converts the record's channels into the angular acceleration of every joint the spec's
/// sensors stand for.
pub fn joint_accelerations(
    record: &FlightRecord,
    model: &Model,
) -> Result<Vec<JointSeries>, FlightError> {
    if model.sensors.is_empty() {
        return Err(FlightError::NoSensors {
            spec: model.origin.clone(),
            problem: "the spec declares no [[sensors]], so records cannot be converted".into(),
        });
    }
    sensor_joints(model)
        .into_iter()
        .map(|joint| joint_acceleration(record, model, joint))
        .collect()
}

/// Converts the record's channels into the angular acceleration of `joint`.
pub fn joint_acceleration(
    record: &FlightRecord,
    model: &Model,
    joint: JointId,
) -> Result<JointSeries, FlightError> {
    let sensors: Vec<&Sensor> = model.sensors.iter().filter(|s| s.joint == joint).collect();
    if sensors.is_empty() {
        return Err(FlightError::NoSensors {
            spec: model.origin.clone(),
            problem: format!("no sensor stands for joint {joint}, so it cannot be converted"),
        });
    }
    let channels = sensors
        .iter()
        .map(|sensor| usable_channel(record, sensor))
        .collect::<Result<Vec<&Channel>, FlightError>>()?;
    let reference = channels[0];
    let resampled = channels.iter().any(|c| c.times_ns != reference.times_ns);
    let (times_ns, columns) = if resampled {
        common_time_base(record, &channels)?
    } else {
        (
            reference.times_ns.clone(),
            channels.iter().map(|c| c.values.clone()).collect(),
        )
    };
    let gains: Vec<f64> = sensors.iter().map(|s| sensor_gain(model, s)).collect();
    let count = gains.len() as f64;
    let accel_rad_s2 = (0..times_ns.len())
        .map(|i| {
            gains
                .iter()
                .zip(&columns)
                .map(|(g, c)| g * c[i])
                .sum::<f64>()
                / count
        })
        .collect();
    Ok(JointSeries {
        joint,
        name: format!("theta{joint}_ddot"),
        sensors: channels.iter().map(|c| c.name.clone()).collect(),
        resampled,
        times_ns,
        accel_rad_s2,
    })
}

/// The channel for a sensor, refused when missing, not in g, empty, or with a problem
/// that would make the result silently wrong.
fn usable_channel<'a>(
    record: &'a FlightRecord,
    sensor: &Sensor,
) -> Result<&'a Channel, FlightError> {
    let channel = record
        .channels
        .iter()
        .find(|c| c.matches(sensor))
        .ok_or_else(|| {
            let names: Vec<&str> = record.channels.iter().map(|c| c.name.as_str()).collect();
            FlightError::MissingChannel {
                file: record.source.clone(),
                sensor: sensor.name.clone(),
                topic: sensor.topic.clone(),
                available: if names.is_empty() {
                    "no sample channel".into()
                } else {
                    names.join(", ")
                },
            }
        })?;
    let refuse = |time_ns: Option<i64>, problem: String| FlightError::Channel {
        file: record.source.clone(),
        channel: channel.name.clone(),
        time_ns,
        problem,
    };
    if let Some(unit) = channel.unit.as_deref().filter(|u| *u != "g") {
        return Err(refuse(
            None,
            format!("unit is {unit}; accelerometer channels must be in g"),
        ));
    }
    if channel.len() < 2 {
        return Err(refuse(
            None,
            format!("{} sample(s): too few to convert", channel.len()),
        ));
    }
    if let Some(p) = record
        .channel_problems(&channel.name)
        .find(|p| p.kind.blocks_conversion())
    {
        return Err(refuse(
            p.time_ns,
            format!("{}: {} (not converted)", p.kind.name(), p.message),
        ));
    }
    Ok(channel)
}

/// The reference channel's time stamps within the overlap of all channels, and every
/// channel linearly interpolated onto them.
fn common_time_base(
    record: &FlightRecord,
    channels: &[&Channel],
) -> Result<(Vec<i64>, Vec<Vec<f64>>), FlightError> {
    let reference = channels[0];
    let interval = |c: &Channel| median_interval_ns(&c.times_ns).unwrap_or(0) as f64;
    let reference_dt = interval(reference);
    for channel in &channels[1..] {
        let mismatch = (interval(channel) - reference_dt).abs() / reference_dt;
        if mismatch.is_nan() || mismatch > MAX_RATE_MISMATCH {
            return Err(FlightError::Channel {
                file: record.source.clone(),
                channel: channel.name.clone(),
                time_ns: channel.start_ns(),
                problem: format!(
                    "sampled at {:.3} Hz, {} at {:.3} Hz: rates differing by more than {:.0} % are not \
                     interpolated onto one time base (resample the record with an anti-alias filter first)",
                    1e9 / interval(channel),
                    reference.name,
                    1e9 / reference_dt,
                    MAX_RATE_MISMATCH * 100.0
                ),
            });
        }
    }
    let start = channels
        .iter()
        .filter_map(|c| c.start_ns())
        .max()
        .unwrap_or(0);
    let end = channels
        .iter()
        .filter_map(|c| c.end_ns())
        .min()
        .unwrap_or(0);
    let times: Vec<i64> = reference
        .times_ns
        .iter()
        .copied()
        .filter(|&t| t >= start && t <= end)
        .collect();
    if times.len() < 2 {
        let names: Vec<&str> = channels.iter().map(|c| c.name.as_str()).collect();
        return Err(FlightError::Channel {
            file: record.source.clone(),
            channel: names.join(", "),
            time_ns: Some(start),
            problem: format!(
                "the channels do not overlap in time (common interval {} to {})",
                format_time_ns(start),
                format_time_ns(end)
            ),
        });
    }
    let columns = channels.iter().map(|c| interpolate(c, &times)).collect();
    Ok((times, columns))
}

/// Linear interpolation of a channel at `times` (sorted, within the channel's span).
pub fn interpolate(channel: &Channel, times: &[i64]) -> Vec<f64> {
    let mut k = 0;
    times
        .iter()
        .map(|&t| {
            while k + 2 < channel.times_ns.len() && channel.times_ns[k + 1] < t {
                k += 1;
            }
            let (t0, t1) = (channel.times_ns[k], channel.times_ns[k + 1]);
            let (v0, v1) = (channel.values[k], channel.values[k + 1]);
            if t <= t0 {
                return v0;
            }
            if t >= t1 {
                return v1;
            }
            let f = (t - t0) as f64 / (t1 - t0) as f64;
            v0 + f * (v1 - v0)
        })
        .collect()
}
