//! `beco sensors`: the predicted recovery error of a sensor against the error measured
//! on synthetic records of a perturbed vehicle (3 % off at the adapter and spacecraft,
//! 20 % more damping; the prediction knows only the nominal model), within a factor of
//! 1.5 at every place tried and in the same order, both by the chain run on the
//! vehicle's records and by the in-band form the Monte Carlo uses; nodal points against
//! a bisection of the mode shape; the command's outputs.

use crate::strain::flown;

use beco::flight::{read_record, ReadOptions};
use beco::model::{JointId, LoadOptions, Model};
use beco::pipeline::placement::{self, Place, PlacementOptions, Predictor};
use beco::pipeline::{Recoverer, RecoveryOptions};
use beco::signal::relative_band_error;
use beco::synth::{self, SynthOptions};

fn ranger() -> Model {
    Model::load(
        crate::common::spec_path("ranger_final.toml"),
        LoadOptions::default(),
    )
    .unwrap()
}

/// Places spread along the vehicle, good and bad for both kinds.
fn places() -> Vec<Place> {
    let acc = |joint| Place::Accelerometer {
        joint: JointId::new(joint),
    };
    let sg = |a, b| Place::Strain {
        spring: [JointId::new(a), JointId::new(b)],
    };
    vec![
        acc(1),
        acc(3),
        acc(13),
        acc(36),
        acc(46),
        sg(1, 2),
        sg(6, 7),
        sg(25, 26),
        sg(43, 44),
        sg(41, 46),
    ]
}

const SEEDS: [u64; 3] = [3, 4, 5];
const SNR_DB: f64 = 30.0;

/// The error measured on a record of `truth` (named `vehicle` in the record's file name)
/// with one sensor at `place`, recovered with the nominal model.
fn measured(nominal: &Model, truth: &Model, vehicle: &str, place: &Place, seed: u64) -> f64 {
    let sensor = placement::sensor_at(nominal, place);
    let truth = truth.with_sensors(vec![sensor.clone()]).unwrap();
    let options = SynthOptions {
        seed,
        snr_db: SNR_DB,
        lateral_g: 0.0,
        bits: 0,
        // The unit-gain accelerometer reads rad/s² as "g": no converter clips it.
        full_scale_g: 1e9,
        ..SynthOptions::default()
    };
    let synthetic = synth::synthesize(&truth, &options).unwrap();
    let path =
        crate::common::scratch_file("sensors", &format!("{vehicle}-{}-{seed}.mcap", sensor.name));
    let flight = synth::metadata(&options, &synthetic, "tests/sensors.rs");
    synth::write_mcap(&path, &truth, &synthetic, &flight, true).unwrap();
    let record = read_record(&path, &ReadOptions::default()).unwrap();
    let _ = std::fs::remove_file(&path);
    let interpreter = nominal.with_sensors(vec![sensor]).unwrap();
    let recovery_options = RecoveryOptions {
        output: "all".into(),
        ..RecoveryOptions::default()
    };
    let band = recovery_options.band_hz;
    let recovery = Recoverer::new(&interpreter, recovery_options)
        .unwrap()
        .recover(&record)
        .unwrap();
    relative_band_error(
        &recovery.torque,
        &synthetic.truth_torque,
        band,
        recovery.dt_s,
    )
}

/// Ranks (0 = smallest) of `values`.
fn ranks(values: &[f64]) -> Vec<f64> {
    let mut order: Vec<usize> = (0..values.len()).collect();
    order.sort_by(|&a, &b| values[a].total_cmp(&values[b]));
    let mut ranks = vec![0.0; values.len()];
    for (rank, &i) in order.iter().enumerate() {
        ranks[i] = rank as f64;
    }
    ranks
}

fn spearman(a: &[f64], b: &[f64]) -> f64 {
    let (ra, rb) = (ranks(a), ranks(b));
    let n = a.len() as f64;
    let d2: f64 = ra.iter().zip(&rb).map(|(x, y)| (x - y).powi(2)).sum();
    1.0 - 6.0 * d2 / (n * (n * n - 1.0))
}

