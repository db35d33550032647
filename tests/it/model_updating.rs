//! `[uncertainty]` in specs, model updating against modes of a perturbed "true" vehicle,
//! the updated spec, and the Monte Carlo over model uncertainty.

use crate::common;
use beco::model::{DampingScope, JointId, LoadOptions, Model, ModelError};

const BASE: &str = r#"name = "four joints"
joints = [
  { id = 1, station = 0.0, inertia = 1e5 },
  { id = 2, station = 1.0, inertia = 2e5 },
  { id = 3, station = 2.0, inertia = 3e5 },
  { id = 4, station = 3.0, inertia = 0.0 },
]
springs = [
  { between = [1, 2], k = 1e8 },
  { between = [2, 3], k = 2e8 },
  { between = [3, 4], k = 3e8 },
]
"#;

fn parse(uncertainty: &str) -> Result<Model, ModelError> {
    Model::from_spec_str(
        &format!("{BASE}\n[uncertainty]\n{uncertainty}"),
        "test.toml",
        LoadOptions::default(),
    )
}

/// The error's `file:line:col: message`, checked for the line and the text.
fn rejected(uncertainty: &str, line: usize, expected: &str) {
    let message = parse(uncertainty)
        .expect_err("the spec must be refused")
        .to_string();
    assert!(
        message.starts_with(&format!("test.toml:{line}:")),
        "wrong place: {message}"
    );
    assert!(message.contains(expected), "`{expected}` not in: {message}");
}

#[test]
fn uncertainty_table_is_read() {
    let model = parse(
        "damping_sigma_pct = 40\ndamping_modes = \"uniform\"\n\
         springs = [{ between = [2, 1], sigma_pct = 12.5, note = \"why\" }]\n\
         [[uncertainty.inertias]]\njoint = 3\nsigma_pct = 5\n",
    )
    .unwrap();
    let u = model.uncertainty();
    assert_eq!(u.spring_sigma_pct(0), Some(12.5));
    assert_eq!(u.spring_sigma_pct(1), None);
    assert_eq!(u.springs()[0].note.as_deref(), Some("why"));
    assert_eq!(u.inertia_sigma_pct(2), Some(5.0));
    assert_eq!(u.inertia_sigma_pct(0), None);
    assert_eq!(u.damping_sigma_pct(), Some(40.0));
    assert_eq!(u.damping_scope(), DampingScope::Uniform);

    let exact = Model::from_spec_str(BASE, "t", LoadOptions::default()).unwrap();
    assert!(exact.uncertainty().is_empty());
    assert_eq!(exact.uncertainty().damping_scope(), DampingScope::PerMode);
}

#[test]
fn bad_uncertainty_is_refused_with_its_place() {
    rejected(
        "springs = [{ between = [1, 3], sigma_pct = 10 }]",
        15,
        "uncertainty: the spec has no spring between joints 1 and 3",
    );
    rejected(
        "springs = [{ between = [1, 9], sigma_pct = 10 }]",
        15,
        "names joint 9, which the spec does not define",
    );
    rejected(
        "springs = [{ between = [1, 2], sigma_pct = 10 },\n  { between = [2, 1], sigma_pct = 5 }]",
        16,
        "spring 2-1 is listed twice",
    );
    rejected(
        "springs = [{ between = [1, 2], sigma_pct = -3 }]",
        15,
        "must be a percentage above 0 and at most 100",
    );
    rejected(
        "springs = [{ between = [1, 2], sigma_pct = nan }]",
        15,
        "sigma_pct of spring 1-2 is NaN",
    );
    rejected("damping_sigma_pct = 250", 15, "at most 100");
    rejected(
        "inertias = [{ joint = 4, sigma_pct = 5 }]",
        15,
        "joint 4 has no inertia",
    );
    rejected(
        "damping_modes = \"every\"",
        15,
        "give \"per-mode\" or \"uniform\"",
    );
    rejected(
        "springs = [{ between = [1, 2], sigma = 10 }]",
        15,
        "unknown key `sigma`; expected one of between, sigma_pct, note",
    );
    rejected(
        "dampnig_sigma_pct = 10",
        15,
        "did you mean `damping_sigma_pct`?",
    );
}

