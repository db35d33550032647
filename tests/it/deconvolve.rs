//! Regularized FFT deconvolution on records with known truth: the Ranger transfer
//! function from a torque at the gimbal block (41) to the angular acceleration at joint
//! 43, a documented forcing, and seeded noise.

use crate::common;

use beco::modal;
use beco::model::{JointId, LoadOptions, Model};
use beco::signal::deconvolve::{time_domain_inverse, DeconvolutionPlan, Lambda};
use beco::signal::{fast_len, RealFft};
use faer::c64;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};

const DT_S: f64 = 1.0 / 2000.0;
const SAMPLES: usize = 3000;
const BAND_HZ: (f64, f64) = (0.0, 600.0);

/// θ̈43 per unit torque at 41: rigid-body term plus damped elastic modes.
fn ranger_transfer() -> impl Fn(f64) -> c64 {
    let model = Model::load(
        common::spec_path("ranger_final.toml"),
        LoadOptions::default(),
    )
    .unwrap();
    let modes = modal::solve(&model).unwrap();
    let (i41, i43) = (
        model.joint_index(JointId::new(41)).unwrap(),
        model.joint_index(JointId::new(43)).unwrap(),
    );
    let terms: Vec<(f64, f64, f64)> = (0..modes.len())
        .map(|r| {
            let product = modes.component(r, i41) * modes.component(r, i43);
            (
                product,
                modes.omega2[r],
                if modes.is_rigid(r) { 0.0 } else { 0.01 },
            )
        })
        .collect();
    move |f_hz: f64| {
        let w = 2.0 * std::f64::consts::PI * f_hz;
        terms
            .iter()
            .map(|&(p, w2, zeta)| {
                if w2 == 0.0 {
                    c64::new(p, 0.0)
                } else {
                    let wr = w2.sqrt();
                    c64::new(-w * w * p, 0.0) / c64::new(w2 - w * w, 2.0 * zeta * wr * w)
                }
            })
            .sum()
    }
}

/// The band reaches 600 Hz, where the transfer function is small, so that the choice
/// of λ matters (below 200 Hz the problem is only mildly ill-posed).
///
/// A thrust-decay torque with a 67 Hz pulsation, starting at 0.3 s (in·lb).
fn truth_torque() -> Vec<f64> {
    (0..SAMPLES)
        .map(|n| {
            let t = n as f64 * DT_S - 0.3;
            if t < 0.0 {
                0.0
            } else {
                let decay = (-t / 0.08).exp();
                4.0e4 * (1.0 - decay) * (-t / 0.6).exp()
                    + 1.5e4 * decay * (2.0 * std::f64::consts::PI * 67.0 * t).sin()
            }
        })
        .collect()
}

fn plan() -> DeconvolutionPlan {
    DeconvolutionPlan::new(fast_len(2 * SAMPLES), DT_S, ranger_transfer(), BAND_HZ).unwrap()
}

/// The response to `torque` on the plan's grid, and the in-band part of the torque,
/// both over the first `keep` samples.
fn respond_over(plan: &DeconvolutionPlan, torque: &[f64], keep: usize) -> (Vec<f64>, Vec<f64>) {
    let fft = RealFft::new(plan.len());
    let spectrum = fft.forward(torque);
    let frequencies = fft.frequencies_hz(DT_S);
    let response: Vec<c64> = spectrum
        .iter()
        .zip(plan.transfer())
        .map(|(t, h)| t * h)
        .collect();
    let banded: Vec<c64> = spectrum
        .iter()
        .zip(&frequencies)
        .map(|(t, &f)| {
            if f <= BAND_HZ.1 {
                *t
            } else {
                c64::new(0.0, 0.0)
            }
        })
        .collect();
    let mut a = fft.inverse(&response);
    let mut t = fft.inverse(&banded);
    a.truncate(keep);
    t.truncate(keep);
    (a, t)
}

/// The response over the record's length: what a recorder would have kept.
fn respond(plan: &DeconvolutionPlan, torque: &[f64]) -> (Vec<f64>, Vec<f64>) {
    respond_over(plan, torque, torque.len())
}