#[test]
fn predicted_error_agrees_with_the_error_measured_on_a_perturbed_vehicle() {
    let nominal = ranger();
    let truth = flown(&nominal);
    let places = places();
    let mut predicted = vec![0.0; places.len()];
    let mut in_band = vec![0.0; places.len()];
    let mut measured_rms = vec![0.0; places.len()];
    let all: Vec<usize> = (0..places.len()).collect();
    for &seed in &SEEDS {
        let options = PlacementOptions {
            seed,
            snr_db: SNR_DB,
            ..PlacementOptions::default()
        };
        let predictor = Predictor::with_truth(&nominal, &truth, &options, places.clone()).unwrap();
        let band = predictor.predict_vehicle(&truth, &all).unwrap();
        for (i, place) in places.iter().enumerate() {
            predicted[i] += predictor.predict(&[i], &[1]).unwrap().error.powi(2);
            in_band[i] += band[i].powi(2);
            measured_rms[i] += measured(&nominal, &truth, "flown", place, seed).powi(2);
        }
    }
    let k = SEEDS.len() as f64;
    let rms = |sums: &[f64]| -> Vec<f64> { sums.iter().map(|p| (p / k).sqrt()).collect() };
    let measured = rms(&measured_rms);
    for (how, predicted) in [("chain", rms(&predicted)), ("in-band", rms(&in_band))] {
        for ((place, p), m) in places.iter().zip(&predicted).zip(&measured) {
            eprintln!(
                "{how:<8} {:<10} predicted {p:.4} measured {m:.4} ratio {:.3}",
                place.label(),
                p / m
            );
        }
        for ((place, p), m) in places.iter().zip(&predicted).zip(&measured) {
            let ratio = p / m;
            assert!(
                (1.0 / 1.5..=1.5).contains(&ratio),
                "{how} {}: predicted {p:.4} against measured {m:.4}",
                place.label()
            );
        }
        let rho = spearman(&predicted, &measured);
        assert!(rho >= 0.8, "{how}: rank correlation {rho:.3}");
    }
}

/// Vehicles of the Ranger final spec's `[uncertainty]` (the 200 that `beco sensors
/// --monte-carlo 200` draws, by index) whose fourth mode (67.5 Hz) is damped far less
/// than the model's, so that their records still ring at the end, where the chain
/// continues them with a fit of the model's modes: the adapter gauges' worst cases.
const UNDER_DAMPED: [usize; 2] = [4, 50];

/// On those vehicles, the Monte Carlo's in-band figure for the adapter gauges against
/// the chain run on each vehicle's noise-free records and against the error measured on
/// `beco synth` records of the vehicle (its own model, drawn from the uncertainty) read
/// with the nominal spec: within a factor of 1.5 of both, at seeds 3, 4 and 5 (RMS over
/// the seeds, as above).
#[test]
fn the_monte_carlo_figure_holds_where_the_record_still_rings_at_its_end() {
    let nominal = ranger();
    let modes = beco::modal::solve(&nominal).unwrap();
    let distribution =
        beco::update::Distribution::of_spec(&nominal, modes.len() - modes.rigid_count).unwrap();
    let drawn = distribution.sample(200, PlacementOptions::default().seed);
    let places = [
        Place::Strain {
            spring: [JointId::new(5), JointId::new(43)],
        },
        Place::Strain {
            spring: [JointId::new(43), JointId::new(44)],
        },
    ];
    let all: Vec<usize> = (0..places.len()).collect();
    for v in UNDER_DAMPED {
        let vehicle = distribution.model_at(&drawn[v]).unwrap();
        let mut sums = [[0.0; 3]; 2];
        for &seed in &SEEDS {
            let options = PlacementOptions {
                seed,
                snr_db: SNR_DB,
                ..PlacementOptions::default()
            };
            let predictor =
                Predictor::with_truth(&nominal, &vehicle, &options, places.to_vec()).unwrap();
            let in_band = predictor.predict_vehicle(&vehicle, &all).unwrap();
            for (i, place) in places.iter().enumerate() {
                let chain = predictor.predict(&[i], &[1]).unwrap().error;
                let measured = measured(&nominal, &vehicle, &format!("vehicle{v}"), place, seed);
                for (sum, value) in sums[i].iter_mut().zip([in_band[i], chain, measured]) {
                    *sum += value * value;
                }
            }
        }
        for (place, sum) in places.iter().zip(sums) {
            let [in_band, chain, measured] = sum.map(|s| (s / SEEDS.len() as f64).sqrt());
            eprintln!(
                "vehicle {v} {}: in-band {in_band:.4} chain {chain:.4} measured {measured:.4}",
                place.label()
            );
            for (what, other) in [("chain", chain), ("measured", measured)] {
                let ratio = in_band / other;
                assert!(
                    (1.0 / 1.5..=1.5).contains(&ratio),
                    "vehicle {v} {}: in-band {in_band:.4} against the {what}'s {other:.4}",
                    place.label()
                );
            }
        }
    }
}