#[test]
fn shipped_specs_carry_the_memorandum_uncertainty() {
    let ranger = Model::load(
        common::spec_path("ranger_final.toml"),
        LoadOptions::default(),
    )
    .unwrap();
    let u = ranger.uncertainty();
    let spring = |a: u32, b: u32| {
        let (a, b) = (
            ranger.joint_index(JointId::new(a)).unwrap(),
            ranger.joint_index(JointId::new(b)).unwrap(),
        );
        ranger
            .springs()
            .iter()
            .position(|s| (s.a, s.b) == (a, b))
            .unwrap()
    };
    assert_eq!(u.spring_sigma_pct(spring(44, 45)), Some(25.0));
    assert_eq!(u.spring_sigma_pct(spring(41, 46)), Some(10.0));
    assert_eq!(u.spring_sigma_pct(spring(1, 2)), None);
    assert_eq!(u.damping_sigma_pct(), Some(50.0));
    let surveyor = Model::load(
        common::spec_path("surveyor_final.toml"),
        LoadOptions::default(),
    )
    .unwrap();
    assert_eq!(surveyor.uncertainty().springs().len(), 4);
}

mod updating {
    use crate::common;
    use beco::modal;
    use beco::model::{JointId, LoadOptions, Model};
    use beco::update::{self, ModalTarget, Parameter, Prior, UpdateOptions};
    use rand::SeedableRng;
    use rand_distr::{Distribution, Normal};

    fn ranger() -> Model {
        Model::load(
            common::spec_path("ranger_final.toml"),
            LoadOptions::default(),
        )
        .unwrap()
    }

    fn spring(model: &Model, a: u32, b: u32) -> usize {
        let (a, b) = (
            model.joint_index(JointId::new(a)).unwrap(),
            model.joint_index(JointId::new(b)).unwrap(),
        );
        model
            .springs()
            .iter()
            .position(|s| (s.a, s.b) == (a, b) || (s.a, s.b) == (b, a))
            .unwrap()
    }

    /// The issue's perturbed vehicle: payload spring −15 %, adapter spring +8 %, first
    /// engine branch −10 %, damping 2 % instead of 1 %.
    pub fn true_vehicle(nominal: &Model) -> Model {
        let mut truth = nominal.clone();
        for (a, b, factor) in [(44, 45, 0.85), (43, 44, 1.08), (41, 46, 0.90)] {
            let s = spring(nominal, a, b);
            truth
                .set_stiffness(s, nominal.springs()[s].k * factor)
                .unwrap();
        }
        let mut damping = nominal.damping().clone();
        damping.default_zeta = 0.02;
        truth.set_damping(damping).unwrap();
        truth
    }

    /// Measured modes of `truth`: its first `count` elastic modes, frequencies with a
    /// relative σ, damping with a relative σ, each seen by `flights` flights with seeded
    /// errors of that σ.
    fn measured(
        truth: &Model,
        count: usize,
        flights: usize,
        f_sigma: f64,
        z_sigma: f64,
        seed: u64,
    ) -> Vec<ModalTarget> {
        let modes = modal::solve(truth).unwrap();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        let unit = Normal::new(0.0, 1.0).unwrap();
        let mut targets = Vec::new();
        for flight in 0..flights {
            for e in 1..=count {
                let f = modes.frequency_hz[modes.rigid_count + e - 1];
                let zeta = truth.damping().zeta(e);
                targets.push(ModalTarget {
                    source: format!("flight {flight}"),
                    elastic_mode: e,
                    frequency_hz: f * (1.0 + f_sigma * unit.sample(&mut rng)),
                    frequency_std_hz: f * f_sigma,
                    damping_ratio: Some(zeta * (1.0 + z_sigma * unit.sample(&mut rng))),
                    damping_std: Some(zeta * z_sigma),
                });
            }
        }
        targets
    }

    /// The priors of the spec's `[uncertainty]`, damping as one factor.
    fn spec_priors(model: &Model) -> Vec<Prior> {
        update::uncertain_parameters(model, 0)
            .into_iter()
            .chain([Parameter::DampingUniform])
            .filter_map(|p| Prior::from_spec(model, p))
            .collect()
    }

