//! Modal identification on records of a vehicle that is not the nominal model (no
//! inverse crime): the "true" spec of `common::perturbed_ranger_text`, checked
//! against that spec's exact modes.

use crate::common;

use beco::flight::convert;
use beco::modal;
use beco::model::{LoadOptions, Model};
use beco::signal::identify::{identify, IdentifiedMode, IdentifyOptions};
use beco::synth::{synthesize, SynthOptions};
use proptest::prelude::*;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};

fn true_model() -> Model {
    Model::from_spec_str(
        &common::perturbed_ranger_text(),
        "true.toml",
        LoadOptions::default(),
    )
    .unwrap()
}

/// The true model's elastic modes up to `fmax`: (frequency, damping ratio).
fn true_modes(model: &Model, fmax: f64) -> Vec<(f64, f64)> {
    let modes = modal::solve(model).unwrap();
    (modes.rigid_count..modes.len())
        .filter(|&r| modes.frequency_hz[r] <= fmax)
        .map(|r| {
            (
                modes.frequency_hz[r],
                model.damping().zeta(r - modes.rigid_count + 1),
            )
        })
        .collect()
}

/// θ̈43 of a synthetic record (the spec's channel conversion) from the end of the
/// forcing on, and its sampling step; `clean` takes the noise-free truth instead.
fn free_decay(model: &Model, snr_db: f64, seed: u64, clean: bool) -> (Vec<f64>, f64) {
    let options = SynthOptions {
        seed,
        snr_db,
        ..SynthOptions::default()
    };
    let synthetic = synthesize(model, &options).unwrap();
    let end_s = synthetic.torque.onset_s + synthetic.torque.decay_s;
    let start = (end_s / synthetic.dt_s).ceil() as usize;
    let theta: Vec<f64> = if clean {
        synthetic.truth_accelerations[0].1.clone()
    } else {
        let n = synthetic.times_ns.len();
        let count = synthetic.channels.len() as f64;
        (0..n)
            .map(|k| {
                synthetic
                    .channels
                    .iter()
                    .map(|(sensor, samples)| convert::sensor_gain(model, sensor) * samples[k])
                    .sum::<f64>()
                    / count
            })
            .collect()
    };
    (theta[start..].to_vec(), synthetic.dt_s)
}

fn options() -> IdentifyOptions {
    IdentifyOptions {
        band_hz: (2.0, 200.0),
        ..IdentifyOptions::default()
    }
}

/// The identified mode within `tolerance` (relative) of `frequency_hz`.
fn near(modes: &[IdentifiedMode], frequency_hz: f64, tolerance: f64) -> Option<&IdentifiedMode> {
    modes
        .iter()
        .filter(|m| (m.frequency_hz / frequency_hz - 1.0).abs() < tolerance)
        .min_by(|a, b| {
            (a.frequency_hz - frequency_hz)
                .abs()
                .total_cmp(&(b.frequency_hz - frequency_hz).abs())
        })
}

#[test]
fn noise_free_free_decay_gives_the_true_modes() {
    let model = true_model();
    let truth = true_modes(&model, 200.0);
    let (y, dt) = free_decay(&model, 30.0, 6, true);
    let id = identify(&[&y], dt, &options()).unwrap();
    assert_eq!(id.modes.len(), truth.len(), "{:#?}", id.modes);
    for ((f, zeta), mode) in truth.iter().zip(&id.modes) {
        assert!(
            (mode.frequency_hz / f - 1.0).abs() < 1e-6,
            "{f} Hz: identified {} Hz",
            mode.frequency_hz
        );
        assert!(
            (mode.damping_ratio - zeta).abs() < 1e-4 * zeta,
            "{f} Hz: ζ {} against {zeta}",
            mode.damping_ratio
        );
    }
}

/// The modes the issue lists for these flights, isolated ones: 11.9, 34.5, 55.3, 66.9
/// and 110.4 Hz (the 79.10/79.83 Hz pair is checked apart).
const ISOLATED: [usize; 5] = [0, 1, 2, 3, 6];