/// The Monte Carlo's in-band figure of a vehicle against the chain run on that
/// vehicle's noise-free records (its own RMS setting each output's noise, the
/// regularized inverse's noise in closed form): on vehicles 0, 4 and 50 of the 200 that
/// `beco sensors --monte-carlo 200` draws (4 and 50 still ring at the record's end), at
/// every place tried, within 7.5 % (worst 6.7 %, vehicle 50's adapter gauges; with the
/// model's record's noise level for every vehicle it was 15 %, vehicle 4's).
#[test]
fn the_monte_carlo_figure_is_the_chain_on_each_vehicle() {
    let nominal = ranger();
    let modes = beco::modal::solve(&nominal).unwrap();
    let distribution =
        beco::update::Distribution::of_spec(&nominal, modes.len() - modes.rigid_count).unwrap();
    let options = PlacementOptions::default();
    let drawn = distribution.sample(200, options.seed);
    let mut places = places();
    places.push(Place::Strain {
        spring: [JointId::new(5), JointId::new(43)],
    });
    let all: Vec<usize> = (0..places.len()).collect();
    let mut worst: f64 = 0.0;
    for v in [0, 4, 50] {
        let vehicle = distribution.model_at(&drawn[v]).unwrap();
        let predictor =
            Predictor::with_truth(&nominal, &vehicle, &options, places.clone()).unwrap();
        let in_band = predictor.predict_vehicle(&vehicle, &all).unwrap();
        for (i, place) in places.iter().enumerate() {
            let chain = predictor.predict(&[i], &[1]).unwrap().error;
            let ratio = in_band[i] / chain;
            eprintln!(
                "vehicle {v} {:<10} in-band {:.5} chain {chain:.5} ratio {ratio:.5}",
                place.label(),
                in_band[i]
            );
            worst = worst.max((ratio - 1.0).abs());
        }
    }
    eprintln!("worst |in-band/chain - 1| {worst:.5}");
    assert!(worst < 0.075, "in-band against the chain: worst {worst}");
}

/// A free-free chain of `n` equal joints one station apart: mode `r` is
/// `cos(rπ(j − ½)/n)`, with `r` nodes at `j = (2q + 1)n/(2r) + ½`.
#[test]
fn nodal_points_of_a_uniform_chain_are_where_its_cosine_modes_vanish() {
    let n = 24;
    let mut text = String::from("name = \"chain\"\n");
    for j in 1..=n {
        text += &format!("[[joints]]\nid = {j}\nstation = {j}.0\ninertia = 386.0\n");
    }
    for j in 1..n {
        text += &format!("[[springs]]\nbetween = [{j}, {}]\nk = 1.0e6\n", j + 1);
    }
    let model = Model::from_spec_str(&text, "chain", LoadOptions::default()).unwrap();
    let modes = beco::modal::solve(&model).unwrap();
    let line = beco::plot::main_line(&model);
    for r in 1..=4 {
        let nodes = placement::nodal_points(&model, &modes, modes.rigid_count + r - 1, &line);
        assert_eq!(nodes.len(), r, "mode {r}: {nodes:?}");
        for (q, node) in nodes.iter().enumerate() {
            let exact = (2 * q + 1) as f64 * n as f64 / (2 * r) as f64 + 0.5;
            // Linear between joints: off by at most the curvature over one spacing.
            assert!(
                (node - exact).abs() < 0.02,
                "mode {r} node {q}: {node} against {exact}"
            );
        }
    }
}

