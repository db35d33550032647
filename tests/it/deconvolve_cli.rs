//! `beco deconvolve` on a shipped synthetic record, against the record's own truth.

use crate::common;

#[test]
fn recovers_the_torque_of_a_synthetic_flight() {
    let out = std::env::temp_dir().join(format!("beco-deconvolve-{}.csv", std::process::id()));
    let output = common::beco(&[
        "deconvolve",
        "flight_data/ranger_vi.mcap",
        "--spec",
        "specs/ranger_final.toml",
        "--format",
        "json",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(
        output.status.success(),
        "{}",
        String::from_utf8_lossy(&output.stderr)
    );
    let summary: serde_json::Value = serde_json::from_slice(&output.stdout).unwrap();
    assert_eq!(summary["criterion"], "gcv");
    let text = std::fs::read_to_string(&out).unwrap();
    let torque: Vec<f64> = text
        .lines()
        .skip(1)
        .map(|l| l.split(',').nth(1).unwrap().parse().unwrap())
        .collect();
    let record = beco::flight::read_record(
        std::path::Path::new(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/flight_data/ranger_vi.mcap"
        )),
        &beco::flight::ReadOptions::default(),
    )
    .unwrap();
    let truth = &record.channel("/truth/torque").unwrap().values;
    // Compare the settled torque after the thrust decay (0.7–1.2 s), where the band
    // limit does not matter: the recovered level is the truth's within 10 %.
    let mean = |x: &[f64]| x.iter().sum::<f64>() / x.len() as f64;
    let (a, b) = (mean(&torque[2800..4800]), mean(&truth[2800..4800]));
    assert!(
        (a - b).abs() < 0.1 * b.abs(),
        "recovered {a} against truth {b}"
    );
}

#[test]
fn bad_lambda_and_band_are_usage_errors() {
    for args in [["--lambda", "often"], ["--band", "300:100"]] {
        let output = common::beco(&[
            "deconvolve",
            "flight_data/ranger_vi.mcap",
            "--spec",
            "specs/ranger_final.toml",
            args[0],
            args[1],
        ]);
        assert_eq!(
            output.status.code(),
            Some(2),
            "{}",
            String::from_utf8_lossy(&output.stderr)
        );
    }
}

mod recovery {
    //! `Recoverer` on the shipped records, against each record's own truth.

    use beco::flight::{read_record, FlightRecord, ReadOptions};
    use beco::model::{LoadOptions, Model};
    use beco::pipeline::recover::{
        detect_onset, EndTreatment, OnsetSource, Outputs, Preprocessing,
    };
    use beco::pipeline::{Recoverer, RecoveryOptions};
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;
    use rand_distr::{Distribution, Normal};
    use std::path::Path;

    const RECORDS: [&str; 4] = ["ranger_vi", "ranger_vii", "ranger_viii", "ranger_ix"];

    fn model() -> Model {
        Model::load(
            concat!(env!("CARGO_MANIFEST_DIR"), "/specs/ranger_final.toml"),
            LoadOptions::default(),
        )
        .unwrap()
    }

    fn record(name: &str) -> FlightRecord {
        let path = format!("{}/flight_data/{name}.mcap", env!("CARGO_MANIFEST_DIR"));
        read_record(Path::new(&path), &ReadOptions::default()).unwrap()
    }

    fn error(recoverer: &Recoverer, record: &FlightRecord) -> f64 {
        let recovery = recoverer.recover(record).unwrap();
        beco::signal::relative_band_error(
            &recovery.torque,
            &record.channel("/truth/torque").unwrap().values,
            recoverer.options().band_hz,
            recovery.dt_s,
        )
    }

    fn with_end(end: EndTreatment) -> Recoverer {
        Recoverer::new(&model(), RecoveryOptions::default())
            .unwrap()
            .with_preprocessing(Preprocessing {
                end,
                ..Preprocessing::default()
            })
    }

    #[test]
    fn end_continuation_recovers_the_step_far_better_than_the_taper() {
        let (free, taper) = (
            with_end(EndTreatment::FreeDecay),
            with_end(EndTreatment::Taper),
        );
        for name in RECORDS {
            let record = record(name);
            let (e_free, e_taper) = (error(&free, &record), error(&taper, &record));
            assert!(e_free < 0.08, "{name}: in-band error {e_free}");
            assert!(
                e_free < 0.5 * e_taper,
                "{name}: {e_free} against taper {e_taper}"
            );
        }
    }

    #[test]
    fn onset_is_detected_and_reported_with_the_metadata() {
        let recoverer = with_end(EndTreatment::FreeDecay);
        for name in RECORDS {
            let mut record = record(name);
            let recovery = recoverer.recover(&record).unwrap();
            assert_eq!(recovery.onset_source, OnsetSource::Metadata);
            assert_eq!(recovery.metadata_onset_ns, Some(500_000_000));
            let detected = recovery.detected_onset_ns.unwrap();
            // The synthetic BECO is at 0.5 s; the data show it within 20 ms.
            assert!(
                (detected - 500_000_000).abs() < 20_000_000,
                "{name}: detected at {detected} ns"
            );
            assert!(recovery.warnings.is_empty(), "{:?}", recovery.warnings);
            // The re-predicted θ̈43 matches the measured record to within the noise.
            let r = &recovery.deconvolution;
            assert!(
                r.residual_rms < 1.3 * r.noise_rms,
                "{name}: {} vs {}",
                r.residual_rms,
                r.noise_rms
            );
            // The noise estimate against the truth's (measured minus noise-free θ̈43).
            let truth = &record.channel("/truth/theta43_ddot").unwrap().values;
            let noise: f64 = (recovery
                .primary()
                .measured
                .iter()
                .zip(truth)
                .map(|(m, t)| (m - t).powi(2))
                .sum::<f64>()
                / truth.len() as f64)
                .sqrt();
            assert!(
                (r.noise_rms / noise - 1.0).abs() < 0.25,
                "{name}: noise {} against {noise}",
                r.noise_rms
            );

            // Without the metadata's event time, the detected onset is used.
            record.flight.event_time_ns = None;
            let alone = recoverer.recover(&record).unwrap();
            assert_eq!(alone.onset_source, OnsetSource::Detected);
            // (Its noise reference is then the first tenth, not all of the pre-event part,
            // so the detection may move by a few samples.)
            assert!(
                (alone.onset_ns - detected).abs() <= 5_000_000,
                "{name}: {} against {detected}",
                alone.onset_ns
            );
            // A wrong event time is reported.
            record.flight.event_time_ns = Some(200_000_000);
            let wrong = recoverer.recover(&record).unwrap();
            assert_eq!(wrong.onset_source, OnsetSource::Metadata);
            assert!(
                wrong.warnings.iter().any(|w| w.contains("metadata")),
                "{:?}",
                wrong.warnings
            );
        }
    }

    #[test]
    fn detect_onset_on_seeded_noise() {
        let mut rng = ChaCha8Rng::seed_from_u64(77);
        let normal = Normal::new(0.0, 1.0).unwrap();
        let noise: Vec<f64> = (0..20_000).map(|_| normal.sample(&mut rng)).collect();
        // Noise alone: no onset.
        assert_eq!(detect_onset(&noise, 2000, 6.0), None);
        // A ramp from sample 8000 to 40σ over 400 samples, then held.
        let signal: Vec<f64> = noise
            .iter()
            .enumerate()
            .map(|(n, v)| v + 40.0 * ((n as f64 - 8000.0) / 400.0).clamp(0.0, 1.0))
            .collect();
        let onset = detect_onset(&signal, 2000, 6.0).unwrap();
        assert!((8000..8030).contains(&onset), "onset {onset}");
    }

    #[test]
    fn per_channel_least_squares_matches_the_combined_joint() {
        // Channels 12 and 11 through their own gains, equal noise: the least-squares
        // torque is close to that of their combination.
        let joint = with_end(EndTreatment::FreeDecay);
        let channels = with_end(EndTreatment::FreeDecay)
            .with_outputs(Outputs::PerChannel)
            .unwrap();
        let record = record("ranger_vi");
        let (a, b) = (error(&joint, &record), error(&channels, &record));
        assert!(b < 1.2 * a + 0.01, "per channel {b} against combined {a}");
        let recovery = channels.recover(&record).unwrap();
        assert_eq!(
            recovery.output_names(),
            ["theta43_ddot_ch12", "theta43_ddot_ch11"]
        );
        assert_eq!(recovery.deconvolution.output_weights.len(), 2);
    }
}

#[test]
fn several_records_one_row_each_and_derived_files() {
    let dir = std::env::temp_dir().join(format!("beco-deconvolve-many-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let out = dir.join("torque.mcap");
    let plot = dir.join("torque.svg");
    let output = common::beco(&[
        "deconvolve",
        "flight_data/ranger_vi.mcap",
        "flight_data/ranger_vii.mcap",
        "--spec",
        "specs/ranger_final.toml",
        "--format",
        "json",
        "--out",
        out.to_str().unwrap(),
        "--plot",
        plot.to_str().unwrap(),
    ]);
    assert!(
        output.status.success(),
        "{}",
        String::from_utf8_lossy(&output.stderr)
    );
    let rows: serde_json::Value = serde_json::from_slice(&output.stdout).unwrap();
    let rows = rows.as_array().unwrap();
    assert_eq!(rows.len(), 2);
    assert_eq!(rows[0]["onset_source"], "metadata");
    for name in ["ranger_vi", "ranger_vii"] {
        let svg = std::fs::read_to_string(dir.join(format!("torque_{name}.svg"))).unwrap();
        assert!(svg.starts_with("<svg") || svg.contains("<svg"));
        let derived = beco::flight::read_record(
            &dir.join(format!("torque_{name}.mcap")),
            &beco::flight::ReadOptions::default(),
        )
        .unwrap();
        for topic in [
            "/derived/torque_41_in_lb",
            "/derived/torque_41_std_in_lb",
            "/derived/theta43_ddot",
            "/derived/theta43_ddot_predicted",
        ] {
            assert_eq!(
                derived.channel(topic).map(|c| c.len()),
                Some(6000),
                "{topic}"
            );
        }
        assert!(derived.spec_text.is_some());
        assert_eq!(derived.flight.event_time_ns, Some(500_000_000));
    }
    // CSV: the band columns.
    let csv = dir.join("one.csv");
    let output = common::beco(&[
        "deconvolve",
        "flight_data/ranger_viii.mcap",
        "--spec",
        "specs/ranger_final.toml",
        "--per-channel",
        "--out",
        csv.to_str().unwrap(),
    ]);
    assert!(
        output.status.success(),
        "{}",
        String::from_utf8_lossy(&output.stderr)
    );
    let text = std::fs::read_to_string(&csv).unwrap();
    assert!(text.starts_with(
        "time_s,torque_41_in_lb,torque_41_std_in_lb,torque_41_lo_in_lb,torque_41_hi_in_lb\n"
    ));
    let _ = std::fs::remove_dir_all(&dir);
}