fn add_noise(signal: &[f64], snr_db: f64, seed: u64) -> (Vec<f64>, f64) {
    let rms = (signal.iter().map(|v| v * v).sum::<f64>() / signal.len() as f64).sqrt();
    let sigma = rms / 10f64.powf(snr_db / 20.0);
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let normal = Normal::new(0.0, sigma).unwrap();
    (
        signal.iter().map(|v| v + normal.sample(&mut rng)).collect(),
        sigma,
    )
}

fn relative_error(estimate: &[f64], truth: &[f64]) -> f64 {
    let error: f64 = estimate
        .iter()
        .zip(truth)
        .map(|(e, t)| (e - t).powi(2))
        .sum();
    let norm: f64 = truth.iter().map(|t| t * t).sum();
    (error / norm).sqrt()
}

#[test]
fn noise_free_round_trip_recovers_the_band_to_machine_precision() {
    // The whole periodic response on the padded grid: nothing is cut off, so the only
    // loss is outside the band.
    let plan = plan();
    let (measured, banded) = respond_over(&plan, &truth_torque(), plan.len());
    let result = plan
        .run(&measured, Lambda::Relative(1e-20), Some(0.0))
        .unwrap();
    let error = relative_error(&result.forcing, &banded);
    assert!(error < 1e-9, "relative error {error:e}");
}

#[test]
fn error_falls_as_snr_rises() {
    let plan = plan();
    let (clean, banded) = respond(&plan, &truth_torque());
    let mut previous = f64::INFINITY;
    for snr_db in [20.0, 30.0, 40.0] {
        let (measured, sigma) = add_noise(&clean, snr_db, 7);
        let result = plan.run(&measured, Lambda::Gcv, None).unwrap();
        let error = relative_error(&result.forcing, &banded);
        assert!(
            error < previous,
            "SNR {snr_db} dB: error {error} not below {previous}"
        );
        assert!(error < 0.5, "SNR {snr_db} dB: error {error}");
        // The noise estimate from the spectrum above the band is close to the truth.
        assert!(
            (result.noise_rms / sigma - 1.0).abs() < 0.2,
            "noise {} vs {sigma}",
            result.noise_rms
        );
        // The re-predicted record matches the measured one to within the noise.
        assert!(
            result.residual_rms < 1.3 * sigma,
            "residual {} vs noise {sigma}",
            result.residual_rms
        );
        previous = error;
    }
}

#[test]
fn gcv_and_l_curve_pick_lambda_near_the_best() {
    let plan = plan();
    let (clean, banded) = respond(&plan, &truth_torque());
    let (measured, sigma) = add_noise(&clean, 20.0, 11);
    // The λ that minimizes the true error, on a fine grid.
    let (best_lambda, best_error) = (0..200)
        .map(|i| 10f64.powf(-16.0 + 14.0 * i as f64 / 199.0))
        .map(|l| {
            (
                l,
                relative_error(
                    &plan
                        .run(&measured, Lambda::Relative(l), Some(sigma))
                        .unwrap()
                        .forcing,
                    &banded,
                ),
            )
        })
        .min_by(|a, b| a.1.total_cmp(&b.1))
        .unwrap();
    for criterion in [Lambda::Gcv, Lambda::LCurve, Lambda::Discrepancy] {
        let result = plan.run(&measured, criterion, None).unwrap();
        let ratio = result.lambda_relative / best_lambda;
        assert!(
            (0.2..=5.0).contains(&ratio),
            "{}: λ {:e} against the best {best_lambda:e}",
            criterion.name(),
            result.lambda_relative
        );
        let error = relative_error(&result.forcing, &banded);
        assert!(
            error < 1.5 * best_error,
            "{}: error {error} against {best_error}",
            criterion.name()
        );
    }
    // The Wiener weights come from a raw periodogram, so they are noisier.
    let wiener = plan.run(&measured, Lambda::Wiener, None).unwrap();
    let error = relative_error(&wiener.forcing, &banded);
    assert!(
        error < 3.0 * best_error,
        "wiener: error {error} against {best_error}"
    );
}

