//! Strain-gauge channels: the spec's `kind = "strain"` sensors, their readings as the
//! torque `k·(θa − θb)` of the transient (against a direct integration of the physical
//! equations of motion), records written and read back (MCAP `unit` metadata, CSV by
//! name), and the BECO torque recovered from them alone and together with the
//! accelerometers, from records of a perturbed vehicle, `beco synth`'s and those of an
//! independent generator (closed-form torque, direct integration, noise, CSV).

use crate::common;

use beco::flight::{convert, read_record, FlightRecord, ReadOptions};
use beco::modal;
use beco::model::{JointId, LoadOptions, Model, SensorKind};
use beco::pipeline::{Recoverer, RecoveryOptions};
use beco::signal::relative_band_error;
use beco::synth::{self, SynthOptions, Synthetic};
use beco::units::TorqueUnit;

/// The Ranger final spec with `sensors` (TOML `[[sensors]]` blocks) added to its own.
fn ranger_with(sensors: &str) -> String {
    let text = std::fs::read_to_string(common::spec_path("ranger_final.toml")).unwrap();
    let at = text.find("# Table 4").unwrap();
    format!("{}{sensors}\n{}", &text[..at], &text[at..])
}

fn model(text: &str) -> Model {
    Model::from_spec_str(text, "strain test spec", LoadOptions::default()).unwrap()
}

fn error_of(text: &str) -> String {
    Model::from_spec_str(text, "strain test spec", LoadOptions::default())
        .unwrap_err()
        .to_string()
}

const GAUGE: &str = r#"
[[sensors]]
name = "sg_adapter"
kind = "strain"
topic = "/strain/adapter"
spring = [43, 44]
polarity = 1.0
"#;

#[test]
fn strain_sensors_are_read_from_the_spec() {
    let m = model(&ranger_with(&format!(
        "{GAUGE}\n[[sensors]]\nname = \"sg_aft\"\nkind = \"strain\"\nspring = [41, 40]\ngain = 2.0\npolarity = -1.0\nunit = \"ft*lb\"\n"
    )));
    assert_eq!(m.sensors().len(), 4);
    let adapter = &m.sensors()[2];
    assert_eq!(adapter.topic, "/strain/adapter");
    assert_eq!(adapter.spring(), Some([JointId::new(43), JointId::new(44)]));
    assert_eq!(adapter.joint(), None);
    assert_eq!(adapter.unit_label(), "in*lb");
    let aft = &m.sensors()[3];
    assert_eq!(aft.topic, "/strain/sg_aft");
    assert_eq!(
        aft.kind,
        SensorKind::Strain {
            spring: [JointId::new(41), JointId::new(40)],
            gain: 2.0,
            unit: TorqueUnit::FtLb
        }
    );
    // Torque per unit reading: polarity · gain · (ft·lb → in·lb).
    assert_eq!(convert::sensor_gain(&m, aft), -24.0);
    assert_eq!(
        convert::sensor_springs(&m),
        vec![
            [JointId::new(43), JointId::new(44)],
            [JointId::new(41), JointId::new(40)]
        ]
    );
    assert_eq!(convert::sensor_joints(&m), vec![JointId::new(43)]);
}

