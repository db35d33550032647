use super::*;

#[test]
fn plans_refuse_bad_parameters() {
    let ok = SrsOptions::default();
    let bad_q = SrsOptions { q: 0.5, ..ok };
    let bad_points = SrsOptions {
        min_points_per_cycle: 1.0,
        ..ok
    };
    assert_eq!(
        SrsPlan::new(&[10.0], 0.0, &ok).unwrap_err(),
        ShockError::BadTimeStep { dt_s: 0.0 }
    );
    assert_eq!(
        SrsPlan::new(&[10.0], 1e-3, &bad_q).unwrap_err(),
        ShockError::BadQ { q: 0.5 }
    );
    assert!(matches!(
        SrsPlan::new(&[10.0], 1e-3, &bad_points),
        Err(ShockError::BadPointsPerCycle { .. })
    ));
    assert_eq!(
        SrsPlan::new(&[], 1e-3, &ok).unwrap_err(),
        ShockError::NoFrequencies
    );
    assert_eq!(
        SrsPlan::new(&[10.0, -1.0], 1e-3, &ok).unwrap_err(),
        ShockError::BadFrequency { frequency_hz: -1.0 }
    );
    // 1 kHz at 1 ms is one point per cycle: upsampled by 10; 10 kHz would need 100,
    // beyond MAX_UPSAMPLING.
    assert_eq!(SrsPlan::new(&[1000.0], 1e-3, &ok).unwrap().upsampling(), 10);
    assert!(matches!(
        SrsPlan::new(&[10_000.0], 1e-3, &ok),
        Err(ShockError::TooFewPointsPerCycle { .. })
    ));
}

#[test]
fn runs_refuse_bad_signals() {
    let plan = SrsPlan::new(&[10.0], 1e-3, &SrsOptions::default()).unwrap();
    assert_eq!(
        plan.run(&[1.0]).unwrap_err(),
        ShockError::TooShort { len: 1 }
    );
    assert!(matches!(
        plan.run(&[0.0, 1.0, f64::INFINITY]),
        Err(ShockError::NonFinite { index: 2, .. })
    ));
    assert!(!ShockError::TooShort { len: 1 }.is_usage());
    assert!(ShockError::BadQ { q: 0.0 }.is_usage());
}

#[test]
fn upsampling_factor_reaches_the_minimum() {
    let options = SrsOptions::default();
    // 4 points per cycle → 3 for 12 ≥ 10; exactly 10 needs none.
    assert_eq!(upsampling_factor(2500.0, 1e-4, &options), Ok(3));
    assert_eq!(upsampling_factor(1000.0, 1e-4, &options), Ok(1));
}

#[test]
fn a_bank_of_many_frequencies_equals_single_frequency_plans() {
    // 19 frequencies: two full blocks and a partial one, each lane on its own.
    let frequency_hz = octave_frequencies(10.0, 80.0, 6).unwrap();
    let x: Vec<f64> = (0..500)
        .map(|k| ((k * 37 % 23) as f64 - 11.0) / 7.0)
        .collect();
    let options = SrsOptions::default();
    let all = SrsPlan::new(&frequency_hz, 1e-3, &options)
        .unwrap()
        .run(&x)
        .unwrap();
    for (i, &f) in frequency_hz.iter().enumerate() {
        let one = SrsPlan::new(&[f], 1e-3, &options).unwrap().run(&x).unwrap();
        assert_eq!(
            one.absacc.overall.positive[0],
            all.absacc.overall.positive[i]
        );
        assert_eq!(
            one.reldisp.residual.negative[0],
            all.reldisp.residual.negative[i]
        );
    }
}
