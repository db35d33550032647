//! Synthetic BECO flight records (`beco synth`): a documented torque applied at the
//! gimbal block of a spec, pushed through the exact modal transient to the spec's
//! accelerometers and strain gauges, with what real channels carry besides: a
//! lateral-bending motion that the weighted accelerometer sum cancels (a torsion bridge
//! does not see it), white sensor noise at a chosen SNR against each channel's own RMS,
//! and quantization to a converter's word length.
//!
//! Everything is a function of the options and the seed (ChaCha8), so the same command
//! regenerates the same file byte for byte on the same machine.

use crate::flight::mcap_write::{McapWriter, SampleTimes};
use crate::flight::{convert, FlightError, FlightMetadata};
use crate::modal;
use crate::model::{JointId, Model, Sensor};
use crate::response::SpringRef;
use crate::response::{BecoTorque, Output, ResponseError, TransientPlan, Truncation};
use crate::schema;
use crate::units::System;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use std::path::Path;

/// Errors of record synthesis.
#[derive(Debug, thiserror::Error)]
pub enum SynthError {
    #[error("{0}")]
    Options(String),
    #[error(transparent)]
    Modal(#[from] crate::modal::ModalError),
    #[error(transparent)]
    Response(#[from] ResponseError),
    #[error(transparent)]
    Flight(#[from] FlightError),
}

/// What to synthesize.
#[derive(Debug, Clone, serde::Serialize)]
pub struct SynthOptions {
    /// Name of the flight, e.g. `Ranger VI`.
    pub flight: String,
    pub seed: u64,
    pub sample_rate_hz: f64,
    pub duration_s: f64,
    /// Time of the cutoff signal from the record's start, s.
    pub onset_s: f64,
    /// Signal-to-noise ratio of each channel, dB: the RMS of the channel's torsional part
    /// (what the sensor sees of the joint's angular acceleration, over the whole record)
    /// over the RMS of the white noise. The lateral motion is not counted as signal: the
    /// channel sum cancels it, so counting it would hide how noisy the torsion is.
    pub snr_db: f64,
    /// Amplitude of the lateral-bending motion on the first sensor of each joint, g.
    pub lateral_g: f64,
    /// Frequency of the lateral-bending motion, Hz.
    pub lateral_hz: f64,
    /// Converter word length, bits (0: no quantization).
    pub bits: u32,
    /// Converter full scale of the accelerometer channels, g.
    pub full_scale_g: f64,
    /// Converter full scale of the strain-gauge channels, in each gauge's unit; `None`:
    /// twice the channel's peak, rounded up to 1, 2 or 5 × 10ᵏ.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub strain_full_scale: Option<f64>,
    /// Write `beco.Block` messages (else one `beco.Sample` per sample).
    pub block: bool,
}

impl Default for SynthOptions {
    fn default() -> Self {
        SynthOptions {
            flight: "synthetic".into(),
            seed: 0,
            sample_rate_hz: 4000.0,
            duration_s: 1.5,
            onset_s: 0.5,
            snr_db: 30.0,
            lateral_g: 0.05,
            lateral_hz: 9.0,
            bits: 12,
            full_scale_g: 0.25,
            strain_full_scale: None,
            block: true,
        }
    }
}

/// A synthesized record with its truth.
#[derive(Debug, Clone)]
pub struct Synthetic {
    pub torque: BecoTorque,
    pub dt_s: f64,
    pub times_ns: Vec<i64>,
    /// Each sensor and its samples, in the sensor's unit (g, or the gauge's torque unit).
    pub channels: Vec<(Sensor, Vec<f64>)>,
    /// The torque at the gimbal block, in the spec's torque unit (the BECO torque's
    /// in·lb level converted: an SI copy of a spec is given the same physical torque).
    pub truth_torque: Vec<f64>,
    /// The noise-free angular acceleration of each accelerometer joint, rad/s².
    pub truth_accelerations: Vec<(JointId, Vec<f64>)>,
    /// The noise-free torque `k·(θa − θb)` of each strain-gauged spring, in the spec's
    /// torque unit.
    pub truth_spring_torques: Vec<([JointId; 2], Vec<f64>)>,
    /// Noise standard deviation per channel, in the channel's unit.
    pub noise_std: Vec<f64>,
}

/// The BECO torque of a flight, varied by its seed around [`BecoTorque::default`]:
/// level ±20 %, decay 0.06–0.14 s, pulsation 64–70 Hz at 20–40 %, decay 0.03–0.07 s,
/// random phase; the onset is the options'.
pub fn flight_torque(seed: u64, onset_s: f64) -> BecoTorque {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let base = BecoTorque::default();
    BecoTorque {
        onset_s,
        level_in_lb: base.level_in_lb * rng.random_range(0.8..1.2),
        decay_s: rng.random_range(0.06..0.14),
        pulsation_hz: rng.random_range(64.0..70.0),
        pulsation_fraction: rng.random_range(0.2..0.4),
        pulsation_decay_s: rng.random_range(0.03..0.07),
        phase_rad: rng.random_range(0.0..std::f64::consts::TAU),
    }
}

/// Most samples per channel of a synthesized record (80 MB of `f64` each; the sensors,
/// the truth and the transient's outputs are each one), so that a mistyped `--rate` is
/// refused up front instead of failing an allocation.
pub const MAX_SAMPLES_PER_CHANNEL: usize = 10_000_000;

/// Synthesizes a record of `model`'s sensors with the torque at its `gimbal_block`.
pub fn synthesize(model: &Model, options: &SynthOptions) -> Result<Synthetic, SynthError> {
    check(model, options)?;
    let dt_s = 1.0 / options.sample_rate_hz;
    let samples = (options.duration_s * options.sample_rate_hz).round() as usize;
    let torque = flight_torque(options.seed, options.onset_s);
    let to_spec = System::InchPound.torque_factor_to(model.units().system);
    let truth_torque: Vec<f64> = (0..samples)
        .map(|n| torque.sample(n as f64 * dt_s) * to_spec)
        .collect();
    let gimbal = model
        .resolve_point("gimbal_block")
        .map_err(|e| SynthError::Options(e.to_string()))?;
    let joints = convert::sensor_joints(model);
    let springs = convert::sensor_springs(model);
    let index = |id: JointId| model.joint_index(id).unwrap_or_default();
    let mut outputs: Vec<Output> = joints
        .iter()
        .map(|&id| Output::Acceleration(index(id)))
        .collect();
    for &[a, b] in &springs {
        outputs.push(Output::Torque(SpringRef::find(model, index(a), index(b))?));
    }
    let modes = modal::solve(model)?;
    let plan = TransientPlan::new(
        model,
        &modes,
        model.damping(),
        dt_s,
        &[gimbal],
        &outputs,
        Truncation::none(),
    )?;
    let mut response = plan.run(&[&truth_torque])?.values;
    let torques = response.split_off(joints.len());
    let truth_accelerations: Vec<(JointId, Vec<f64>)> =
        joints.iter().copied().zip(response).collect();
    let truth_spring_torques: Vec<([JointId; 2], Vec<f64>)> =
        springs.iter().copied().zip(torques).collect();

    let mut rng = ChaCha8Rng::seed_from_u64(options.seed ^ 0x5eed_5eed);
    let lateral_phase = rng.random_range(0.0..std::f64::consts::TAU);
    let lateral: Vec<f64> = (0..samples)
        .map(|n| {
            let t = n as f64 * dt_s;
            options.lateral_g
                * (std::f64::consts::TAU * options.lateral_hz * t + lateral_phase).sin()
        })
        .collect();
    let mut channels = Vec::new();
    let mut noise_std = Vec::new();
    let snr = 10f64.powf(options.snr_db / 20.0);
    for (joint, acceleration) in &truth_accelerations {
        let sensors: Vec<&Sensor> = model
            .sensors()
            .iter()
            .filter(|s| s.joint() == Some(*joint))
            .collect();
        let first_gain = convert::sensor_gain(model, sensors[0]);
        for (i, sensor) in sensors.iter().enumerate() {
            let gain = convert::sensor_gain(model, sensor);
            // Alternate signs over pairs: the gain-weighted mean cancels the motion.
            let sign = match (i % 2, i + 1 == sensors.len() && sensors.len() % 2 == 1) {
                (_, true) => 0.0,
                (0, _) => 1.0,
                _ => -1.0,
            };
            let torsion_rms = rms(acceleration.iter().map(|a| a / gain));
            let clean: Vec<f64> = acceleration
                .iter()
                .zip(&lateral)
                .map(|(a, l)| a / gain + sign * l * first_gain / gain)
                .collect();
            let sigma = torsion_rms / snr;
            let noisy = add_noise(&clean, sigma, options.full_scale_g, options, &mut rng)?;
            channels.push(((*sensor).clone(), noisy));
            noise_std.push(sigma);
        }
    }
    for (spring, torque) in &truth_spring_torques {
        for sensor in model
            .sensors()
            .iter()
            .filter(|s| s.spring() == Some(*spring) || s.spring() == Some([spring[1], spring[0]]))
        {
            let sign = if sensor.spring() == Some(*spring) {
                1.0
            } else {
                -1.0
            };
            let gain = sign * convert::sensor_gain(model, sensor);
            let clean: Vec<f64> = torque.iter().map(|t| t / gain).collect();
            let sigma = rms(clean.iter().copied()) / snr;
            let full_scale = options
                .strain_full_scale
                .unwrap_or_else(|| round_up_125(2.0 * peak(&clean)));
            let noisy = add_noise(&clean, sigma, full_scale, options, &mut rng)?;
            channels.push((sensor.clone(), noisy));
            noise_std.push(sigma);
        }
    }
    Ok(Synthetic {
        torque,
        dt_s,
        times_ns: (0..samples)
            .map(|n| (n as f64 * dt_s * 1e9).round() as i64)
            .collect(),
        channels,
        truth_torque,
        truth_accelerations,
        truth_spring_torques,
        noise_std,
    })
}

fn rms(values: impl ExactSizeIterator<Item = f64>) -> f64 {
    let n = values.len().max(1) as f64;
    (values.map(|v| v * v).sum::<f64>() / n).sqrt()
}

fn peak(values: &[f64]) -> f64 {
    values.iter().fold(0.0, |a, v| a.max(v.abs()))
}

/// The smallest 1, 2 or 5 × 10ᵏ at least `value` (1 for a zero or non-finite value).
fn round_up_125(value: f64) -> f64 {
    if !(value.is_finite() && value > 0.0) {
        return 1.0;
    }
    let decade = 10f64.powf(value.log10().floor());
    [1.0, 2.0, 5.0, 10.0]
        .iter()
        .map(|m| m * decade)
        .find(|v| *v >= value * (1.0 - 1e-12))
        .unwrap_or(10.0 * decade)
}

/// White noise of `sigma` added, then quantized to the converter of `full_scale`.
fn add_noise(
    clean: &[f64],
    sigma: f64,
    full_scale: f64,
    options: &SynthOptions,
    rng: &mut ChaCha8Rng,
) -> Result<Vec<f64>, SynthError> {
    let normal = Normal::new(0.0, sigma).map_err(|e| SynthError::Options(e.to_string()))?;
    Ok(clean
        .iter()
        .map(|v| quantize(v + normal.sample(rng), full_scale, options.bits))
        .collect())
}

fn check(model: &Model, options: &SynthOptions) -> Result<(), SynthError> {
    if model.sensors().is_empty() {
        return Err(SynthError::Options(format!(
            "{}: the spec declares no [[sensors]], so there is nothing to record",
            model.origin()
        )));
    }
    let positive = [
        ("--rate", options.sample_rate_hz),
        ("--duration", options.duration_s),
        ("--full-scale", options.full_scale_g),
        (
            "--strain-full-scale",
            options.strain_full_scale.unwrap_or(1.0),
        ),
    ];
    if let Some((name, value)) = positive.iter().find(|(_, v)| !(v.is_finite() && *v > 0.0)) {
        return Err(SynthError::Options(format!(
            "{name} must be positive, not {value}"
        )));
    }
    let samples = options.sample_rate_hz * options.duration_s;
    if samples > MAX_SAMPLES_PER_CHANNEL as f64 {
        return Err(SynthError::Options(format!(
            "--rate {} Hz × --duration {} s is {samples:.3e} samples per channel, more than the \
             {MAX_SAMPLES_PER_CHANNEL} a record may have here ({} MB a channel); lower the rate or \
             the duration (rate × duration ≤ {MAX_SAMPLES_PER_CHANNEL})",
            options.sample_rate_hz,
            options.duration_s,
            MAX_SAMPLES_PER_CHANNEL * 8 / 1_000_000
        )));
    }
    if !(options.onset_s >= 0.0 && options.onset_s < options.duration_s) {
        return Err(SynthError::Options(format!(
            "the onset {} s must lie inside the record (0 to {} s)",
            options.onset_s, options.duration_s
        )));
    }
    if options.bits > 32 || !options.snr_db.is_finite() {
        return Err(SynthError::Options(
            "--bits is at most 32 and --snr-db must be finite".into(),
        ));
    }
    Ok(())
}

/// Rounds to the converter's step and clips at its full scale.
fn quantize(value: f64, full_scale: f64, bits: u32) -> f64 {
    let clipped = value.clamp(-full_scale, full_scale);
    if bits == 0 {
        return clipped;
    }
    let step = full_scale / f64::from(1u32 << (bits - 1).min(31));
    (clipped / step).round() * step
}

/// The `flight` metadata of a synthetic record: what it is, and how to make it again.
pub fn metadata(options: &SynthOptions, synthetic: &Synthetic, command: &str) -> FlightMetadata {
    let mut flight = FlightMetadata {
        vehicle: Some(format!("{} (SYNTHETIC)", options.flight)),
        flight: Some(options.flight.clone()),
        event: Some("BECO".into()),
        event_time_ns: Some((options.onset_s * 1e9).round() as i64),
        ..FlightMetadata::default()
    };
    flight.extra.insert(
        "synthetic".into(),
        "true: made by beco synth, not flight data".into(),
    );
    flight.extra.insert("command".into(), command.to_string());
    flight.extra.insert(
        "options".into(),
        serde_json::to_string(options).unwrap_or_default(),
    );
    flight.extra.insert(
        "torque".into(),
        serde_json::to_string(&synthetic.torque).unwrap_or_default(),
    );
    flight
}

/// Topic of the true torque at the gimbal block in a synthetic MCAP record (its `unit`
/// metadata: the spec's torque unit).
pub const TRUTH_TORQUE_TOPIC: &str = "/truth/torque";

/// Stem of the true torque's column in a synthetic CSV record: `truth_torque_in_lb`,
/// `truth_torque_n_m` ([`System::torque_name`]).
pub const TRUTH_TORQUE_STEM: &str = "truth_torque";

/// Writes the record as MCAP: the sensors on their topics (`unit` metadata: g, or the
/// gauge's torque unit), the truth on `/truth/torque` and `/truth/torque_A_B` (the
/// spec's torque unit) and `/truth/thetaN_ddot` (rad/s²), the spec attached.
pub fn write_mcap(
    path: &Path,
    model: &Model,
    synthetic: &Synthetic,
    flight: &FlightMetadata,
    block: bool,
) -> Result<(), SynthError> {
    let mut writer = McapWriter::create(path, Some(model.spec_text()), flight)?;
    let rate = 1.0 / synthetic.dt_s;
    let mut series: Vec<(String, &str, &[f64])> = synthetic
        .channels
        .iter()
        .map(|(s, v)| (s.topic.clone(), s.unit_label(), v.as_slice()))
        .collect();
    let torque_unit = model.units().system.torque_label();
    series.push((
        TRUTH_TORQUE_TOPIC.into(),
        torque_unit,
        &synthetic.truth_torque,
    ));
    for (joint, values) in &synthetic.truth_accelerations {
        let topic = schema::topic(schema::TRUTH, &schema::joint_acceleration(*joint));
        series.push((topic, schema::ACCELERATION_LABEL, values));
    }
    for (spring, values) in &synthetic.truth_spring_torques {
        let topic = schema::topic(schema::TRUTH, &schema::spring_torque(*spring));
        series.push((topic, torque_unit, values));
    }
    for (topic, unit, values) in series {
        if block {
            let id = writer.add_block_channel(&topic, unit)?;
            const BLOCK: usize = 500;
            for (b, chunk) in values.chunks(BLOCK).enumerate() {
                writer.write_block(id, synthetic.times_ns[b * BLOCK], rate, chunk)?;
            }
        } else {
            let id = writer.add_channel(&topic, unit)?;
            writer.write_samples(id, SampleTimes::Stamps(&synthetic.times_ns), values)?;
        }
    }
    Ok(writer.finish()?)
}

/// Writes the record as CSV: `time_s`, one column per sensor (named by the sensor, in
/// its unit), then the truth (`truth_torque_in_lb`, `truth_thetaN_ddot_rad_s2`,
/// `truth_torque_A_B_in_lb`; `_n_m` for an SI spec).
pub fn write_csv(path: &Path, model: &Model, synthetic: &Synthetic) -> Result<(), SynthError> {
    let system = model.units().system;
    let truth = |name: String| schema::prefixed(schema::TRUTH, &name);
    let spring_names: Vec<String> = synthetic
        .truth_spring_torques
        .iter()
        .map(|(spring, _)| {
            truth(schema::torque_column(
                &schema::spring_torque(*spring),
                system,
            ))
        })
        .collect();
    let names: Vec<String> = synthetic
        .truth_accelerations
        .iter()
        .map(|(joint, _)| truth(schema::joint_acceleration_column(*joint)))
        .collect();
    let mut columns: Vec<(String, &[f64])> = synthetic
        .channels
        .iter()
        .map(|(s, v)| (s.name.clone(), v.as_slice()))
        .collect();
    columns.push((
        system.torque_name(TRUTH_TORQUE_STEM),
        &synthetic.truth_torque,
    ));
    for (name, (_, values)) in names.iter().zip(&synthetic.truth_accelerations) {
        columns.push((name.clone(), values));
    }
    for (name, (_, values)) in spring_names.iter().zip(&synthetic.truth_spring_torques) {
        columns.push((name.clone(), values));
    }
    let table = crate::flight::csv::Table {
        times_ns: &synthetic.times_ns,
        origin_ns: 0,
        columns,
    };
    Ok(crate::flight::csv::write_csv(path, &table)?)
}

/// Writes the sensors as a 32-bit float WAV (accelerometers in g, strain gauges in their
/// unit), accelerometers by joint then strain gauges by spring (the truth is not in a
/// WAV; use MCAP or CSV for it).
pub fn write_wav(path: &Path, synthetic: &Synthetic) -> Result<(), SynthError> {
    let spec = hound::WavSpec {
        channels: synthetic.channels.len() as u16,
        sample_rate: (1.0 / synthetic.dt_s).round() as u32,
        bits_per_sample: 32,
        sample_format: hound::SampleFormat::Float,
    };
    let write = |temporary: &Path| -> std::io::Result<()> {
        let io = |e: hound::Error| std::io::Error::other(e.to_string());
        let mut writer = hound::WavWriter::create(temporary, spec).map_err(io)?;
        for n in 0..synthetic.times_ns.len() {
            for (_, values) in &synthetic.channels {
                writer.write_sample(values[n] as f32).map_err(io)?;
            }
        }
        writer.finalize().map_err(io)
    };
    crate::io::write_atomically(path, write)
        .map_err(|e| FlightError::from(crate::io::OutputError::unwritable(path, e)).into())
}