#[test]
fn uncertainty_band_covers_the_error() {
    let plan = plan();
    let (clean, _) = respond(&plan, &truth_torque());
    let (measured, _) = add_noise(&clean, 30.0, 5);
    let result = plan.run(&measured, Lambda::Gcv, None).unwrap();
    // Noise-only part: run the same filter on the noise alone (the bias of a
    // regularized solution is not noise and is not in the band).
    let noise: Vec<f64> = measured.iter().zip(&clean).map(|(m, c)| m - c).collect();
    let on_noise = plan
        .run(
            &noise,
            Lambda::Relative(result.lambda_relative),
            Some(result.noise_rms),
        )
        .unwrap();
    let rms = (on_noise.forcing.iter().map(|v| v * v).sum::<f64>() / noise.len() as f64).sqrt();
    assert!(
        (rms / result.forcing_std - 1.0).abs() < 0.3,
        "propagated {} against observed {rms}",
        result.forcing_std
    );
}

#[test]
fn time_domain_inverse_diverges_where_the_frequency_domain_stays_bounded() {
    let plan = plan();
    let (clean, _) = respond(&plan, &truth_torque());
    let (measured, _) = add_noise(&clean, 40.0, 3);
    // Discrete impulse response on the same grid.
    let fft = RealFft::new(plan.len());
    let impulse = fft.inverse(plan.transfer());
    let time_domain = time_domain_inverse(&impulse[..SAMPLES], &measured);
    let frequency_domain = plan.run(&measured, Lambda::Gcv, None).unwrap();
    let peak = |x: &[f64]| x.iter().fold(0.0f64, |a, v| a.max(v.abs()));
    let truth_peak = peak(&truth_torque());
    assert!(peak(&frequency_domain.forcing) < 2.0 * truth_peak);
    let exploded =
        !time_domain.iter().all(|v| v.is_finite()) || peak(&time_domain) > 1e6 * truth_peak;
    assert!(
        exploded,
        "time-domain peak {:e} against truth {truth_peak:e}",
        peak(&time_domain)
    );
}

/// θ̈ at `joint` per unit torque at 41, as [`ranger_transfer`] for 43.
fn ranger_transfer_to(joint: u32) -> impl Fn(f64) -> c64 {
    let model = Model::load(
        common::spec_path("ranger_final.toml"),
        LoadOptions::default(),
    )
    .unwrap();
    let modes = modal::solve(&model).unwrap();
    let (i41, ij) = (
        model.joint_index(JointId::new(41)).unwrap(),
        model.joint_index(JointId::new(joint)).unwrap(),
    );
    let terms: Vec<(f64, f64)> = (0..modes.len())
        .map(|r| {
            (
                modes.component(r, i41) * modes.component(r, ij),
                modes.omega2[r],
            )
        })
        .collect();
    move |f_hz: f64| {
        let w = 2.0 * std::f64::consts::PI * f_hz;
        terms
            .iter()
            .map(|&(p, w2)| {
                if w2 == 0.0 {
                    c64::new(p, 0.0)
                } else {
                    let wr = w2.sqrt();
                    c64::new(-w * w * p, 0.0) / c64::new(w2 - w * w, 2.0 * 0.01 * wr * w)
                }
            })
            .sum()
    }
}

/// The responses of a two-output plan to `torque` (output 0 is joint 43, output 1 is
/// joint 10), over `keep` samples, and the in-band torque.
fn respond_two(plan: &DeconvolutionPlan, torque: &[f64], keep: usize) -> (Vec<Vec<f64>>, Vec<f64>) {
    let fft = RealFft::new(plan.len());
    let spectrum = fft.forward(torque);
    let outputs = (0..2)
        .map(|i| {
            let response: Vec<c64> = spectrum
                .iter()
                .zip(plan.transfer_of(i))
                .map(|(t, h)| t * h)
                .collect();
            let mut a = fft.inverse(&response);
            a.truncate(keep);
            a
        })
        .collect();
    let banded: Vec<c64> = spectrum
        .iter()
        .zip(fft.frequencies_hz(DT_S))
        .map(|(t, f)| {
            if f <= BAND_HZ.1 {
                *t
            } else {
                c64::new(0.0, 0.0)
            }
        })
        .collect();
    let mut t = fft.inverse(&banded);
    t.truncate(keep);
    (outputs, t)
}

fn two_output_plan() -> DeconvolutionPlan {
    let (h43, h10) = (ranger_transfer_to(43), ranger_transfer_to(10));
    DeconvolutionPlan::new_multi(fast_len(2 * SAMPLES), DT_S, &[&h43, &h10], BAND_HZ).unwrap()
}