#[test]
fn thirty_db_records_within_half_a_percent_and_twenty_percent() {
    let model = true_model();
    let truth = true_modes(&model, 200.0);
    for seed in 6..=9 {
        let (y, dt) = free_decay(&model, 30.0, seed, false);
        let id = identify(&[&y], dt, &options()).unwrap();
        for &i in &ISOLATED {
            let (f, zeta) = truth[i];
            let mode = near(&id.modes, f, 0.02)
                .unwrap_or_else(|| panic!("seed {seed}: no mode near {f} Hz in {:#?}", id.modes));
            assert!(
                (mode.frequency_hz / f - 1.0).abs() < 0.005,
                "seed {seed}: {mode:?} for {f}"
            );
            assert!(
                (mode.damping_ratio / zeta - 1.0).abs() < 0.2,
                "seed {seed}: {mode:?} for ζ {zeta}"
            );
        }
        // 79.10 and 79.83 Hz are closer than the half-power bandwidth (3.2 Hz): one mode
        // between them.
        let (low, high) = (truth[4].0, truth[5].0);
        let pair = near(&id.modes, 0.5 * (low + high), 0.01).expect("the 79 Hz pair");
        assert!(
            pair.frequency_hz > 0.995 * low && pair.frequency_hz < 1.005 * high,
            "{pair:?}"
        );
        assert!((pair.damping_ratio / 0.02 - 1.0).abs() < 0.2, "{pair:?}");
    }
}

#[test]
fn reported_uncertainty_covers_the_truth() {
    let model = true_model();
    let truth = true_modes(&model, 200.0);
    let seeds = 100..140;
    let mut z_scores: Vec<(Vec<f64>, Vec<f64>)> = vec![(Vec::new(), Vec::new()); ISOLATED.len()];
    for seed in seeds.clone() {
        let (y, dt) = free_decay(&model, 30.0, seed, false);
        let id = identify(&[&y], dt, &options()).unwrap();
        for (k, &i) in ISOLATED.iter().enumerate() {
            let (f, zeta) = truth[i];
            if let Some(m) = near(&id.modes, f, 0.02) {
                z_scores[k]
                    .0
                    .push((m.frequency_hz - f) / m.frequency_std_hz);
                z_scores[k]
                    .1
                    .push((m.damping_ratio - zeta) / m.damping_ratio_std);
            }
        }
    }
    let within =
        |z: &[f64], k: f64| z.iter().filter(|v| v.abs() <= k).count() as f64 / z.len() as f64;
    for (k, (zf, zz)) in z_scores.iter().enumerate() {
        let f = truth[ISOLATED[k]].0;
        assert!(
            zf.len() >= 30,
            "{f} Hz found in only {} of 40 records",
            zf.len()
        );
        for (what, z) in [("frequency", zf), ("damping", zz)] {
            let (one, two) = (within(z, 1.0), within(z, 2.0));
            // 68 % and 95 % expected; 40 records give about ±7 % and ±3.5 %.
            assert!(two >= 0.85, "{f} Hz {what}: 2σ covers {two:.2}");
            assert!(
                (0.5..=0.9).contains(&one),
                "{f} Hz {what}: 1σ covers {one:.2}"
            );
        }
    }
}

/// Whether a damping error of a weak mode at 20 dB is a bias of the method or the
/// noise: a lone decay of mode 1 of the perturbed vehicle (11.93 Hz, ζ = 0.02) in the
/// chain's window at 20 dB (0.9 s at 4 kHz, band 0–200 Hz), at the significance that
/// mode has in those records (about 6), against its closed form, over 60 seeds. The
/// damping ratio is unbiased (mean error within the Monte Carlo's standard error), and
/// its scatter from record to record, about 30 %, is what the reported σ says
/// (Cramér–Rao): one flight at this SNR cannot hold it to 20 %, and its σ says so.
#[test]
fn a_weak_lone_decay_is_unbiased_and_its_sigma_is_its_scatter() {
    let (f, zeta, dt, noise) = (11.93, 0.02, 1.0 / 4000.0, 2.5);
    let omega = std::f64::consts::TAU * f;
    let options = IdentifyOptions {
        band_hz: (0.0, 200.0),
        ..IdentifyOptions::default()
    };
    let (mut errors, mut z_scores, mut sigmas) = (Vec::new(), Vec::new(), Vec::new());
    for seed in 0..60 {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let normal = Normal::new(0.0, noise).unwrap();
        let y: Vec<f64> = (0..3600)
            .map(|k| {
                let t = k as f64 * dt;
                let decay = (-zeta * omega * t).exp();
                decay * (omega * (1.0 - zeta * zeta).sqrt() * t + 0.4).cos()
                    + normal.sample(&mut rng)
            })
            .collect();
        let id = identify(&[&y], dt, &options).unwrap();
        if let Some(m) = near(&id.modes, f, 0.05) {
            errors.push(m.damping_ratio / zeta - 1.0);
            z_scores.push((m.damping_ratio - zeta) / m.damping_ratio_std);
            sigmas.push(m.damping_ratio_std / zeta);
        }
    }
    let n = errors.len() as f64;
    assert!(n >= 54.0, "seen in {n} of 60 records");
    let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len() as f64;
    let std = |v: &[f64]| {
        let m = mean(v);
        (v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (v.len() as f64 - 1.0)).sqrt()
    };
    let (bias, scatter) = (mean(&errors), std(&errors));
    assert!(
        bias.abs() < 3.0 * scatter / n.sqrt(),
        "bias {bias:+.3} against a standard error of {:.3}",
        scatter / n.sqrt()
    );
    assert!(
        (0.2..0.4).contains(&scatter),
        "scatter {scatter:.3} of the damping ratio"
    );
    let rms_sigma = (sigmas.iter().map(|s| s * s).sum::<f64>() / n).sqrt();
    assert!(
        (rms_sigma / scatter - 1.0).abs() < 0.25,
        "reported σ {rms_sigma:.3} against the scatter {scatter:.3}"
    );
    let (z_mean, z_std) = (mean(&z_scores), std(&z_scores));
    assert!(
        z_mean.abs() < 0.4 && (0.75..1.3).contains(&z_std),
        "z {z_mean:+.2} ± {z_std:.2}"
    );
    let covered = z_scores.iter().filter(|z| z.abs() <= 2.0).count() as f64 / n;
    assert!(covered >= 0.88, "2σ covers {covered:.2}");
}