#[test]
fn bad_strain_sensors_are_refused_with_their_place() {
    let cases = [
        (
            "name = \"sg\"\nkind = \"strain\"\nspring = [43, 45]\n",
            "no spring joins joints 43 and 45",
        ),
        (
            "name = \"sg\"\nkind = \"strain\"\nspring = [43, 99]\n",
            "names joint 99",
        ),
        (
            "name = \"sg\"\nkind = \"strain\"\n",
            "needs `spring = [A, B]`",
        ),
        (
            "name = \"sg\"\nkind = \"strain\"\nspring = [43, 44]\nradius = 30.0\n",
            "`radius` does not apply to a strain gauge",
        ),
        (
            "name = \"sg\"\nkind = \"strain\"\nspring = [43, 44]\nunit = \"furlong\"\n",
            "unknown torque unit \"furlong\"",
        ),
        (
            "name = \"sg\"\nkind = \"strain\"\nspring = [43, 44]\ngain = 0.0\n",
            "the gain of sensor `sg` is 0",
        ),
        (
            "name = \"sg\"\nkind = \"laser\"\nspring = [43, 44]\n",
            "kind `laser`",
        ),
        (
            "name = \"sg\"\njoint = 43\nradius = 30.0\nspring = [43, 44]\n",
            "`spring` does not apply to an accelerometer",
        ),
        ("name = \"sg\"\nradius = 30.0\n", "needs `joint`"),
        (
            "name = \"ch12\"\nkind = \"strain\"\nspring = [43, 44]\n",
            "another sensor has the same name",
        ),
    ];
    for (block, expected) in cases {
        let text = ranger_with(&format!("[[sensors]]\n{block}"));
        let message = error_of(&text);
        assert!(
            message.contains(expected),
            "{block}: `{message}` lacks `{expected}`"
        );
        // The place: the file, then a line inside the sensor block.
        let line: usize = message.split(':').nth(1).unwrap().parse().unwrap();
        let first = text[..text.find(block).unwrap()].matches('\n').count();
        assert!(
            line >= first && line <= first + block.matches('\n').count() + 1,
            "{message}: line {line}, the block starts at line {first}"
        );
    }
}

/// Direct integration of `M θ̈ + C θ̇ + K θ = e₄₁ T(t)` in physical coordinates by
/// classical RK4 with `substeps` per sample (the torque linear between samples), `K`
/// from the springs, `C` the modal damping matrix `Σ_r 2ζ_r ω_r (Mφ_r)(Mφ_r)ᵀ`; returns
/// the angles at the samples. Independent of the modal transient (exact first-order
/// hold per mode) that `beco synth` uses.
fn integrate(model: &Model, torque: &[f64], dt_s: f64, substeps: usize) -> Vec<Vec<f64>> {
    integrate_with_acceleration(model, torque, dt_s, substeps).0
}

/// As [`integrate`], with the angular accelerations at the samples (the equations of
/// motion evaluated at each sample's state).
fn integrate_with_acceleration(
    model: &Model,
    torque: &[f64],
    dt_s: f64,
    substeps: usize,
) -> (Vec<Vec<f64>>, Vec<Vec<f64>>) {
    let n = model.len();
    let mass: Vec<f64> = model.joints().iter().map(|j| j.mass_inertia).collect();
    let modes = modal::solve(model).unwrap();
    let damping: Vec<(f64, Vec<f64>)> = (modes.rigid_count..modes.len())
        .map(|r| {
            let zeta = model.damping().zeta(r - modes.rigid_count + 1);
            let m_phi = (0..n).map(|j| mass[j] * modes.component(r, j)).collect();
            (2.0 * zeta * modes.omega2[r].sqrt(), m_phi)
        })
        .collect();
    let gimbal = model.resolve_point("gimbal_block").unwrap();
    let accel = |theta: &[f64], omega: &[f64], t: f64| -> Vec<f64> {
        let mut force = vec![0.0; n];
        for s in model.springs() {
            let f = s.k * (theta[s.a] - theta[s.b]);
            force[s.a] -= f;
            force[s.b] += f;
        }
        for (c, m_phi) in &damping {
            let v: f64 = m_phi.iter().zip(omega).map(|(a, b)| a * b).sum();
            for j in 0..n {
                force[j] -= c * v * m_phi[j];
            }
        }
        let k = ((t / dt_s).floor() as usize).min(torque.len() - 2);
        let u = t / dt_s - k as f64;
        force[gimbal] += torque[k] + u * (torque[k + 1] - torque[k]);
        (0..n).map(|j| force[j] / mass[j]).collect()
    };
    let h = dt_s / substeps as f64;
    let (mut theta, mut omega) = (vec![0.0; n], vec![0.0; n]);
    let mut angles = vec![theta.clone()];
    let mut accelerations = vec![accel(&theta, &omega, 0.0)];
    let axpy = |x: &[f64], a: f64, y: &[f64]| -> Vec<f64> {
        x.iter().zip(y).map(|(x, y)| x + a * y).collect()
    };
    for step in 0..(torque.len() - 1) * substeps {
        let t = step as f64 * h;
        let k1v = accel(&theta, &omega, t);
        let k1x = omega.clone();
        let k2x = axpy(&omega, 0.5 * h, &k1v);
        let k2v = accel(&axpy(&theta, 0.5 * h, &k1x), &k2x, t + 0.5 * h);
        let k3x = axpy(&omega, 0.5 * h, &k2v);
        let k3v = accel(&axpy(&theta, 0.5 * h, &k2x), &k3x, t + 0.5 * h);
        let k4x = axpy(&omega, h, &k3v);
        let k4v = accel(&axpy(&theta, h, &k3x), &k4x, t + h);
        for j in 0..n {
            theta[j] += h / 6.0 * (k1x[j] + 2.0 * k2x[j] + 2.0 * k3x[j] + k4x[j]);
            omega[j] += h / 6.0 * (k1v[j] + 2.0 * k2v[j] + 2.0 * k3v[j] + k4v[j]);
        }
        if (step + 1) % substeps == 0 {
            angles.push(theta.clone());
            accelerations.push(accel(&theta, &omega, t + h));
        }
    }
    (angles, accelerations)
}

