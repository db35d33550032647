//! Channel conversion (TM 33-277 Section II-A-4): the angular acceleration of a joint is
//! the mean over its accelerometers of `polarity · ratio · g · a / radius` (a in g, g and
//! radius in the spec's units), which for the Ranger spec's ch12 and ch11 at joint 43 is
//! `(g/d)(a12 + (3.5/4.4)·a11) ≈ 6.4·a12 + 5.1·a11` rad/s². The torque carried by a
//! spring is the mean over its strain gauges of `polarity · gain · r` (r in the channel's
//! torque unit: the record's `unit` metadata where it has one, else the sensor's
//! `unit`), converted to the spec's torque unit; a gauge declared on the spring `[b, a]`
//! counts with the opposite sign in the torque `k·(θa − θb)`.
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
use crate::model::{JointId, Model, Sensor, SensorKind};
use crate::schema;
use crate::units::TorqueUnit;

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
        schema::column(&self.name, schema::ACCELERATION_SUFFIX)
    }

    /// The MCAP topic: `/derived/theta43_ddot`.
    pub fn topic(&self) -> String {
        schema::topic(schema::DERIVED, &self.name)
    }
}

/// A spring's torque derived from its strain gauges.
#[derive(Debug, Clone, PartialEq)]
pub struct SpringSeries {
    /// The spring, oriented as its first gauge is declared: the torque is `k·(θa − θb)`.
    pub spring: [JointId; 2],
    /// Column and topic stem: `torque_43_44`.
    pub name: String,
    /// Names of the channels it was made from, in the spec's sensor order.
    pub sensors: Vec<String>,
    /// Whether some gauge had to be interpolated onto the common time base.
    pub resampled: bool,
    pub times_ns: Vec<i64>,
    /// In the spec's torque unit.
    pub torque: Vec<f64>,
}

impl SpringSeries {
    /// The CSV column name, with the spec's torque unit: `torque_43_44_in_lb`.
    pub fn column_name(&self, model: &Model) -> String {
        schema::torque_column(&self.name, model.units().system)
    }

    /// The MCAP topic: `/derived/torque_43_44`.
    pub fn topic(&self) -> String {
        schema::topic(schema::DERIVED, &self.name)
    }
}

/// The model quantity per unit of the sensor's reading (in the unit the sensor states):
/// `polarity · ratio · g / radius` (rad/s² per g) for an accelerometer,
/// `polarity · gain · (unit → spec torque unit)` for a strain gauge.
pub fn sensor_gain(model: &Model, sensor: &Sensor) -> f64 {
    match sensor.kind {
        SensorKind::Accelerometer { radius, ratio, .. } => {
            sensor.polarity * ratio * model.units().g / radius
        }
        SensorKind::Strain { gain, unit, .. } => {
            sensor.polarity * gain * unit.to_system(model.units().system)
        }
    }
}

/// The joints the spec's accelerometers stand for, in order of first appearance.
pub fn sensor_joints(model: &Model) -> Vec<JointId> {
    let mut joints: Vec<JointId> = Vec::new();
    for joint in model.sensors().iter().filter_map(Sensor::joint) {
        if !joints.contains(&joint) {
            joints.push(joint);
        }
    }
    joints
}

/// The springs the spec's strain gauges are on, oriented as first declared, in order of
/// first appearance.
pub fn sensor_springs(model: &Model) -> Vec<[JointId; 2]> {
    let mut springs: Vec<[JointId; 2]> = Vec::new();
    for [a, b] in model.sensors().iter().filter_map(Sensor::spring) {
        if !springs.contains(&[a, b]) && !springs.contains(&[b, a]) {
            springs.push([a, b]);
        }
    }
    springs
}

/// The strain gauges on `spring` (either orientation), each with its sign in the
/// torque `k·(θa − θb)` of the spring as given.
fn gauges_on(model: &Model, [a, b]: [JointId; 2]) -> Vec<(&Sensor, f64)> {
    model
        .sensors()
        .iter()
        .filter_map(|s| match s.spring() {
            Some(on) if on == [a, b] => Some((s, 1.0)),
            Some(on) if on == [b, a] => Some((s, -1.0)),
            _ => None,
        })
        .collect()
}

/// The torque carried by `spring` (`[a, b]`: `k·(θa − θb)`), from its strain gauges.
pub fn spring_torque(
    record: &FlightRecord,
    model: &Model,
    spring: [JointId; 2],
) -> Result<SpringSeries, FlightError> {
    spring_torque_from(record, model, spring, &gauges_on(model, spring))
}

/// The torque carried by `spring` from `gauges` alone (some of the strain gauges on it,
/// each with its sign in `k·(θa − θb)`; one channel through its own gain).
pub fn spring_torque_from(
    record: &FlightRecord,
    model: &Model,
    spring: [JointId; 2],
    gauges: &[(&Sensor, f64)],
) -> Result<SpringSeries, FlightError> {
    if gauges.is_empty() {
        return Err(FlightError::NoSensors {
            spec: model.origin().to_string(),
            problem: format!(
                "no strain gauge is on the spring {}-{}, so its torque cannot be read",
                spring[0], spring[1]
            ),
        });
    }
    let (sensors, signs): (Vec<&Sensor>, Vec<f64>) = gauges.iter().copied().unzip();
    let combined = combine(record, model, &sensors, &signs)?;
    Ok(SpringSeries {
        spring,
        name: schema::spring_torque(spring),
        sensors: combined.names,
        resampled: combined.resampled,
        times_ns: combined.times_ns,
        torque: combined.values,
    })
}