    #[test]
    fn updating_recovers_what_the_data_can_see_and_says_what_it_cannot() {
        let nominal = ranger();
        let truth = true_vehicle(&nominal);
        // Four flights, the first six elastic modes, 0.2 % and 10 % measurement σ.
        let targets = measured(&truth, 6, 4, 0.002, 0.1, 1);
        let priors = spec_priors(&nominal);
        let result =
            update::update(&nominal, &priors, &targets, &UpdateOptions::default()).unwrap();
        assert!(result.converged, "{:?}", result.warnings);
        let true_theta = |name: &str| match name {
            "k 44-45" => 0.85f64.ln(),
            "k 43-44" => 1.08f64.ln(),
            "k 41-46" => 0.90f64.ln(),
            "zeta (all modes)" => 2.0f64.ln(),
            _ => 0.0,
        };
        for p in &result.parameters {
            let sigma = p.posterior_sigma_pct / 100.0;
            assert!(p.posterior_sigma_pct <= p.prior_sigma_pct + 1e-9, "{p:?}");
            if p.seen {
                let off = (p.theta - true_theta(&p.name)).abs();
                assert!(
                    off <= 2.0 * sigma,
                    "{}: off by {off:.4}, 2σ = {:.4}",
                    p.name,
                    2.0 * sigma
                );
            }
        }
        let seen: Vec<&str> = result
            .parameters
            .iter()
            .filter(|p| p.seen)
            .map(|p| p.name.as_str())
            .collect();
        for name in ["k 44-45", "k 43-44", "k 41-46", "zeta (all modes)"] {
            assert!(seen.contains(&name), "{name} should be seen: {seen:?}");
        }
        // The adapter base spring moves no mode the data hold: the posterior is the prior.
        assert_eq!(result.identifiability.unseen, vec!["k 5-43".to_string()]);
        let unseen = &result.parameters[0];
        assert!(unseen.posterior_sigma_pct > 0.9 * unseen.prior_sigma_pct);
        assert!(result.identifiability.data_rank >= 4);
        assert!(result.identifiability.condition_number > 1e4);
        // The frequencies now match within the measurement σ; before they did not.
        assert!(result.chi2_before > 20.0 * result.chi2_after);
        assert!(result.chi2_after < 2.0 * result.data_count as f64);
        for m in &result.matches {
            let (before, after) = m.frequency_error_pct();
            assert!(after.abs() < 0.8, "{m:?}");
            if m.elastic_mode_before == 1 {
                assert!(before > 4.0 && after.abs() < 0.5, "{m:?}");
            }
        }
        // Correlations: a symmetric matrix with a unit diagonal.
        for (i, row) in result.correlation.iter().enumerate() {
            assert!((row[i] - 1.0).abs() < 1e-12);
            for (j, c) in row.iter().enumerate() {
                assert!((c - result.correlation[j][i]).abs() < 1e-12 && c.abs() <= 1.0 + 1e-12);
            }
        }
    }

    #[test]
    fn exact_modes_give_back_the_true_model() {
        let nominal = ranger();
        let truth = true_vehicle(&nominal);
        let mut targets = measured(&truth, 6, 1, 0.0, 0.0, 2);
        for t in &mut targets {
            t.frequency_std_hz = 1e-6 * t.frequency_hz;
            t.damping_std = Some(1e-6);
        }
        let priors: Vec<Prior> = [
            Parameter::Stiffness(spring(&nominal, 44, 45)),
            Parameter::Stiffness(spring(&nominal, 43, 44)),
            Parameter::Stiffness(spring(&nominal, 41, 46)),
            Parameter::DampingUniform,
        ]
        .into_iter()
        .map(|parameter| Prior {
            parameter,
            sigma_pct: 30.0,
        })
        .collect();
        let options = UpdateOptions {
            frequency_floor_pct: 0.0,
            damping_floor_pct: 0.0,
            ..UpdateOptions::default()
        };
        let result = update::update(&nominal, &priors, &targets, &options).unwrap();
        let expected = [0.85, 1.08, 0.90, 2.0];
        for (p, factor) in result.parameters.iter().zip(expected) {
            assert!(
                (p.after / p.before / factor - 1.0).abs() < 1e-6,
                "{}: factor {} against {factor}",
                p.name,
                p.after / p.before
            );
        }
        let updated = modal::solve(&result.model).unwrap();
        let true_modes = modal::solve(&truth).unwrap();
        for r in 1..8 {
            let (a, b) = (updated.frequency_hz[r], true_modes.frequency_hz[r]);
            assert!((a / b - 1.0).abs() < 1e-8, "mode {r}: {a} against {b}");
        }
        assert!((result.model.damping().default_zeta - 0.02).abs() < 1e-8);
    }