/// A short, noise-free, unquantized record.
fn clean_options() -> SynthOptions {
    SynthOptions {
        seed: 3,
        duration_s: 0.25,
        onset_s: 0.05,
        snr_db: 300.0,
        bits: 0,
        ..SynthOptions::default()
    }
}

#[test]
fn strain_channel_is_the_spring_torque_of_the_transient() {
    // One gauge as declared, one on the same spring the other way round in ft·lb with
    // a gain and a polarity.
    let m = model(&ranger_with(&format!(
        "{GAUGE}\n[[sensors]]\nname = \"sg_reversed\"\nkind = \"strain\"\nspring = [44, 43]\ngain = 0.5\npolarity = -1.0\nunit = \"ft*lb\"\n"
    )));
    let synthetic = synth::synthesize(&m, &clean_options()).unwrap();
    let angles = integrate(&m, &synthetic.truth_torque, synthetic.dt_s, 16);
    let (a, b) = (
        m.joint_index(JointId::new(43)).unwrap(),
        m.joint_index(JointId::new(44)).unwrap(),
    );
    let k = m
        .springs()
        .iter()
        .find(|s| (s.a, s.b) == (a, b) || (s.a, s.b) == (b, a))
        .unwrap()
        .k;
    let direct: Vec<f64> = angles.iter().map(|t| k * (t[a] - t[b])).collect();
    let peak = direct.iter().fold(0.0_f64, |p, v| p.max(v.abs()));
    assert!(peak > 100.0, "the spring carries {peak} in·lb");
    let ([sa, sb], truth) = &synthetic.truth_spring_torques[0];
    assert_eq!([*sa, *sb], [JointId::new(43), JointId::new(44)]);
    let worst = truth
        .iter()
        .zip(&direct)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f64::max);
    assert!(
        worst < 1e-5 * peak,
        "modal transient against direct integration: {worst:e} of {peak}"
    );
    // The channels: the reading times the gain is the torque, each in its own unit.
    let reading = |name: &str| {
        &synthetic
            .channels
            .iter()
            .find(|(s, _)| s.name == name)
            .unwrap()
            .1
    };
    for (n, t) in direct.iter().enumerate() {
        assert!((reading("sg_adapter")[n] - t).abs() < 1e-5 * peak);
        // k·(θ44 − θ43) = −T = polarity · 0.5 · 12 · r.
        assert!((-6.0 * reading("sg_reversed")[n] + t).abs() < 1e-5 * peak);
    }

    // Written and read back: MCAP (unit metadata per channel) and CSV (by name).
    let mcap = common::scratch_file("strain", "clean.mcap");
    let flight = synth::metadata(&clean_options(), &synthetic, "tests/strain.rs");
    synth::write_mcap(&mcap, &m, &synthetic, &flight, true).unwrap();
    let csv = common::scratch_file("strain", "clean.csv");
    synth::write_csv(&csv, &m, &synthetic).unwrap();
    for path in [&mcap, &csv] {
        let record = read_record(path, &ReadOptions::default()).unwrap();
        let series =
            convert::spring_torque(&record, &m, [JointId::new(43), JointId::new(44)]).unwrap();
        // The channels' names: MCAP topics, CSV columns.
        assert_eq!(series.sensors.len(), 2);
        assert_eq!(series.column_name(&m), "torque_43_44_in_lb");
        for (x, y) in series.torque.iter().zip(&direct) {
            assert!(
                (x - y).abs() < 1e-5 * peak,
                "{}: {x} against {y}",
                path.display()
            );
        }
    }
    let record = read_record(&mcap, &ReadOptions::default()).unwrap();
    let units: Vec<(&str, Option<&str>)> = record
        .channels
        .iter()
        .map(|c| (c.name.as_str(), c.unit.as_deref()))
        .collect();
    assert!(
        units.contains(&("/strain/adapter", Some("in*lb"))),
        "{units:?}"
    );
    assert!(
        units.contains(&("/strain/sg_reversed", Some("ft*lb"))),
        "{units:?}"
    );
    assert!(
        units.contains(&("/truth/torque_43_44", Some("in*lb"))),
        "{units:?}"
    );
}