/// Largest accelerometer reading taken as a measurement, g: shock accelerometers
/// read up to 10⁵ g; a sample beyond this is a damaged record or a wrong unit.
pub const MAX_READING_G: f64 = 1e6;

/// The mean over `sensors` of `sign · gain · reading`, on a common time base.
struct Combined {
    names: Vec<String>,
    resampled: bool,
    times_ns: Vec<i64>,
    values: Vec<f64>,
}

fn combine(
    record: &FlightRecord,
    model: &Model,
    sensors: &[&Sensor],
    signs: &[f64],
) -> Result<Combined, FlightError> {
    let (channels, gains): (Vec<&Channel>, Vec<f64>) = sensors
        .iter()
        .zip(signs)
        .map(|(sensor, sign)| {
            usable_channel(record, model, sensor).map(|(channel, gain)| (channel, sign * gain))
        })
        .collect::<Result<Vec<_>, FlightError>>()?
        .into_iter()
        .unzip();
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
    let count = gains.len() as f64;
    let values: Vec<f64> = (0..times_ns.len())
        .map(|i| {
            gains
                .iter()
                .zip(&columns)
                .map(|(g, c)| g * c[i])
                .sum::<f64>()
                / count
        })
        .collect();
    let names: Vec<String> = channels.iter().map(|c| c.name.clone()).collect();
    if let Some(i) = values.iter().position(|v| !v.is_finite()) {
        return Err(FlightError::Channel {
            file: record.source.clone(),
            channel: names.join(" + "),
            time_ns: Some(times_ns[i]),
            problem: format!(
                "the converted value is {} (the readings times the sensors' gains overflow): \
                 not converted",
                values[i]
            ),
        });
    }
    Ok(Combined {
        names,
        resampled,
        times_ns,
        values,
    })
}

/// Converts the record's channels into the angular acceleration of every joint the spec's
/// sensors stand for.
pub fn joint_accelerations(
    record: &FlightRecord,
    model: &Model,
) -> Result<Vec<JointSeries>, FlightError> {
    if model.sensors().is_empty() {
        return Err(FlightError::NoSensors {
            spec: model.origin().to_string(),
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
    let sensors: Vec<&Sensor> = model
        .sensors()
        .iter()
        .filter(|s| s.joint() == Some(joint))
        .collect();
    joint_acceleration_from(record, model, joint, &sensors)
}

/// The angular acceleration of `joint` from `sensors` alone (some of its accelerometers;
/// one channel through its own gain).
pub fn joint_acceleration_from(
    record: &FlightRecord,
    model: &Model,
    joint: JointId,
    sensors: &[&Sensor],
) -> Result<JointSeries, FlightError> {
    if sensors.is_empty() {
        return Err(FlightError::NoSensors {
            spec: model.origin().to_string(),
            problem: format!(
                "no accelerometer stands for joint {joint}, so it cannot be converted"
            ),
        });
    }
    let combined = combine(record, model, sensors, &vec![1.0; sensors.len()])?;
    Ok(JointSeries {
        joint,
        name: schema::joint_acceleration(joint),
        sensors: combined.names,
        resampled: combined.resampled,
        times_ns: combined.times_ns,
        accel_rad_s2: combined.values,
    })
}

/// The channel for a sensor and its gain (model quantity per reading, in the channel's
/// unit), refused when missing, in a unit that is not the sensor's quantity, empty, or
/// with a problem that would make the result silently wrong.
fn usable_channel<'a>(
    record: &'a FlightRecord,
    model: &Model,
    sensor: &Sensor,
) -> Result<(&'a Channel, f64), FlightError> {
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
    let gain = match (&sensor.kind, channel.unit.as_deref()) {
        (SensorKind::Accelerometer { .. }, Some(unit)) if unit != "g" => {
            return Err(refuse(
                None,
                format!("unit is {unit}; accelerometer channels must be in g"),
            ))
        }
        (SensorKind::Strain { gain, .. }, Some(unit)) => match TorqueUnit::parse(unit) {
            Some(unit) => sensor.polarity * gain * unit.to_system(model.units().system),
            None => {
                return Err(refuse(
                    None,
                    format!(
                        "unit is {unit}; strain-gauge channels must be in a torque unit ({})",
                        TorqueUnit::NAMES.join(", ")
                    ),
                ))
            }
        },
        _ => sensor_gain(model, sensor),
    };
    if channel.len() < 2 {
        return Err(refuse(
            None,
            format!("{} sample(s): too few to convert", channel.len()),
        ));
    }
    if matches!(sensor.kind, SensorKind::Accelerometer { .. }) {
        if let Some(i) = channel.values.iter().position(|v| v.abs() > MAX_READING_G) {
            return Err(refuse(
                Some(channel.times_ns[i]),
                format!(
                    "a sample of {:e} g, beyond any accelerometer's range ({MAX_READING_G:e} g): \
                     the record is damaged or not in g (not converted)",
                    channel.values[i]
                ),
            ));
        }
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
    Ok((channel, gain))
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
