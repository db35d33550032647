//! Test specifications and synthesized test transients (issue 6, items 4 and 5): the
//! tolerance factor against published tables and a Monte Carlo coverage count, the
//! envelopes, the straight-line smoothing against a known piecewise-linear truth, and the
//! synthesized transient's SRS recomputed independently of the synthesis iteration.

use beco::flight::{convert, read_record, ReadOptions};
use beco::model::JointId;
use beco::plot::SpecPlot;
use beco::shock::{
    self, maximum_envelope, normal_tolerance_factor, smooth, synthesize, tolerance_limit,
    Breakpoint, EnvelopeKind, LogLogLine, ShakerLimits, ShockError, SmoothingOptions, SpecOptions,
    Specification, SrsOptions, SrsPlan, SynthesisOptions,
};
use beco::{LoadOptions, Model};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};

/// One-sided normal tolerance factors, 95 % coverage at 95 % confidence (Natrella,
/// NBS Handbook 91, Table A-7; the NIST/SEMATECH e-Handbook §7.2.6.3).
const K_95_95: [(usize, f64); 8] = [
    (3, 7.656),
    (4, 5.144),
    (5, 4.203),
    (6, 3.708),
    (7, 3.399),
    (8, 3.187),
    (10, 2.911),
    (20, 2.396),
];

/// P95/50 factors as tabulated to two decimals (NASA-HDBK-7005, Table 4.3; Piersol).
const K_95_50: [(usize, f64); 9] = [
    (2, 2.34),
    (3, 1.94),
    (4, 1.83),
    (5, 1.78),
    (6, 1.75),
    (7, 1.73),
    (8, 1.72),
    (9, 1.71),
    (10, 1.70),
];

#[test]
fn tolerance_factors_match_the_published_tables() {
    for (n, k) in K_95_95 {
        let got = normal_tolerance_factor(n, 0.95, 0.95).unwrap();
        assert!((got - k).abs() < 1.5e-3, "95/95 n = {n}: {got} against {k}");
    }
    for (n, k) in K_95_50 {
        let got = normal_tolerance_factor(n, 0.95, 0.50).unwrap();
        assert!((got - k).abs() < 6e-3, "95/50 n = {n}: {got} against {k}");
    }
    // Many samples: k tends to z_0.95.
    let large = normal_tolerance_factor(10_000, 0.95, 0.50).unwrap();
    assert!((large - 1.644854).abs() < 1e-3, "{large}");
}

#[test]
fn tolerance_limits_cover_with_the_stated_confidence() {
    // The limit m + k·s of n normal samples exceeds the population's 95 % point
    // (z = 1.6449) in a fraction `confidence` of repeated experiments.
    let mut rng = ChaCha8Rng::seed_from_u64(42);
    let trials = 20_000;
    for (n, confidence) in [(2, 0.5), (4, 0.5), (4, 0.95), (10, 0.5)] {
        let k = normal_tolerance_factor(n, 0.95, confidence).unwrap();
        let covered = (0..trials)
            .filter(|_| {
                let x: Vec<f64> = (0..n).map(|_| StandardNormal.sample(&mut rng)).collect();
                let m = x.iter().sum::<f64>() / n as f64;
                let s = (x.iter().map(|v| (v - m).powi(2)).sum::<f64>() / (n - 1) as f64).sqrt();
                m + k * s >= 1.644_853_6
            })
            .count() as f64
            / trials as f64;
        // Binomial standard deviation at most 0.0036.
        assert!((covered - confidence).abs() < 0.015, "n = {n}: {covered}");
    }
}

#[test]
fn one_flight_has_no_tolerance_limit() {
    assert_eq!(
        normal_tolerance_factor(1, 0.95, 0.5).unwrap_err(),
        ShockError::TooFewFlights {
            count: 1,
            needed: 2
        }
    );
    let f = [10.0, 20.0];
    let flights = vec![vec![1.0, 2.0]];
    assert!(Specification::new(&f, &flights, &SpecOptions::default()).is_err());
    let maximum = SpecOptions {
        envelope: EnvelopeKind::Maximum,
        ..SpecOptions::default()
    };
    let spec = Specification::new(&f, &flights, &maximum).unwrap();
    assert_eq!(spec.envelope, vec![1.0, 2.0]);
}