    /// Two branches on a heavy base: branch A (joint 2) at about 10 Hz, branch B (joint 3)
    /// at about 12 Hz. The truth has A stiffened to 14 Hz, above B: the modes swap order.
    fn two_branches(k_a: f64) -> Model {
        let text = format!(
            "name = \"two branches\"\n\
             joints = [{{ id = 1, station = 0, inertia = 1e9 }}, {{ id = 2, station = 1, inertia = 386 }}, {{ id = 3, station = 2, inertia = 386 }}]\n\
             springs = [{{ between = [1, 2], k = {k_a:e} }}, {{ between = [1, 3], k = {:e} }}]\n\
             [damping]\ndefault_zeta = 0.01\n[[damping.modes]]\nmode = 1\nzeta = 0.03\n",
            (2.0 * std::f64::consts::PI * 12.0f64).powi(2)
        );
        Model::from_spec_str(&text, "two.toml", LoadOptions::default()).unwrap()
    }

    #[test]
    fn pairing_survives_modes_that_swap_order() {
        let w = |f: f64| (2.0 * std::f64::consts::PI * f).powi(2);
        let nominal = two_branches(w(10.0));
        let truth = two_branches(w(14.0));
        let truth_hz = modal::solve(&truth).unwrap().frequency_hz;
        assert!((truth_hz[1] - 12.0).abs() < 0.01 && (truth_hz[2] - 14.0).abs() < 0.01);
        // Identification pairs the 14 Hz mode with branch A, the spec's elastic mode 1.
        let target = |mode: usize, f: f64| ModalTarget {
            source: "test".into(),
            elastic_mode: mode,
            frequency_hz: f,
            frequency_std_hz: 0.01,
            damping_ratio: None,
            damping_std: None,
        };
        let targets = [target(1, truth_hz[2]), target(2, truth_hz[1])];
        let priors = [
            Prior {
                parameter: Parameter::Stiffness(0),
                sigma_pct: 60.0,
            },
            Prior {
                parameter: Parameter::Stiffness(1),
                sigma_pct: 10.0,
            },
        ];
        let result =
            update::update(&nominal, &priors, &targets, &UpdateOptions::default()).unwrap();
        let factor = result.parameters[0].after / result.parameters[0].before;
        assert!((factor / 1.96 - 1.0).abs() < 0.01, "k_A factor {factor}");
        assert!((result.parameters[1].change_pct).abs() < 0.5);
        assert_eq!(result.mode_map[..2], [2, 1]);
        assert_eq!(result.matches[0].elastic_mode_after, 2);
        assert!(result.matches[0].shape_overlap > 0.99);
        // Branch A's own damping (mode 1 in the spec) moved with it to mode 2.
        assert_eq!(result.model.damping().zeta(2), 0.03);
        assert_eq!(result.model.damping().zeta(1), 0.01);
    }

    #[test]
    fn bad_requests_are_errors() {
        let nominal = ranger();
        let targets = measured(&nominal, 2, 1, 0.001, 0.1, 3);
        let prior = Prior {
            parameter: Parameter::Stiffness(spring(&nominal, 44, 45)),
            sigma_pct: 10.0,
        };
        let options = UpdateOptions::default();
        let message = |r: Result<update::Update, update::UpdateError>| r.unwrap_err().to_string();
        assert!(
            message(update::update(&nominal, &[prior], &[], &options)).contains("no measured mode")
        );
        assert!(
            message(update::update(&nominal, &[], &targets, &options)).contains("nothing to vary")
        );
        assert!(message(update::update(
            &nominal,
            &[prior, prior],
            &targets,
            &options
        ))
        .contains("given twice"));
        let mut far = targets.clone();
        far[0].elastic_mode = 99;
        assert!(message(update::update(&nominal, &[prior], &far, &options))
            .contains("the model has 46"));
        let mut nan = targets.clone();
        nan[1].frequency_hz = f64::NAN;
        assert!(message(update::update(&nominal, &[prior], &nan, &options))
            .contains("finite and positive"));
    }