#[test]
fn two_outputs_noise_free_round_trip_is_exact() {
    let plan = two_output_plan();
    let (outputs, banded) = respond_two(&plan, &truth_torque(), plan.len());
    let views: Vec<&[f64]> = outputs.iter().map(|v| v.as_slice()).collect();
    let result = plan
        .run_outputs(
            &views,
            plan.len(),
            Lambda::Relative(1e-20),
            Some(&[0.0, 0.0]),
        )
        .unwrap();
    let error = relative_error(&result.forcing, &banded);
    assert!(error < 1e-9, "relative error {error:e}");
    assert_eq!(result.predicted_outputs.len(), 2);
}

#[test]
fn two_noisy_outputs_beat_either_alone() {
    let plan = two_output_plan();
    let (h43, h10) = (ranger_transfer_to(43), ranger_transfer_to(10));
    let alone = [
        DeconvolutionPlan::new(plan.len(), DT_S, h43, BAND_HZ).unwrap(),
        DeconvolutionPlan::new(plan.len(), DT_S, h10, BAND_HZ).unwrap(),
    ];
    let (clean, banded) = respond_two(&plan, &truth_torque(), SAMPLES);
    for seed in [21u64, 22, 23] {
        let noisy: Vec<Vec<f64>> = clean
            .iter()
            .enumerate()
            .map(|(i, c)| add_noise(c, 25.0, seed * 10 + i as u64).0)
            .collect();
        let views: Vec<&[f64]> = noisy.iter().map(|v| v.as_slice()).collect();
        let both = plan
            .run_outputs(&views, SAMPLES, Lambda::Gcv, None)
            .unwrap();
        let error_both = relative_error(&both.forcing, &banded);
        for (i, single) in alone.iter().enumerate() {
            let result = single.run(&noisy[i], Lambda::Gcv, None).unwrap();
            let error = relative_error(&result.forcing, &banded);
            assert!(
                error_both < error,
                "seed {seed}: both {error_both} against output {i} alone {error}"
            );
        }
        // The weights follow the estimated noise levels.
        let w = &both.output_weights;
        let s = &both.noise_rms_outputs;
        assert!((w[0] + w[1] - 1.0).abs() < 1e-12);
        assert!((w[0] / w[1] - (s[1] / s[0]).powi(2)).abs() < 1e-9);
    }
}

#[test]
fn unequal_noise_weights_the_quieter_output() {
    // The same output twice, one copy ten times noisier: the least-squares torque is
    // (nearly) that of the quieter copy, better than the plain mean's.
    let h = ranger_transfer();
    let plan =
        DeconvolutionPlan::new_multi(fast_len(2 * SAMPLES), DT_S, &[&h, &h], BAND_HZ).unwrap();
    let single = DeconvolutionPlan::new(plan.len(), DT_S, ranger_transfer(), BAND_HZ).unwrap();
    let (clean, banded) = respond(&single, &truth_torque());
    let (quiet, sigma) = add_noise(&clean, 35.0, 31);
    let noisy: Vec<f64> = {
        let mut rng = ChaCha8Rng::seed_from_u64(32);
        let normal = Normal::new(0.0, 10.0 * sigma).unwrap();
        clean.iter().map(|v| v + normal.sample(&mut rng)).collect()
    };
    let both = plan
        .run_outputs(&[&quiet, &noisy], SAMPLES, Lambda::Gcv, None)
        .unwrap();
    assert!(both.output_weights[0] > 0.98, "{:?}", both.output_weights);
    let mean: Vec<f64> = quiet
        .iter()
        .zip(&noisy)
        .map(|(a, b)| 0.5 * (a + b))
        .collect();
    let on_mean = single.run(&mean, Lambda::Gcv, None).unwrap();
    let (e_both, e_mean) = (
        relative_error(&both.forcing, &banded),
        relative_error(&on_mean.forcing, &banded),
    );
    assert!(
        e_both < 0.5 * e_mean,
        "least squares {e_both} against mean {e_mean}"
    );
}