fn bumpy_flights(frequency_hz: &[f64]) -> Vec<Vec<f64>> {
    (0..5)
        .map(|i| {
            frequency_hz
                .iter()
                .map(|f| {
                    let x = f.log10();
                    let rise = (f / 20.0).min(1.0) * 40.0;
                    rise * (1.0 + 0.3 * (7.0 * x + i as f64).sin()) * (1.0 + 0.1 * i as f64)
                })
                .collect()
        })
        .collect()
}

#[test]
fn envelopes_bound_the_flights() {
    let f = shock::octave_frequencies(5.0, 200.0, 12).unwrap();
    let flights = bumpy_flights(&f);
    let max = maximum_envelope(&flights).unwrap();
    for (j, m) in max.iter().enumerate() {
        assert!(flights.iter().all(|fl| fl[j] <= *m));
        assert!(flights.iter().any(|fl| fl[j] == *m));
    }
    // Two flights: 10^(m + k·s) of the logs by hand.
    let two = vec![vec![1.0, 10.0], vec![100.0, 10.0]];
    let k = normal_tolerance_factor(2, 0.95, 0.5).unwrap();
    let limit = tolerance_limit(&two, 0.95, 0.5).unwrap();
    let s = 2f64.sqrt(); // logs 0 and 2: mean 1, s = √2
    assert!((limit[0] - 10f64.powf(1.0 + k * s)).abs() < 1e-9 * limit[0]);
    assert!(
        (limit[1] - 10.0).abs() < 1e-12,
        "identical flights: the value itself"
    );
    assert!(matches!(
        tolerance_limit(&[vec![1.0], vec![0.0]], 0.95, 0.5),
        Err(ShockError::BadFlightLevel { flight: 1, .. })
    ));
}

#[test]
fn the_spec_carries_the_margin_and_lies_above_the_margined_envelope() {
    let f = shock::octave_frequencies(5.0, 200.0, 12).unwrap();
    let flights = bumpy_flights(&f);
    let spec = Specification::new(&f, &flights, &SpecOptions::default()).unwrap();
    assert_eq!(spec.kind, EnvelopeKind::P95_50);
    assert_eq!(spec.flights, 5);
    let k = spec.tolerance_factor.unwrap();
    assert!((k - 1.78).abs() < 6e-3, "{k}");
    for ((&fj, &level), &envelope) in f.iter().zip(&spec.level).zip(&spec.envelope) {
        let ratio_db = 20.0 * (level / envelope).log10();
        assert!((ratio_db - 3.0).abs() < 1e-9);
        assert!(spec.line.eval(fj) >= level * (1.0 - 1e-9));
    }
    assert!(spec.line.breakpoints.len() <= 7);
}

#[test]
fn smoothing_never_lies_below_the_envelope_and_keeps_to_the_segment_limit() {
    let f = shock::octave_frequencies(2.0, 500.0, 24).unwrap();
    for segments in [1, 2, 4, 8] {
        let options = SmoothingOptions {
            max_segments: segments,
            max_lift_db: 20.0,
            step_db: 0.2,
        };
        for flight in bumpy_flights(&f) {
            let line = smooth(&f, &flight, &options).unwrap();
            assert!(line.breakpoints.len() <= segments + 1);
            assert_eq!(line.breakpoints[0].frequency_hz, f[0]);
            assert_eq!(
                line.breakpoints.last().unwrap().frequency_hz,
                f[f.len() - 1]
            );
            for (&fj, &v) in f.iter().zip(&flight) {
                // Between grid points both are straight in log-log, so the grid suffices.
                assert!(line.eval(fj) >= v * (1.0 - 1e-12), "{segments}: {fj} Hz");
            }
        }
    }
}

#[test]
fn a_straight_line_envelope_is_recovered() {
    let f = shock::octave_frequencies(5.0, 200.0, 12).unwrap();
    let truth = LogLogLine {
        breakpoints: [(0, 2.0), (20, 50.0), (40, 50.0), (63, 12.0)]
            .iter()
            .map(|&(j, level)| Breakpoint {
                frequency_hz: f[j],
                level,
            })
            .collect(),
        excess_db_decade: 0.0,
    };
    let envelope: Vec<f64> = f.iter().map(|&x| truth.eval(x)).collect();
    let line = smooth(&f, &envelope, &SmoothingOptions::default()).unwrap();
    assert_eq!(line.breakpoints.len(), 4, "{:?}", line.breakpoints);
    for (got, want) in line.breakpoints.iter().zip(&truth.breakpoints) {
        assert_eq!(got.frequency_hz, want.frequency_hz);
        assert!(
            (got.level / want.level - 1.0).abs() < 1e-9,
            "{got:?} {want:?}"
        );
    }
    assert!(line.excess_db_decade < 1e-9);
    let slopes = line.slopes_db_per_octave();
    assert!((slopes[1]).abs() < 1e-9);
}