    #[test]
    fn a_common_damping_factor_carries_to_the_modes_no_measurement_damps() {
        // Damping twice the spec's, measured (near exactly) on modes 1 and 2 only; the
        // frequencies are the spec's. A common factor (θ_u, σ_u) and each measured mode's
        // own (θ_e, σ_e): with data this sharp θ_u + θ_e = ln 2, and the prior's minimum
        // is the closed form θ_u = n·ln 2·σ_u² / (σ_e² + n·σ_u²), n = 2: ⅔ ln 2 at equal σ.
        let nominal = ranger();
        let mut truth = nominal.clone();
        let mut damping = nominal.damping().clone();
        damping.default_zeta *= 2.0;
        truth.set_damping(damping).unwrap();
        let targets = measured(&truth, 2, 1, 1e-7, 1e-7, 5);
        let prior = |parameter| Prior {
            parameter,
            sigma_pct: 10.0,
        };
        let priors = [
            prior(Parameter::DampingUniform),
            prior(Parameter::DampingMode(1)),
            prior(Parameter::DampingMode(2)),
        ];
        let options = UpdateOptions {
            damping_floor_pct: 1e-4,
            ..UpdateOptions::default()
        };
        let result = update::update(&nominal, &priors, &targets, &options).unwrap();
        let ln2 = 2f64.ln();
        let common = result.parameters[0].theta;
        assert!(
            (common / (2.0 / 3.0 * ln2) - 1.0).abs() < 1e-3,
            "θ_u {common}"
        );
        for p in &result.parameters[1..] {
            assert!((p.theta / (ln2 / 3.0) - 1.0).abs() < 1e-3, "{p:?}");
            // Reported: the mode's ratio with both factors.
            assert!((p.after / (2.0 * p.before) - 1.0).abs() < 1e-5, "{p:?}");
            assert!((p.change_pct - 100.0).abs() < 1e-3, "{p:?}");
        }
        let zeta = |e| result.model.damping().zeta(e);
        assert!((zeta(1) / 0.02 - 1.0).abs() < 1e-5, "{}", zeta(1));
        // An unmeasured mode takes the common factor, not the spec's ratio.
        let expected = 0.01 * (2.0 / 3.0 * ln2).exp();
        assert!((zeta(3) / expected - 1.0).abs() < 1e-3, "{}", zeta(3));
    }

    /// The update's cost at θ, computed apart from it: the model changed through
    /// `update::apply`, its modes solved afresh (the first modes of this vehicle keep
    /// their order), no floors on the σ.
    fn independent_cost(
        nominal: &Model,
        priors: &[Prior],
        targets: &[ModalTarget],
        theta: &[f64],
    ) -> f64 {
        let parameters: Vec<Parameter> = priors.iter().map(|p| p.parameter).collect();
        let model = update::apply(nominal, &parameters, theta, None).unwrap();
        let modes = modal::solve(&model).unwrap();
        let data: f64 = targets
            .iter()
            .map(|t| {
                let f = modes.frequency_hz[modes.rigid_count + t.elastic_mode - 1];
                let zeta = model.damping().zeta(t.elastic_mode);
                ((f - t.frequency_hz) / t.frequency_std_hz).powi(2)
                    + ((zeta - t.damping_ratio.unwrap()) / t.damping_std.unwrap()).powi(2)
            })
            .sum();
        let prior: f64 = priors
            .iter()
            .zip(theta)
            .map(|(p, t)| (t / (p.sigma_pct / 100.0)).powi(2))
            .sum();
        data + prior
    }

