//! Shock response spectra against independent oracles: the closed-form undamped
//! response to a half-sine and to a step, the steady-state resonance, and a fine RK4
//! integration of the SDOF on seeded random and band-limited inputs.

use beco::shock::{octave_frequencies, ShockError, Srs, SrsOptions, SrsPlan};
use proptest::prelude::*;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};
use std::f64::consts::PI;

/// Q of a (numerically) undamped system.
const UNDAMPED_Q: f64 = 1e7;

fn options(q: f64) -> SrsOptions {
    SrsOptions {
        q,
        ..SrsOptions::default()
    }
}

fn db(a: f64, b: f64) -> f64 {
    20.0 * (a / b).log10().abs()
}

/// The undamped absolute acceleration of an SDOF at `f_t = f_n·T` under a half-sine base
/// acceleration `sin(πt/T)`, `0 ≤ t ≤ T`: `a` obeys `ä + ω²a = ω²ÿ` from rest, so with
/// `ρ = Ω/ω = 1/(2 f_n T)`, `a(t) = (sin Ωt − ρ sin ωt)/(1 − ρ²)` during the pulse and the
/// free vibration after it has amplitude `2ρ|cos(π/(2ρ))|/(1 − ρ²)`. Returns the primary
/// maximum of |a| (by a dense evaluation of the closed form) and the residual amplitude.
fn half_sine_closed_form(f_t: f64) -> (f64, f64) {
    let rho = 1.0 / (2.0 * f_t);
    let k = 1.0 / (1.0 - rho * rho);
    let (big, small) = (PI, PI / rho);
    let primary = (0..=20_000)
        .map(|i| {
            let t = i as f64 / 20_000.0;
            (k * ((big * t).sin() - rho * (small * t).sin())).abs()
        })
        .fold(0.0, f64::max);
    let residual = 2.0 * rho * (PI / (2.0 * rho)).cos().abs() * k.abs();
    (primary, residual)
}

/// The SRS of a unit half-sine of 1 s sampled with `samples_per_t` steps.
fn half_sine_srs(frequency_hz: &[f64], samples_per_t: usize) -> Srs {
    let dt = 1.0 / samples_per_t as f64;
    let x: Vec<f64> = (0..=samples_per_t)
        .map(|k| (PI * k as f64 * dt).sin())
        .collect();
    let plan = SrsPlan::new(frequency_hz, dt, &options(UNDAMPED_Q)).unwrap();
    plan.run(&x).unwrap()
}

#[test]
fn half_sine_matches_the_closed_form() {
    let f_t: Vec<f64> = (0..=56).map(|i| 0.2 + 0.05 * i as f64).collect();
    let srs = half_sine_srs(&f_t, 4000);
    for (i, &ft) in f_t.iter().enumerate() {
        if (ft - 0.5).abs() < 1e-9 {
            continue; // ρ = 1: the closed form's removable singularity
        }
        let (primary, residual) = half_sine_closed_form(ft);
        let got_primary = srs.absacc.primary.maximax()[i];
        let got_residual = srs.absacc.residual.maximax()[i];
        assert!(
            (got_primary - primary).abs() < 2e-4,
            "f·T {ft}: primary {got_primary} vs {primary}"
        );
        assert!(
            (got_residual - residual).abs() < 2e-4,
            "f·T {ft}: residual {got_residual} vs {residual}"
        );
    }
}

#[test]
fn half_sine_peaks_at_1_7685_near_0_81_and_is_root_3_at_1() {
    let f_t: Vec<f64> = (0..=100).map(|i| 0.7 + 0.002 * i as f64).collect();
    let srs = half_sine_srs(&f_t, 4000);
    let maximax = srs.absacc.overall.maximax();
    let (best, at) =
        maximax.iter().zip(&f_t).fold(
            (0.0, 0.0),
            |acc, (&v, &f)| if v > acc.0 { (v, f) } else { acc },
        );
    // The closed form's maximum over f·T (see half_sine_closed_form): 1.76846 at 0.810.
    assert!((best - 1.7685).abs() < 2e-4, "peak {best}");
    assert!((at - 0.81).abs() < 0.005, "at f·T {at}");
    let at_one = half_sine_srs(&[1.0], 4000);
    // At f·T = 1, ρ = 1/2: a = (4/3)(sin Ωt − ½ sin 2Ωt), largest at Ωt = 2π/3: √3;
    // the residual is 4/3.
    assert!((at_one.absacc.overall.maximax()[0] - 3f64.sqrt()).abs() < 1e-5);
    assert!((at_one.absacc.residual.maximax()[0] - 4.0 / 3.0).abs() < 1e-5);
}