/// A spec of the shape a field-joint transient gives: rising 6 dB/octave to 20 Hz, flat
/// at 200 rad/s² to 120 Hz, falling beyond.
fn representative_spec() -> (Vec<f64>, Vec<f64>) {
    let f = shock::octave_frequencies(5.0, 200.0, 12).unwrap();
    let level = f
        .iter()
        .map(|&x| 200.0 * (x / 20.0).min(1.0) * (120.0 / x).min(1.0).sqrt())
        .collect();
    (f, level)
}

#[test]
fn the_synthesized_srs_lies_inside_the_band_at_every_frequency() {
    let (f, spec) = representative_spec();
    let options = SynthesisOptions::default();
    let s = synthesize(&f, &spec, &options).unwrap();
    assert!(
        s.within_band,
        "{:?} after {}",
        s.error_range_db(),
        s.iterations
    );
    // Recomputed from the transient alone, with the plan's defaults (Q = 10).
    let plan = SrsPlan::new(&f, s.dt_s, &SrsOptions::default()).unwrap();
    let srs = plan.run(&s.accel).unwrap().absacc.overall.maximax();
    for ((fj, got), want) in f.iter().zip(&srs).zip(&spec) {
        let db = 20.0 * (got / want).log10();
        assert!((-1.5..=3.0).contains(&db), "{fj} Hz: {db:.3} dB");
    }
    // Sampling: at least 10 points per cycle of the highest frequency, and as long as
    // the lowest frequency's wavelet (3 half-sines at 5 Hz: 0.3 s).
    assert!(1.0 / (s.dt_s * f[f.len() - 1]) >= 10.0);
    let duration = (s.accel.len() - 1) as f64 * s.dt_s;
    assert!((0.3..0.31).contains(&duration), "{duration}");
    eprintln!(
        "representative spec: {} iterations, error {:?} dB, peaks {:.1} rad/s², {:.4} rad/s, {:.3e} rad",
        s.iterations,
        s.error_range_db(),
        s.peak_accel,
        s.peak_velocity,
        s.peak_displacement
    );
}

#[test]
fn the_synthesized_transient_ends_at_rest() {
    let (f, spec) = representative_spec();
    let s = synthesize(&f, &spec, &SynthesisOptions::default()).unwrap();
    // Integrated here, by the trapezoid rule twice (the velocity exactly, the
    // displacement to O(dt²) of a piecewise-linear input).
    let dt = s.dt_s;
    let (mut v, mut d) = (0.0f64, 0.0f64);
    let mut v_prev = 0.0;
    for w in s.accel.windows(2) {
        v += 0.5 * (w[0] + w[1]) * dt;
        d += 0.5 * (v_prev + v) * dt;
        v_prev = v;
    }
    let duration = (s.accel.len() - 1) as f64 * dt;
    assert!(v.abs() < 1e-6 * s.peak_accel * duration, "velocity {v}");
    // The trapezoid rule's error on the displacement is dt²/12·Δa, a is 0 at both ends.
    assert!(
        d.abs() < 1e-6 * s.peak_accel * duration * duration,
        "displacement {d}"
    );
    assert!(s.velocity.last().unwrap().abs() < 1e-9 * s.peak_velocity);
    assert!(s.displacement.last().unwrap().abs() < 1e-9 * s.peak_displacement);
    assert!(s.accel[0].abs() < 1e-9 * s.peak_accel);
}

#[test]
fn the_seed_decides_the_transient() {
    let (f, spec) = representative_spec();
    let options = SynthesisOptions {
        max_iterations: 3,
        ..SynthesisOptions::default()
    };
    let a = synthesize(&f, &spec, &options).unwrap();
    let b = synthesize(&f, &spec, &options).unwrap();
    assert_eq!(a, b);
    let other = SynthesisOptions { seed: 1, ..options };
    let c = synthesize(&f, &spec, &other).unwrap();
    assert_ne!(a.accel, c.accel);
}