#[test]
fn a_strain_channel_in_another_unit_is_converted_and_a_wrong_unit_refused() {
    let m = model(&ranger_with(GAUGE));
    let synthetic = synth::synthesize(&m, &clean_options()).unwrap();
    let path = common::scratch_file("strain", "units.mcap");
    let flight = synth::metadata(&clean_options(), &synthetic, "tests/strain.rs");
    synth::write_mcap(&path, &m, &synthetic, &flight, true).unwrap();
    let mut record = read_record(&path, &ReadOptions::default()).unwrap();
    let reference =
        convert::spring_torque(&record, &m, [JointId::new(43), JointId::new(44)]).unwrap();
    let gauge = record
        .channels
        .iter_mut()
        .find(|c| c.name == "/strain/adapter")
        .unwrap();
    // The same torque in N·m: the record's unit wins over the sensor's.
    for v in gauge.values.iter_mut() {
        *v /= TorqueUnit::NM.to_system(beco::units::System::InchPound);
    }
    gauge.unit = Some("N*m".into());
    let converted =
        convert::spring_torque(&record, &m, [JointId::new(43), JointId::new(44)]).unwrap();
    for (a, b) in converted.torque.iter().zip(&reference.torque) {
        assert!((a - b).abs() < 1e-9 * b.abs().max(1.0));
    }
    let gauge = record
        .channels
        .iter_mut()
        .find(|c| c.name == "/strain/adapter")
        .unwrap();
    gauge.unit = Some("g".into());
    let message = convert::spring_torque(&record, &m, [JointId::new(43), JointId::new(44)])
        .unwrap_err()
        .to_string();
    assert!(
        message.contains("/strain/adapter") && message.contains("torque unit"),
        "{message}"
    );
}

/// The vehicle that flew: the spacecraft branch and the adapter 3 % off the model, and
/// 20 % more damping (the records of a recovery test never come from the model that
/// interprets them).
pub fn flown(nominal: &Model) -> Model {
    let mut flown = nominal.clone();
    let index = |id| nominal.joint_index(id).unwrap();
    for (i, spring) in nominal.springs().iter().enumerate() {
        let ends = (
            nominal.joints()[spring.a].id.number(),
            nominal.joints()[spring.b].id.number(),
        );
        match ends {
            (44, 45) => flown.set_stiffness(i, spring.k * 1.03).unwrap(),
            (5, 43) => flown.set_stiffness(i, spring.k * 0.97).unwrap(),
            _ => {}
        }
    }
    let j45 = index(JointId::new(45));
    let inertia = nominal.joints()[j45].mass_inertia;
    flown.set_mass_inertia(j45, 0.97 * inertia).unwrap();
    let mut damping = nominal.damping().clone();
    damping.default_zeta *= 1.2;
    flown.set_damping(damping).unwrap();
    flown
}

fn record_of(model: &Model, seed: u64, snr_db: f64) -> (FlightRecord, Synthetic) {
    let options = SynthOptions {
        flight: format!("strain seed {seed}"),
        seed,
        snr_db,
        ..SynthOptions::default()
    };
    let synthetic = synth::synthesize(model, &options).unwrap();
    let path = common::scratch_file("strain", &format!("flown-{seed}-{snr_db}.mcap"));
    let flight = synth::metadata(&options, &synthetic, "tests/strain.rs");
    synth::write_mcap(&path, model, &synthetic, &flight, true).unwrap();
    (
        read_record(&path, &ReadOptions::default()).unwrap(),
        synthetic,
    )
}