#[test]
fn a_step_doubles_undamped() {
    // 50 Hz at 10 kHz: the peak of 1 − cos ωt falls on a sample (100 steps per half cycle).
    let (frequency_hz, dt, amp) = (50.0, 1e-4, 3.0);
    let x = vec![amp; 2001];
    let srs = SrsPlan::new(&[frequency_hz], dt, &options(UNDAMPED_Q))
        .unwrap()
        .run(&x)
        .unwrap();
    let w = 2.0 * PI * frequency_hz;
    assert!((srs.absacc.primary.positive[0] - 2.0 * amp).abs() < 1e-6);
    assert!(srs.absacc.primary.negative[0] < 1e-6);
    // z = −A(1 − cos ωt)/ω²: the relative displacement reaches −2A/ω².
    assert!((srs.reldisp.primary.negative[0] - 2.0 * amp / (w * w)).abs() < 1e-9);
    assert!((srs.pvel.overall.maximax()[0] - 2.0 * amp / w).abs() < 1e-7);
}

#[test]
fn a_steady_sine_at_resonance_gives_q_times_the_amplitude() {
    // Transmissibility at f_n: √(1 + (2ζ)²)/(2ζ) = Q·√(1 + 1/Q²); 1 s is 30 decay times.
    let (frequency_hz, dt, amp, q) = (100.0, 1e-4, 2.0, 10.0);
    let x: Vec<f64> = (0..10_001)
        .map(|k| amp * (2.0 * PI * frequency_hz * k as f64 * dt).sin())
        .collect();
    let srs = SrsPlan::new(&[frequency_hz], dt, &options(q))
        .unwrap()
        .run(&x)
        .unwrap();
    let expected = amp * q * (1.0 + 1.0 / (q * q)).sqrt();
    let got = srs.absacc.primary.maximax()[0];
    assert!((got / expected - 1.0).abs() < 2e-3, "{got} vs {expected}");
}

/// Peaks of `z̈ + 2ζωż + ω²z = −u(t)` by RK4 with `substeps` steps per sample, during
/// `[0, end_s]` and over three periods after it (input zero): (max |ẍ|, max |z|) overall.
fn rk4_peaks(
    u: &dyn Fn(f64) -> f64,
    end_s: f64,
    dt: f64,
    substeps: usize,
    frequency_hz: f64,
    q: f64,
) -> (f64, f64) {
    let w = 2.0 * PI * frequency_hz;
    let two_sigma = w / q;
    let input = |t: f64| if t <= end_s { u(t) } else { 0.0 };
    let accel = |t: f64, z: f64, v: f64| -input(t) - two_sigma * v - w * w * z;
    let h = dt / substeps as f64;
    let steps = ((end_s + 3.0 / frequency_hz) / h).ceil() as usize;
    let (mut z, mut v) = (0.0f64, 0.0f64);
    let (mut acc_peak, mut z_peak) = (0.0f64, 0.0f64);
    for s in 0..steps {
        let t = s as f64 * h;
        let (k1z, k1v) = (v, accel(t, z, v));
        let (k2z, k2v) = (
            v + 0.5 * h * k1v,
            accel(t + 0.5 * h, z + 0.5 * h * k1z, v + 0.5 * h * k1v),
        );
        let (k3z, k3v) = (
            v + 0.5 * h * k2v,
            accel(t + 0.5 * h, z + 0.5 * h * k2z, v + 0.5 * h * k2v),
        );
        let (k4z, k4v) = (v + h * k3v, accel(t + h, z + h * k3z, v + h * k3v));
        z += h / 6.0 * (k1z + 2.0 * k2z + 2.0 * k3z + k4z);
        v += h / 6.0 * (k1v + 2.0 * k2v + 2.0 * k3v + k4v);
        acc_peak = acc_peak.max((w * w * z + two_sigma * v).abs());
        z_peak = z_peak.max(z.abs());
    }
    (acc_peak, z_peak)
}

/// Seeded Gaussian samples, linear between samples (what the ramp-invariant filter
/// assumes), against RK4 with 64 substeps per sample.
#[test]
fn random_input_matches_an_rk4_integration() {
    let (n, dt, q) = (1500usize, 1e-4, 10.0);
    let mut rng = ChaCha8Rng::seed_from_u64(6);
    let x: Vec<f64> = (0..n).map(|_| StandardNormal.sample(&mut rng)).collect();
    let end_s = (n - 1) as f64 * dt;
    let linear = |t: f64| {
        let k = ((t / dt).floor() as usize).min(n - 2);
        let frac = t / dt - k as f64;
        x[k] + (x[k + 1] - x[k]) * frac
    };
    // 40 points per cycle and more (to 250 Hz), then 20 and 10 (1 kHz).
    let frequency_hz = [20.0, 45.0, 80.0, 130.0, 180.0, 250.0, 500.0, 700.0, 1000.0];
    let srs = SrsPlan::new(&frequency_hz, dt, &options(q))
        .unwrap()
        .run(&x)
        .unwrap();
    assert_eq!(srs.upsampling, 1);
    let absacc = srs.absacc.overall.maximax();
    let reldisp = srs.reldisp.overall.maximax();
    for (i, &f) in frequency_hz.iter().enumerate() {
        let (acc, z) = rk4_peaks(&linear, end_s, dt, 64, f, q);
        let tolerance_db = if 1.0 / (f * dt) >= 40.0 { 0.1 } else { 0.5 };
        assert!(
            db(absacc[i], acc) < tolerance_db,
            "{f} Hz: {} vs {acc}",
            absacc[i]
        );
        assert!(
            db(reldisp[i], z) < tolerance_db,
            "{f} Hz: {} vs {z}",
            reldisp[i]
        );
    }
}