#[test]
fn the_sensors_command_ranks_places_and_refuses_what_it_cannot_do() {
    let spec = crate::common::spec_path("ranger_final.toml");
    let beco = env!("CARGO_BIN_EXE_beco");
    let out = std::process::Command::new(beco)
        .args([
            "sensors",
            spec.to_str().unwrap(),
            "--candidates",
            "springs",
            "--count",
            "2",
        ])
        .args(["--format", "json", "--snr-db", "20"])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let candidates = v["candidates"].as_array().unwrap();
    let model = ranger();
    assert_eq!(candidates.len(), model.springs().len());
    assert!(candidates.iter().all(|c| c["place"]["strain"].is_object()));
    let errors: Vec<f64> = candidates
        .iter()
        .map(|c| c["predicted_error"].as_f64().unwrap())
        .collect();
    let best = v["best_single"].as_u64().unwrap() as usize;
    assert!(errors.iter().all(|e| *e >= errors[best]));
    assert_eq!(v["best_set"]["members"].as_array().unwrap().len(), 2);
    assert!(
        v["best_pair"]["predicted_error"].as_f64().unwrap() <= errors[best],
        "a pair is no worse than its better member"
    );
    assert!(v["flown"]["predicted_error"].as_f64().unwrap() > 0.0);
    assert_eq!(
        v["modes"].as_array().unwrap().len(),
        10,
        "ten modes below 200 Hz"
    );
    // The spec's [uncertainty] puts a floor under the nominal numbers, and says so.
    let floor = &v["model_floor"];
    let nominal = floor["nominal"].as_f64().unwrap();
    assert_eq!(nominal, errors[best]);
    assert!(
        floor["spread"]["median"].as_f64().unwrap() > 1.25 * nominal,
        "{floor}"
    );
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        stderr.contains("optimistic") && stderr.contains("[uncertainty]"),
        "{stderr}"
    );
    assert_eq!(v["warnings"].as_array().unwrap().len(), 1);
    assert!(candidates.iter().any(|c| c["branch"].as_u64().unwrap() > 0));

    let csv = std::process::Command::new(beco)
        .args([
            "sensors",
            spec.to_str().unwrap(),
            "--candidates",
            "joints",
            "--format",
            "csv",
        ])
        .output()
        .unwrap();
    assert!(csv.status.success());
    let text = String::from_utf8(csv.stdout).unwrap();
    assert!(text.starts_with("kind,place,station,predicted_error"));
    assert_eq!(
        text.lines().count() - 1,
        model
            .joints()
            .iter()
            .filter(|j| j.mass_inertia > 0.0)
            .count()
    );
    // Every row has the header's columns; the Monte Carlo's are empty without one and
    // filled with one.
    for (monte_carlo, filled) in [("0", false), ("3", true)] {
        let out = std::process::Command::new(beco)
            .args(["sensors", spec.to_str().unwrap(), "--candidates", "springs"])
            .args(["--format", "csv", "--monte-carlo", monte_carlo])
            .output()
            .unwrap();
        assert!(out.status.success());
        let text = String::from_utf8(out.stdout).unwrap();
        let mut lines = text.lines();
        let header: Vec<&str> = lines.next().unwrap().split(',').collect();
        let median = header.iter().position(|h| *h == "mc_median").unwrap();
        for line in lines {
            let fields: Vec<&str> = line.split(',').collect();
            assert_eq!(fields.len(), header.len(), "{line}");
            assert_eq!(fields[median].parse::<f64>().is_ok(), filled, "{line}");
        }
    }

    for bad in [
        &["--snr-db", "nan"][..],
        &["--band", "0:5000"],
        &["--count", "0"],
    ] {
        let out = std::process::Command::new(beco)
            .args(["sensors", spec.to_str().unwrap()])
            .args(bad)
            .output()
            .unwrap();
        assert!(!out.status.success(), "{bad:?} accepted");
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert!(!stderr.contains("panicked"), "{stderr}");
    }
}