#[test]
fn extended_records_count_only_the_recorded_samples_for_the_noise() {
    // A record extended by a smooth continuation (as the pipeline's end treatment does)
    // gets the same noise estimate as the record itself, from its recorded length.
    let plan = plan();
    let (clean, _) = respond(&plan, &truth_torque());
    let (measured, sigma) = add_noise(&clean, 30.0, 41);
    let mut extended = measured.clone();
    let last = *measured.last().unwrap();
    extended.extend((0..SAMPLES).map(|j| last * (1.0 - j as f64 / SAMPLES as f64)));
    let result = plan
        .run_outputs(&[&extended], SAMPLES, Lambda::Gcv, None)
        .unwrap();
    assert_eq!(result.forcing.len(), SAMPLES);
    assert!(
        (result.noise_rms / sigma - 1.0).abs() < 0.2,
        "noise {} against {sigma}",
        result.noise_rms
    );
    let discrepancy = plan
        .run_outputs(&[&extended], SAMPLES, Lambda::Discrepancy, Some(&[sigma]))
        .unwrap();
    assert!(
        (discrepancy.residual_rms / sigma - 1.0).abs() < 0.2,
        "discrepancy residual {} against {sigma}",
        discrepancy.residual_rms
    );
}

#[test]
fn time_domain_and_frequency_domain_on_one_record() {
    // The same noise-free-but-rounded record: the time-domain inverse is exact only in
    // exact arithmetic; with 1e-9 relative noise it already explodes, while the
    // regularized solution stays within a few per cent of the truth.
    let plan = plan();
    let (clean, banded) = respond(&plan, &truth_torque());
    let (measured, _) = add_noise(&clean, 180.0, 9);
    let fft = RealFft::new(plan.len());
    let impulse = fft.inverse(plan.transfer());
    let time_domain = time_domain_inverse(&impulse[..SAMPLES], &measured);
    let frequency_domain = plan.run(&measured, Lambda::Gcv, None).unwrap();
    let peak = |x: &[f64]| x.iter().fold(0.0f64, |a, v| a.max(v.abs()));
    assert!(relative_error(&frequency_domain.forcing, &banded) < 0.05);
    let exploded =
        !time_domain.iter().all(|v| v.is_finite()) || peak(&time_domain) > 1e3 * peak(&banded);
    assert!(exploded, "time-domain peak {:e}", peak(&time_domain));
}

/// Oracle: the mean squared error over many noisy realizations. At a fixed λ the
/// expected recovery's squared error (its noise-free bias, plus `m·forcing_std²`) is
/// exactly that mean; with GCV, λ from the expected data is the one realizations pick.
#[test]
fn expected_recovery_is_the_mean_over_noise_realizations() {
    let plan = plan();
    let torque = truth_torque();
    let (clean, band) = respond(&plan, &torque);
    let m = clean.len();
    let sigma = add_noise(&clean, 25.0, 0).1;
    for lambda in [Lambda::Relative(1e-7), Lambda::Gcv] {
        let expected = plan.run_expected(&[&clean], m, lambda, &[sigma]).unwrap();
        let bias: f64 = expected
            .forcing
            .iter()
            .zip(&band)
            .map(|(a, b)| (a - b).powi(2))
            .sum();
        let predicted = bias + m as f64 * expected.forcing_std.powi(2);
        let runs = 200;
        let (mut mean_square, mut lambdas) = (0.0, Vec::new());
        for seed in 0..runs {
            let (noisy, _) = add_noise(&clean, 25.0, 1000 + seed);
            let run = plan.run(&noisy, lambda, Some(sigma)).unwrap();
            mean_square += run
                .forcing
                .iter()
                .zip(&band)
                .map(|(a, b)| (a - b).powi(2))
                .sum::<f64>()
                / runs as f64;
            lambdas.push(run.lambda_relative);
        }
        let ratio = predicted / mean_square;
        // 200 realizations of a sum over ~3000 independent bins: a few % of scatter.
        assert!(
            (0.93..1.07).contains(&ratio),
            "{lambda:?}: expected {predicted:e}, mean {mean_square:e}"
        );
        lambdas.sort_by(f64::total_cmp);
        let median = lambdas[runs as usize / 2];
        assert!(
            (expected.lambda_relative / median - 1.0).abs() < 0.3,
            "{lambda:?}: λ {} against the realizations' median {median}",
            expected.lambda_relative
        );
    }
    assert!(plan
        .run_expected(&[&clean], m, Lambda::Gcv, &[0.0])
        .is_err());
    let spectrum = plan.spectrum(&clean).unwrap();
    assert!(plan
        .expected_forcing(&[&spectrum], m, Lambda::Gcv, &[f64::NAN])
        .is_err());
}