/// A band-limited burst sampled at 4 points per cycle of the highest natural frequency:
/// upsampled (by 3 for 10 points per cycle) it matches RK4 on the continuous burst.
#[test]
fn upsampling_below_the_minimum_matches_the_continuous_input() {
    let (dt, q) = (1e-4, 10.0);
    let burst = |t: f64| {
        let (start, length) = (0.002, 0.02);
        if !(start..=start + length).contains(&t) {
            return 0.0;
        }
        let s = (t - start) / length;
        let window = (PI * s).sin().powi(2);
        window
            * ((2.0 * PI * 800.0 * t).sin()
                + 0.7 * (2.0 * PI * 1500.0 * t + 0.3).sin()
                + 0.5 * (2.0 * PI * 2200.0 * t + 1.1).sin())
    };
    let n = 300;
    let x: Vec<f64> = (0..n).map(|k| burst(k as f64 * dt)).collect();
    let frequency_hz = [300.0, 800.0, 1500.0, 2200.0, 2500.0];
    let plan = SrsPlan::new(&frequency_hz, dt, &options(q)).unwrap();
    assert_eq!(plan.upsampling(), 3);
    let absacc = plan.run(&x).unwrap().absacc.overall.maximax();
    let end_s = (n - 1) as f64 * dt;
    for (i, &f) in frequency_hz.iter().enumerate() {
        let (acc, _) = rk4_peaks(&burst, end_s, dt, 64, f, q);
        assert!(db(absacc[i], acc) < 0.5, "{f} Hz: {} vs {acc}", absacc[i]);
    }
    let refused = SrsPlan::new(
        &frequency_hz,
        dt,
        &SrsOptions {
            upsample: false,
            ..options(q)
        },
    );
    assert!(matches!(
        refused,
        Err(ShockError::TooFewPointsPerCycle { frequency_hz, .. }) if frequency_hz == 2500.0
    ));
}

#[test]
fn octave_frequencies_start_at_fmin_and_end_on_whole_octaves() {
    let f = octave_frequencies(10.0, 2000.0, 12).unwrap();
    assert_eq!(f[0], 10.0);
    assert!((f[12] - 20.0).abs() < 1e-12);
    assert_eq!(f.len(), 92); // log2(200)·12 = 91.7
    let whole = octave_frequencies(10.0, 80.0, 6).unwrap();
    assert_eq!(whole.len(), 19);
    assert!((whole[18] - 80.0).abs() < 1e-9);
    assert!(octave_frequencies(10.0, 5.0, 6).is_err());
    assert!(octave_frequencies(10.0, 50.0, 0).is_err());
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(24))]

    /// The SRS is linear in the amplitude: scaling by a > 0 scales every spectrum; a
    /// negative scale swaps positive and negative.
    #[test]
    fn srs_scales_linearly(seed in 0u64..1000, scale in 0.01f64..100.0, negate in any::<bool>()) {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let x: Vec<f64> = (0..400).map(|_| StandardNormal.sample(&mut rng)).collect();
        let a = if negate { -scale } else { scale };
        let scaled: Vec<f64> = x.iter().map(|v| a * v).collect();
        let frequency_hz = octave_frequencies(20.0, 1000.0, 3).unwrap();
        let plan = SrsPlan::new(&frequency_hz, 1e-4, &SrsOptions::default()).unwrap();
        let (base, other) = (plan.run(&x).unwrap(), plan.run(&scaled).unwrap());
        for (b, o) in [(&base.absacc, &other.absacc), (&base.pvel, &other.pvel), (&base.reldisp, &other.reldisp)] {
            for (before, after) in [(&b.primary, &o.primary), (&b.residual, &o.residual)] {
                let (pos, neg) = if negate { (&after.negative, &after.positive) } else { (&after.positive, &after.negative) };
                for i in 0..frequency_hz.len() {
                    let close = |p: f64, q: f64| (p * scale - q).abs() <= 1e-9 * (p * scale).abs().max(1e-300);
                    prop_assert!(close(before.positive[i], pos[i]));
                    prop_assert!(close(before.negative[i], neg[i]));
                }
            }
        }
    }
}