/// The predictor plans once (one recoverer for every place, a set's deconvolution a
/// subset of its plan, each place prepared and transformed once per vehicle); the
/// oracle is the chain itself, run the slow way: a `beco synth` record of the sensors
/// alone (noise 300 dB down), recovered by a recoverer of the set, its error against
/// the synthetic truth and its noise σ. They agree for single sensors of both kinds, a
/// pair and a mixed set of three. The in-band form (the Monte Carlo's), given the model
/// as the vehicle, gives each single sensor's error of the chain to 1 %.
#[test]
fn the_planned_predictor_is_the_recovery_chain() {
    let nominal = ranger();
    let places = places();
    let options = PlacementOptions::default();
    let predictor = Predictor::new(&nominal, &options, places.clone()).unwrap();
    let all: Vec<usize> = (0..places.len()).collect();
    for (i, in_band) in predictor
        .predict_vehicle(&nominal, &all)
        .unwrap()
        .iter()
        .enumerate()
    {
        let chain = predictor.predict(&[i], &[1]).unwrap().error;
        assert!(
            (in_band / chain - 1.0).abs() < 0.01,
            "{}: in-band {in_band} against the chain's {chain}",
            places[i].label()
        );
    }
    let sets: [&[usize]; 5] = [&[0], &[6], &[5, 2], &[8, 3, 9], &[4]];
    for set in sets {
        let sensors: Vec<_> = set
            .iter()
            .map(|&i| placement::sensor_at(&nominal, &places[i]))
            .collect();
        let model = nominal.with_sensors(sensors).unwrap();
        let synth_options = SynthOptions {
            seed: options.seed,
            snr_db: 300.0,
            lateral_g: 0.0,
            bits: 0,
            full_scale_g: 1e9,
            ..SynthOptions::default()
        };
        let synthetic = synth::synthesize(&model, &synth_options).unwrap();
        let dir = std::env::temp_dir().join(format!("beco-planned-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join(format!("{set:?}.mcap").replace([' ', ',', '[', ']'], "_"));
        let flight = synth::metadata(&synth_options, &synthetic, "tests/sensors.rs");
        synth::write_mcap(&path, &model, &synthetic, &flight, true).unwrap();
        let record = read_record(&path, &ReadOptions::default()).unwrap();
        let _ = std::fs::remove_file(&path);
        let recovery_options = RecoveryOptions {
            output: "all".into(),
            ..RecoveryOptions::default()
        };
        let band = recovery_options.band_hz;
        let recoverer = Recoverer::new(&model, recovery_options).unwrap();
        // Noise per output at 30 dB against its own RMS, outputs as `all` orders them.
        let clean = recoverer.recover(&record).unwrap();
        let snr = 10f64.powf(options.snr_db / 20.0);
        let noise: Vec<f64> = clean
            .outputs
            .iter()
            .map(|o| {
                let rms = (o.measured.iter().map(|x| x * x).sum::<f64>() / o.measured.len() as f64)
                    .sqrt();
                rms / snr
            })
            .collect();
        let expected = recoverer.recover_expected(&record, &noise).unwrap();
        let bias = relative_band_error(
            &expected.torque,
            &synthetic.truth_torque,
            band,
            expected.dt_s,
        );
        let truth_band =
            beco::signal::band_limited_step(&synthetic.truth_torque, band, expected.dt_s);
        let norm = truth_band.iter().map(|t| t * t).sum::<f64>().sqrt();
        let noise_error =
            (truth_band.len() as f64).sqrt() * expected.deconvolution.forcing_std / norm;
        let predicted = predictor.predict(set, &vec![1; set.len()]).unwrap();
        // To 10⁻⁶ of the predicted error (a bias far below the noise is λ's round-off).
        let close = |a: f64, b: f64| (a - b).abs() < 1e-6 * predicted.error;
        assert!(
            close(predicted.bias_error, bias) && close(predicted.noise_error, noise_error),
            "{set:?}: planned bias {} noise {} against the chain's {bias} {noise_error}",
            predicted.bias_error,
            predicted.noise_error
        );
        // λ at the bottom of a flat GCV moves with the record's round-off (and the
        // 300 dB noise); the errors above do not.
        let lambda = expected.deconvolution.lambda_relative;
        assert!(
            (predicted.lambda_relative / lambda - 1.0).abs() < 1e-3,
            "{set:?}: λ {} against {lambda}",
            predicted.lambda_relative
        );
    }
}