#[test]
fn shaker_limits_pass_or_fail_one_by_one() {
    let (f, spec) = representative_spec();
    let s = synthesize(&f, &spec, &SynthesisOptions::default()).unwrap();
    let limits = ShakerLimits {
        accel: Some(2.0 * s.peak_accel),
        velocity: Some(0.5 * s.peak_velocity),
        displacement: None,
    };
    let checks = s.check_limits(&limits);
    assert_eq!(checks.len(), 2);
    assert_eq!(checks[0].quantity, "acceleration");
    assert!(checks[0].pass);
    assert_eq!(checks[1].quantity, "velocity");
    assert!(!checks[1].pass);
    assert_eq!(checks[1].peak, s.peak_velocity);
}

#[test]
fn bad_synthesis_options_are_refused() {
    let (f, spec) = representative_spec();
    let bad = [
        SynthesisOptions {
            tolerance_low_db: 1.0,
            ..Default::default()
        },
        SynthesisOptions {
            points_per_cycle: 5.0,
            ..Default::default()
        },
        SynthesisOptions {
            min_half_sines: 4,
            ..Default::default()
        },
    ];
    for options in bad {
        let e = synthesize(&f, &spec, &options).unwrap_err();
        assert!(e.is_usage(), "{e}");
    }
    let mut zero = spec.clone();
    zero[3] = 0.0;
    assert!(matches!(
        synthesize(&f, &zero, &SynthesisOptions::default()),
        Err(ShockError::BadFlightLevel { index: 3, .. })
    ));
}

/// The shipped synthetic flights' θ̈43, through the whole chain: SRS per flight, P95/50
/// spec, synthesis, plot.
#[test]
fn the_shipped_flights_give_a_spec_the_synthesis_meets() {
    let root = env!("CARGO_MANIFEST_DIR");
    let model = Model::load(
        format!("{root}/specs/ranger_final.toml"),
        LoadOptions::default(),
    )
    .unwrap();
    let f = shock::octave_frequencies(5.0, 200.0, 12).unwrap();
    let mut flights = Vec::new();
    for name in ["ranger_vi", "ranger_vii", "ranger_viii", "ranger_ix"] {
        let path = format!("{root}/flight_data/{name}.mcap");
        let record = read_record(path.as_ref(), &ReadOptions::default()).unwrap();
        let series = convert::joint_acceleration(&record, &model, JointId::new(43)).unwrap();
        let t = &series.times_ns;
        let dt = (t[t.len() - 1] - t[0]) as f64 * 1e-9 / (t.len() - 1) as f64;
        let plan = SrsPlan::new(&f, dt, &SrsOptions::default()).unwrap();
        let srs = plan.run(&series.accel_rad_s2).unwrap();
        flights.push((name.to_string(), srs.absacc.overall.maximax()));
    }
    let values: Vec<Vec<f64>> = flights.iter().map(|(_, v)| v.clone()).collect();
    let spec = Specification::new(&f, &values, &SpecOptions::default()).unwrap();
    let target = spec.line_levels();
    let s = synthesize(&f, &target, &SynthesisOptions::default()).unwrap();
    assert!(
        s.within_band,
        "{:?} after {}",
        s.error_range_db(),
        s.iterations
    );
    eprintln!(
        "flights: k = {:.4}, {} breakpoints, excess {:.2} dB·decade; synthesis {} iterations, error {:?} dB",
        spec.tolerance_factor.unwrap(),
        spec.line.breakpoints.len(),
        spec.line.excess_db_decade,
        s.iterations,
        s.error_range_db()
    );
    let dir = std::env::temp_dir().join(format!("beco-shock-spec-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let plot = dir.join("spec.svg");
    let png = dir.join("spec.png");
    let extras = SpecPlot {
        flights: &flights,
        band_db: (-1.5, 3.0),
        synthesized: Some(&s.srs),
        y_label: "θ̈43 absolute acceleration SRS, rad/s²",
    };
    beco::plot::plot_spec(&spec, &extras, &plot).unwrap();
    assert!(std::fs::read_to_string(&plot).unwrap().contains("<svg"));
    beco::plot::plot_spec(&spec, &extras, &png).unwrap();
    assert!(std::fs::read(&png).unwrap().starts_with(b"\x89PNG"));
}