#[test]
fn pure_noise_gives_no_mode() {
    let dt = 1.0 / 4000.0;
    for seed in 0..20 {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let normal = Normal::new(0.0, 1e-3).unwrap();
        let y: Vec<f64> = (0..4000).map(|_| 0.02 + normal.sample(&mut rng)).collect();
        let id = identify(&[&y], dt, &options()).unwrap();
        assert!(id.modes.is_empty(), "seed {seed}: {:#?}", id.modes);
        // Colored noise (first-order autoregressive) as well.
        let mut state = 0.0;
        let colored: Vec<f64> = y
            .iter()
            .map(|v| {
                state = 0.9 * state + (v - 0.02);
                state
            })
            .collect();
        let id = identify(&[&colored], dt, &options()).unwrap();
        assert!(id.modes.is_empty(), "seed {seed}, colored: {:#?}", id.modes);
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(16))]

    /// Any exact sum of up to three well-separated damped modes is identified to round-off,
    /// amplitudes and phases included.
    #[test]
    fn exact_decays_are_recovered(
        count in 1usize..=3,
        base in 8.0f64..20.0,
        zetas in proptest::collection::vec(0.002f64..0.05, 3),
        amplitudes in proptest::collection::vec(0.1f64..2.0, 3),
        phases in proptest::collection::vec(-3.0f64..3.0, 3),
    ) {
        let dt = 1.0 / 1000.0;
        let frequencies: Vec<f64> = (0..count).map(|k| base * (1.0 + 1.7 * k as f64)).collect();
        let y: Vec<f64> = (0..3000)
            .map(|n| {
                let t = n as f64 * dt;
                (0..count)
                    .map(|k| {
                        let w = std::f64::consts::TAU * frequencies[k];
                        let wd = w * (1.0 - zetas[k] * zetas[k]).sqrt();
                        amplitudes[k] * (-zetas[k] * w * t).exp() * (wd * t + phases[k]).cos()
                    })
                    .sum()
            })
            .collect();
        let id = identify(&[&y], dt, &IdentifyOptions { band_hz: (1.0, 120.0), ..IdentifyOptions::default() }).unwrap();
        prop_assert_eq!(id.modes.len(), count);
        for (k, m) in id.modes.iter().enumerate() {
            prop_assert!((m.frequency_hz / frequencies[k] - 1.0).abs() < 1e-8);
            prop_assert!((m.damping_ratio / zetas[k] - 1.0).abs() < 1e-6);
            prop_assert!((m.amplitudes[0].amplitude / amplitudes[k] - 1.0).abs() < 1e-6);
            let dphase = (m.amplitudes[0].phase_rad - phases[k] + std::f64::consts::PI)
                .rem_euclid(std::f64::consts::TAU) - std::f64::consts::PI;
            prop_assert!(dphase.abs() < 1e-6);
        }
    }
}