    #[test]
    fn the_iterations_do_not_depend_on_the_last_bits_along_a_flat_valley() {
        // The payload and adapter springs, which the first modes see almost only in
        // combination (correlated beyond −0.9), with the engine branch and the damping.
        let nominal = ranger();
        let truth = true_vehicle(&nominal);
        let targets = measured(&truth, 5, 4, 0.001, 0.1, 3);
        let priors: Vec<Prior> = [(44, 45), (43, 44), (41, 46)]
            .into_iter()
            .map(|(a, b)| Parameter::Stiffness(spring(&nominal, a, b)))
            .chain([Parameter::DampingUniform])
            .map(|p| Prior::from_spec(&nominal, p).unwrap())
            .collect();
        let options = UpdateOptions {
            frequency_floor_pct: 0.0,
            damping_floor_pct: 0.0,
            ..UpdateOptions::default()
        };
        let run = |relative: f64| {
            let moved: Vec<ModalTarget> = targets
                .iter()
                .map(|t| ModalTarget {
                    frequency_hz: t.frequency_hz * (1.0 + relative),
                    ..t.clone()
                })
                .collect();
            update::update(&nominal, &priors, &moved, &options).unwrap()
        };
        let reference = run(0.0);
        assert!(reference.converged);
        assert!(
            reference.correlation[0][1] < -0.9,
            "{:?}",
            reference.correlation
        );
        let sigma: Vec<f64> = (0..priors.len())
            .map(|i| reference.covariance[i][i].sqrt())
            .collect();
        for k in [-5.0, -3.0, -2.0, -1.0, 1.0, 2.0, 3.0, 5.0] {
            let other = run(k * 1e-13);
            assert_eq!(other.iterations, reference.iterations, "moved by {k}e-13");
            for (i, (a, b)) in other
                .parameters
                .iter()
                .zip(&reference.parameters)
                .enumerate()
            {
                assert!(
                    (a.theta - b.theta).abs() < 1e-6 * sigma[i],
                    "{}: {} against {}",
                    a.name,
                    a.theta,
                    b.theta
                );
            }
        }
        // A minimum of the cost computed apart: no step of 10⁻³ posterior σ along a
        // parameter or along the valley (the posterior's principal directions) lowers it
        // (at the minimum such a step raises it by about 10⁻⁶; a point 10⁻³ σ off the
        // minimum would be lowered by as much along the way back).
        let theta: Vec<f64> = reference.parameters.iter().map(|p| p.theta).collect();
        let at = independent_cost(&nominal, &priors, &targets, &theta);
        let n = theta.len();
        let covariance = faer::Mat::from_fn(n, n, |i, j| reference.covariance[i][j]);
        let eigen = covariance.self_adjoint_eigen(faer::Side::Lower).unwrap();
        let mut directions: Vec<Vec<f64>> = (0..n)
            .map(|i| {
                (0..n)
                    .map(|j| if i == j { sigma[i] } else { 0.0 })
                    .collect()
            })
            .collect();
        for c in 0..n {
            let length = eigen.S()[c].max(0.0).sqrt();
            directions.push((0..n).map(|j| eigen.U()[(j, c)] * length).collect());
        }
        for d in &directions {
            for sign in [-1.0, 1.0] {
                let step: Vec<f64> = (0..n).map(|j| theta[j] + sign * 1e-3 * d[j]).collect();
                let cost = independent_cost(&nominal, &priors, &targets, &step);
                assert!(cost > at, "{cost} below {at} along {d:?}");
            }
        }
    }

    #[test]
    fn samples_have_the_distribution_they_claim() {
        let nominal = ranger();
        let truth = true_vehicle(&nominal);
        let targets = measured(&truth, 6, 4, 0.002, 0.1, 1);
        let result = update::update(
            &nominal,
            &spec_priors(&nominal),
            &targets,
            &UpdateOptions::default(),
        )
        .unwrap();
        let posterior = result.posterior(&nominal);
        let draws = posterior.sample(20_000, 7);
        let n = draws[0].len();
        let mean: Vec<f64> = (0..n)
            .map(|i| draws.iter().map(|d| d[i]).sum::<f64>() / draws.len() as f64)
            .collect();
        for i in 0..n {
            let sigma = result.covariance[i][i].sqrt();
            assert!((mean[i] - result.parameters[i].theta).abs() < 4.0 * sigma / 141.0);
            for j in 0..n {
                let c: f64 = draws
                    .iter()
                    .map(|d| (d[i] - mean[i]) * (d[j] - mean[j]))
                    .sum::<f64>()
                    / (draws.len() - 1) as f64;
                let expected = result.covariance[i][j];
                let scale = (result.covariance[i][i] * result.covariance[j][j]).sqrt();
                assert!(
                    (c - expected).abs() < 0.05 * scale,
                    "cov[{i}][{j}] {c} vs {expected}"
                );
            }
        }
        // The same seed gives the same draws; the mean model is the updated one.
        assert_eq!(posterior.sample(3, 7), draws[..3].to_vec());
        let mean_model = posterior.mean_model().unwrap();
        for (a, b) in mean_model.springs().iter().zip(result.model.springs()) {
            assert_eq!(a.k, b.k);
        }
        // The prior: independent, σ as the spec says.
        let prior = update::Distribution::prior(&nominal, 3).unwrap();
        assert_eq!(prior.parameters().len(), 5 + 3);
        let draws = prior.sample(20_000, 1);
        let sd =
            |i: usize| (draws.iter().map(|d| d[i] * d[i]).sum::<f64>() / draws.len() as f64).sqrt();
        assert!((sd(2) / 0.25 - 1.0).abs() < 0.03, "{}", sd(2));
        assert!((sd(7) / 0.50 - 1.0).abs() < 0.03, "{}", sd(7));
    }
}

mod updated_spec {
    use super::updating::true_vehicle;
    use crate::common;
    use beco::modal;
    use beco::model::{JointId, LoadOptions, Model};
    use beco::update::Distribution;
    use std::path::PathBuf;
    use std::process::Command;