/// The relative in-band error of the torque recovered from `outputs`, and the noise's
/// 1σ of it relative to the truth's RMS.
fn recover(nominal: &Model, outputs: &str, record: &FlightRecord, truth: &[f64]) -> (f64, f64) {
    let options = RecoveryOptions {
        output: outputs.into(),
        ..RecoveryOptions::default()
    };
    let band = options.band_hz;
    let recovery = Recoverer::new(nominal, options)
        .unwrap()
        .recover(record)
        .unwrap();
    assert!(
        recovery.warnings.is_empty(),
        "{outputs}: {:?}",
        recovery.warnings
    );
    let error = relative_band_error(&recovery.torque, truth, band, recovery.dt_s);
    let reference = beco::signal::band_limited_step(truth, band, recovery.dt_s);
    let rms = (reference.iter().map(|v| v * v).sum::<f64>() / reference.len() as f64).sqrt();
    (error, recovery.deconvolution.forcing_std / rms)
}

#[test]
fn torque_from_strain_alone_and_with_accelerometers() {
    // A gauge where the torque passes on its way to the spacecraft: the Agena base.
    let text =
        ranger_with("[[sensors]]\nname = \"sg_agena\"\nkind = \"strain\"\nspring = [4, 5]\n");
    let nominal = model(&text);
    let truth_model = flown(&nominal);
    for seed in [11, 12] {
        let (record, synthetic) = record_of(&truth_model, seed, 30.0);
        let truth = &synthetic.truth_torque;
        let (accel, accel_noise) = recover(&nominal, "adapter_accelerometers", &record, truth);
        let (strain, strain_noise) = recover(&nominal, "sg_agena", &record, truth);
        let (both, both_noise) = recover(&nominal, "43,sg_agena", &record, truth);
        let (spring, _) = recover(&nominal, "4-5", &record, truth);
        eprintln!(
            "seed {seed}: accelerometers {accel:.4} (noise {accel_noise:.4}), strain {strain:.4} (noise {strain_noise:.4}), both {both:.4} (noise {both_noise:.4})"
        );
        assert_eq!(strain, spring, "the gauge by name and by its spring");
        // Within the noise: the error is of the order of the noise's 1σ (a model 3 %
        // off adds its share).
        assert!(
            strain < 2.5 * strain_noise + 0.005,
            "strain {strain} against noise {strain_noise}"
        );
        assert!(
            accel < 2.5 * accel_noise + 0.005,
            "accelerometers {accel} against noise {accel_noise}"
        );
        // Together no worse than the better alone.
        assert!(
            both <= 1.05 * accel.min(strain),
            "both {both} against accelerometers {accel}, strain {strain}"
        );
        assert!(both_noise <= accel_noise.min(strain_noise) * 1.0001);

        // The same record as CSV, without the metadata's event time: the onset is
        // found in the strain channel alone (its quasi-static torque rises gradually).
        let csv = common::scratch_file("strain", &format!("flown-{seed}.csv"));
        synth::write_csv(&csv, &truth_model, &synthetic).unwrap();
        let from_csv = read_record(&csv, &ReadOptions::default()).unwrap();
        assert_eq!(from_csv.flight.event_time_ns, None);
        let (detected, _) = recover(&nominal, "sg_agena", &from_csv, truth);
        assert!(
            detected < 1.2 * strain + 0.002,
            "onset detected: {detected} against {strain} with the metadata"
        );
    }
}

/// A vehicle 2–3 % off the nominal in the adapter and payload springs with 25 % more
/// damping: records made without `beco synth` (the torque in closed form, the motion
/// by [`integrate_with_acceleration`], Gaussian noise at 30 dB against each channel's
/// RMS, written as CSV here) with the adapter accelerometer pair and a gauge on the
/// Agena base. `deconvolve`'s chain recovers the torque from each alone and from both
/// within the noise, the combination no worse than the better alone.
#[test]
fn records_of_an_independent_generator_are_recovered_within_the_noise() {
    use rand::SeedableRng;
    use rand_distr::{Distribution, Normal};
    let nominal = model(&ranger_with(
        "[[sensors]]\nname = \"sg_agena\"\nkind = \"strain\"\nspring = [4, 5]\n",
    ));
    let mut vehicle = nominal.clone();
    for (i, spring) in nominal.springs().iter().enumerate() {
        let ends = (
            nominal.joints()[spring.a].id.number(),
            nominal.joints()[spring.b].id.number(),
        );
        match ends {
            (44, 45) => vehicle.set_stiffness(i, spring.k * 0.97).unwrap(),
            (5, 43) => vehicle.set_stiffness(i, spring.k * 1.02).unwrap(),
            _ => {}
        }
    }
    let mut damping = nominal.damping().clone();
    damping.default_zeta *= 1.25;
    vehicle.set_damping(damping).unwrap();

    let (rate_hz, duration_s, onset_s) = (4000.0, 1.5, 0.4);
    let dt_s = 1.0 / rate_hz;
    let samples = (duration_s * rate_hz) as usize;
    // A cutoff: the thrust torque decays with a damped 66 Hz pulsation on it.
    let torque: Vec<f64> = (0..samples)
        .map(|n| {
            let tau = n as f64 * dt_s - onset_s;
            if tau <= 0.0 {
                return 0.0;
            }
            let pulsation = 0.3 * (-tau / 0.05).exp() * (std::f64::consts::TAU * 66.0 * tau).sin();
            9000.0 * (1.0 - (-tau / 0.002).exp()) * (-tau / 0.1).exp() * (1.0 + pulsation)
        })
        .collect();
    let (angles, accelerations) = integrate_with_acceleration(&vehicle, &torque, dt_s, 8);
    let (j4, j5, j43) = (
        vehicle.joint_index(JointId::new(4)).unwrap(),
        vehicle.joint_index(JointId::new(5)).unwrap(),
        vehicle.joint_index(JointId::new(43)).unwrap(),
    );
    let k = vehicle
        .springs()
        .iter()
        .find(|s| (s.a, s.b) == (j4, j5) || (s.a, s.b) == (j5, j4))
        .unwrap()
        .k;
    let names: Vec<String> = nominal.sensors().iter().map(|s| s.name.clone()).collect();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(41);
    let unit = Normal::new(0.0, 1.0).unwrap();
    let columns: Vec<Vec<f64>> = vehicle
        .sensors()
        .iter()
        .map(|sensor| {
            let gain = convert::sensor_gain(&vehicle, sensor);
            let clean: Vec<f64> = match sensor.kind {
                SensorKind::Accelerometer { .. } => {
                    accelerations.iter().map(|a| a[j43] / gain).collect()
                }
                SensorKind::Strain { .. } => {
                    angles.iter().map(|t| k * (t[j4] - t[j5]) / gain).collect()
                }
            };
            let rms = (clean.iter().map(|v| v * v).sum::<f64>() / clean.len() as f64).sqrt();
            let sigma = rms / 10f64.powf(30.0 / 20.0);
            clean
                .iter()
                .map(|v| v + sigma * unit.sample(&mut rng))
                .collect()
        })
        .collect();
    let mut text = format!("time_s,{}\n", names.join(","));
    for n in 0..samples {
        text += &format!("{:.9}", n as f64 * dt_s);
        for column in &columns {
            text += &format!(",{:e}", column[n]);
        }
        text.push('\n');
    }
    let path = common::scratch_file("strain", "independent.csv");
    std::fs::write(&path, text).unwrap();
    let record = read_record(&path, &ReadOptions::default()).unwrap();
    let (accel, accel_noise) = recover(&nominal, "43", &record, &torque);
    let (strain, strain_noise) = recover(&nominal, "sg_agena", &record, &torque);
    let (both, both_noise) = recover(&nominal, "43,sg_agena", &record, &torque);
    eprintln!(
        "independent records: accelerometers {accel:.4} (noise {accel_noise:.4}), strain {strain:.4} (noise {strain_noise:.4}), both {both:.4} (noise {both_noise:.4})"
    );
    for (what, error, noise) in [
        ("accelerometers", accel, accel_noise),
        ("strain", strain, strain_noise),
        ("both", both, both_noise),
    ] {
        assert!(
            error < 2.5 * noise + 0.005,
            "{what}: {error} against noise {noise}"
        );
    }
    assert!(
        both <= 1.05 * accel.min(strain),
        "both {both} against accelerometers {accel}, strain {strain}"
    );
}