    fn beco(args: &[&str]) -> std::process::Output {
        Command::new(env!("CARGO_BIN_EXE_beco"))
            .current_dir(env!("CARGO_MANIFEST_DIR"))
            .env("SOURCE_DATE_EPOCH", "1765756800")
            .args(args)
            .output()
            .unwrap()
    }

    /// A measured-mode table of the true vehicle's first five modes, 0.1 % and 10 %.
    fn modes_csv(name: &str) -> PathBuf {
        let nominal = Model::load(
            common::spec_path("ranger_final.toml"),
            LoadOptions::default(),
        )
        .unwrap();
        let truth = true_vehicle(&nominal);
        let modes = modal::solve(&truth).unwrap();
        let mut text =
            String::from("source,mode,frequency_hz,frequency_std_hz,damping_ratio,damping_std\n");
        for e in 1..=5 {
            let f = modes.frequency_hz[e];
            text += &format!("test,,{f},{},0.02,0.002\n", f * 1e-3);
        }
        let path = common::scratch_file("updated-spec", name);
        std::fs::write(&path, text).unwrap();
        path
    }

    #[test]
    fn the_updated_spec_keeps_the_original_and_round_trips() {
        let csv = modes_csv("modes.csv");
        let out = common::scratch_file("updated-spec", "updated.toml");
        let run = beco(&[
            "update",
            "specs/ranger_final.toml",
            "--modes",
            csv.to_str().unwrap(),
            "--vary",
            "44-45,43-44,41-46",
            "--damping",
            "uniform",
            "--out",
            out.to_str().unwrap(),
        ]);
        let stderr = String::from_utf8_lossy(&run.stderr);
        assert!(run.status.success(), "{stderr}");
        let report = String::from_utf8_lossy(&run.stdout);
        assert!(
            report.contains("k 44-45") && report.contains("zeta (all modes)"),
            "{report}"
        );
        let text = std::fs::read_to_string(&out).unwrap();
        let original = std::fs::read_to_string(common::spec_path("ranger_final.toml")).unwrap();
        // Comments and layout of the original stay.
        for kept in [
            "# Atlas/Agena/Ranger Block III -- JPL final torsion model (Fig. 13 of the memorandum).",
            "# Section II-A-4: theta''_43 = (g/d) (a12 + (3.5/4.4) a11), d = 60.5 in (radius 30.25 in).",
            "  { id = 45, station = 215.0,   inertia = 0.97810e5, label = \"Ranger first cantilever torsion mode (equivalent branch)\" },",
            "  { between = [5, 43], k = 0.6690e9 },",
            "[uncertainty]",
        ] {
            assert!(original.contains(kept) && text.contains(kept), "lost: {kept}");
        }
        assert!(text.contains("# Updated by beco 0.1.0 on 2025-12-15 from specs/ranger_final.toml"));
        assert!(!text.contains("{ between = [44, 45], k = 0.9520e8 }"));
        assert!(
            !text.contains("TM 33-277, Table 4"),
            "the published table is replaced"
        );
        let sha = beco::io::sha256_hex(std::fs::read(&csv).unwrap().as_slice());
        assert!(text.contains(&sha), "the record's SHA-256 is recorded");

        // It loads: the values are the update's, the posterior is there.
        let updated = Model::load(&out, LoadOptions::default()).unwrap();
        let posterior = updated.posterior().expect("[update] is read");
        assert_eq!(posterior.parameters.len(), 4);
        assert_eq!(
            posterior.from_spec.as_deref(),
            Some("specs/ranger_final.toml")
        );
        let spring = |m: &Model, a: u32, b: u32| {
            let (a, b) = (
                m.joint_index(JointId::new(a)).unwrap(),
                m.joint_index(JointId::new(b)).unwrap(),
            );
            m.springs().iter().find(|s| (s.a, s.b) == (a, b)).unwrap().k
        };
        assert!((spring(&updated, 44, 45) / 0.9520e8 / 0.85 - 1.0).abs() < 0.03);
        assert!((updated.damping().default_zeta / 0.02 - 1.0).abs() < 0.1);
        // A Monte Carlo on it samples the posterior, narrower than the prior.
        let distribution = Distribution::of_spec(&updated, 5).unwrap();
        assert_eq!(distribution.parameters().len(), 4);
        assert!(distribution.sigma().iter().all(|s| *s < 0.1));

        // `modes --compare` pairs the measured modes and finds the match.
        let compare = beco(&["modes", out.to_str().unwrap(), "--compare"]);
        let table = String::from_utf8_lossy(&compare.stdout);
        assert!(
            compare.status.success(),
            "{}",
            String::from_utf8_lossy(&compare.stderr)
        );
        assert!(table.contains("ζ table"), "{table}");
        let rows: Vec<&str> = table
            .lines()
            .skip_while(|l| !l.starts_with("Compared with"))
            .skip(2)
            .take(5)
            .collect();
        assert_eq!(rows.len(), 5, "{table}");
        for row in rows {
            assert!(row.contains(" ok"), "not within tolerance: {row}");
        }
        let nominal_compare = beco(&["modes", "specs/ranger_final.toml", "--compare"]);
        assert!(nominal_compare.status.success());

        // Editing an updated value afterwards makes the posterior stale: refused.
        let edited = text.replacen("default_zeta = ", "default_zeta = 0.5 # ", 1);
        let path = common::scratch_file("updated-spec", "edited.toml");
        std::fs::write(&path, edited).unwrap();
        let error = Model::load(&path, LoadOptions::default())
            .unwrap_err()
            .to_string();
        assert!(
            error.contains("the posterior no longer describes the model"),
            "{error}"
        );
    }

    #[test]
    fn tables_of_springs_and_bad_requests() {
        // A spec written with [[springs]] tables is edited in that form.
        let text = "name = \"two\"\n[[joints]]\nid = 1\nstation = 0\ninertia = 1e5\n\
                    [[joints]]\nid = 2\nstation = 1\ninertia = 1e5\n\
                    # the one spring\n[[springs]]\nbetween = [1, 2]\nk = 1e8\n\
                    [damping]\ndefault_zeta = 0.01\n";
        let spec = common::scratch_file("updated-spec", "two.toml");
        std::fs::write(&spec, text).unwrap();
        let f = (2.0e8 * 386.0 / 1e5f64).sqrt() / (2.0 * std::f64::consts::PI);
        let csv = common::scratch_file("updated-spec", "two.csv");
        std::fs::write(
            &csv,
            format!("frequency_hz,frequency_std_hz\n{}, 0.001\n", f * 1.1),
        )
        .unwrap();
        let out = common::scratch_file("updated-spec", "two_updated.toml");
        let run = beco(&[
            "update",
            spec.to_str().unwrap(),
            "--modes",
            csv.to_str().unwrap(),
            "--vary",
            "1-2",
            "--prior-pct",
            "50",
            "--out",
            out.to_str().unwrap(),
        ]);
        assert!(
            run.status.success(),
            "{}",
            String::from_utf8_lossy(&run.stderr)
        );
        let written = std::fs::read_to_string(&out).unwrap();
        assert!(
            written.contains("# the one spring\n[[springs]]\nbetween = [1, 2]\nk = 1.2"),
            "{written}"
        );
        let updated = Model::load(&out, LoadOptions::default()).unwrap();
        assert!((updated.springs()[0].k / 1e8 / 1.21 - 1.0).abs() < 1e-3);

        // No prior for the varied spring: a usage error that says what to do.
        let run = beco(&[
            "update",
            spec.to_str().unwrap(),
            "--modes",
            csv.to_str().unwrap(),
            "--vary",
            "1-2",
        ]);
        assert_eq!(run.status.code(), Some(2));
        assert!(String::from_utf8_lossy(&run.stderr).contains("give --prior-pct"));
        // The input is never overwritten.
        let run = beco(&[
            "update",
            spec.to_str().unwrap(),
            "--modes",
            csv.to_str().unwrap(),
            "--vary",
            "1-2",
            "--prior-pct",
            "50",
            "--out",
            spec.to_str().unwrap(),
        ]);
        assert_eq!(run.status.code(), Some(2));
        assert_eq!(std::fs::read_to_string(&spec).unwrap(), text);
        // A bad table: a data error with its line.
        std::fs::write(&csv, "frequency_hz\nabc\n").unwrap();
        let run = beco(&[
            "update",
            spec.to_str().unwrap(),
            "--modes",
            csv.to_str().unwrap(),
            "--vary",
            "1-2",
            "--prior-pct",
            "50",
        ]);
        assert_eq!(run.status.code(), Some(3));
        assert!(String::from_utf8_lossy(&run.stderr).contains("two.csv:2: frequency_hz `abc`"));
    }
}
