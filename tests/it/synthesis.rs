//! Component synthesis: the memorandum's Section II-A, II-B and III-B numbers, the two
//! ways of putting a component into a model shown equal, Table 3 from the initial
//! model, the inverse solution, and bad component data.

use crate::common;

use beco::modal::{self, compare};
use beco::model::{Form, JointId, LoadOptions, Model};
use beco::synthesis::derive::Step;
use beco::synthesis::tune::{self, Parameter};
use beco::synthesis::Component;
use faer::Mat;
use std::path::PathBuf;

fn component_path(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("components")
        .join(name)
}

fn component(name: &str) -> Component {
    Component::load(&component_path(name)).expect("shipped component loads")
}

fn step<'a>(c: &'a Component, key: &str) -> &'a Step {
    c.derivation
        .steps
        .iter()
        .find(|s| s.key == key)
        .unwrap_or_else(|| panic!("no step {key}"))
}

/// `key` within `tolerance_pct` of `expected`.
fn assert_step(c: &Component, key: &str, expected: f64, tolerance_pct: f64) {
    let value = step(c, key).value;
    let deviation = 100.0 * (value - expected) / expected.abs();
    assert!(
        deviation.abs() <= tolerance_pct,
        "{key}: {value} against {expected} ({deviation:+.3} %, tolerance {tolerance_pct} %)"
    );
}

#[test]
fn section_ii_a_ranger_spacecraft() {
    let c = component("ranger_survey.toml");
    assert_step(&c, "M_rr", 186_165.0, 1e-9);
    // The memorandum rounds each I_zz θ product; the exact sum is 7,389.4.
    assert_step(&c, "M_re", 7_391.0, 0.05);
    assert_step(&c, "m_re", 3_295.0, 0.05);
    assert_step(&c, "m_ee", 111.0, 0.05);
    assert_step(&c, "mu_1", 29.69, 0.15);
    assert_step(&c, "branch_inertia_1", 97_810.0, 0.15);
    assert_step(&c, "delta_m", 88_355.0, 0.15);
    assert_step(&c, "K", 1.52e8, 0.5);
    assert_step(&c, "K1", 6.69e8, 0.5);
    assert_step(&c, "K2", 1.97e8, 0.6);
    // The inverse solution gives about 72.7e6, not the printed 95.2e6 (DESIGN.md).
    assert_step(&c, "K_s", 72.7e6, 0.5);
    assert!(step(&c, "K_s").note.as_deref().unwrap().contains("95.20e6"));
}

#[test]
fn k_s_from_the_memorandum_rounded_values() {
    // The 2-DOF system of Section II-A-3 with the printed M45, M44 and K, solved by
    // Newton iteration, against the closed form of its frequency equation.
    let (m45, m44, k) = (97_810.0 / 386.0, 88_355.0 / 386.0, 1.52e8);
    let target_hz = 66.4;
    let build = |k_s: f64| {
        let stiffness = Mat::from_fn(2, 2, |i, j| match (i, j) {
            (0, 0) => k_s,
            (1, 1) => k_s + k,
            _ => -k_s,
        });
        let mass = Mat::from_fn(2, 2, |i, j| match (i, j) {
            (0, 0) => m45,
            (1, 1) => m44,
            _ => 0.0,
        });
        (
            stiffness,
            mass,
            Mat::from_fn(2, 2, |i, j| if i == j { 1.0 } else { -1.0 }),
        )
    };
    let solved = tune::solve(&Parameter {
        what: "K_s".into(),
        build: &build,
        mode: 0,
        target_hz,
        initial: 1e8,
        bounds: (1e6, 1e10),
    })
    .unwrap();
    // Closed form: det(K − ω²M) = 0 is linear in K_s:
    // K_s (k − ω²(m45 + m44)) = ω² m45 (k − ω² m44).
    let w2 = (2.0 * std::f64::consts::PI * target_hz).powi(2);
    let closed = w2 * m45 * (k - w2 * m44) / (k - w2 * (m45 + m44));
    assert!(
        (solved.value - closed).abs() <= 1e-9 * closed,
        "{} vs {closed}",
        solved.value
    );
    assert!((solved.value - 72.7e6).abs() < 0.1e6, "{}", solved.value);
}

#[test]
fn section_ii_b_atlas_engine() {
    let c = component("atlas_engine.toml");
    assert_step(&c, "f1", 11.96, 0.05);
    assert_step(&c, "f2", 53.73, 0.05);
    assert_step(&c, "M_ee_1", 423.3, 0.05);
    assert_step(&c, "M_ee_2", 316.1, 0.05);
    assert_step(&c, "e1", 0.3049, 0.05);
    assert_step(&c, "e2", -4.594, 0.05);
    assert_step(&c, "M_rr", 808.0, 0.01);
    assert_step(&c, "M_re_1", -432.0, 0.05);
    assert_step(&c, "M_re_2", 322.5, 0.05);
    // μ1 = −1.0206 and μ2 = 1.0202 from the memorandum's rounded M_re/M_ee.
    assert_step(&c, "mu_1", -1.0206, 0.05);
    assert_step(&c, "mu_2", 1.0202, 0.05);
    assert_step(&c, "branch_inertia_1", 4.089e6, 0.1);
    assert_step(&c, "branch_inertia_2", 3.051e6, 0.1);
    assert_step(&c, "branch_k_1", 0.5976e8, 0.1);
    assert_step(&c, "branch_k_2", 8.998e8, 0.2);
    assert_step(&c, "delta_m", 0.353e6, 0.2);
    assert_step(&c, "phi_B_1", 0.5725, 0.05);
    assert_step(&c, "phi_B_2", 0.4273, 0.1);
}

#[test]
fn k_beta_by_iteration_to_12_hz() {
    // GD/C: K_ββ "determined by iteration to give a frequency of 12 Hz for the first
    // engine mode"; the memorandum's 2.242e6 gives 11.96 Hz.
    let build = |k_beta: f64| {
        let mass = Mat::from_fn(2, 2, |i, j| match (i, j) {
            (0, 0) => 30.8,
            (1, 1) => 373.5,
            _ => 77.0,
        });
        let stiffness = Mat::from_fn(2, 2, |i, j| match (i, j) {
            (0, 0) => 1.6e6,
            (1, 1) => k_beta,
            _ => 0.0,
        });
        let dk = Mat::from_fn(2, 2, |i, j| if (i, j) == (1, 1) { 1.0 } else { 0.0 });
        (stiffness, mass, dk)
    };
    let parameter = |target_hz| Parameter {
        what: "K_ββ".into(),
        build: &build,
        mode: 0,
        target_hz,
        initial: 1e6,
        bounds: (1e5, 1e8),
    };
    let solved = tune::solve(&parameter(12.0)).unwrap();
    assert!((solved.frequency_hz - 12.0).abs() < 1e-9);
    assert!(
        solved.value > 2.242e6 && solved.value < 2.3e6,
        "{}",
        solved.value
    );
    let printed = tune::solve(&parameter(11.96)).unwrap();
    assert!(
        (printed.value - 2.242e6).abs() / 2.242e6 < 2e-3,
        "{}",
        printed.value
    );
    // No solution in range: the first mode cannot exceed ω_δ (the δ mode alone).
    let error = tune::solve(&parameter(40.0)).unwrap_err().to_string();
    assert!(error.contains("no K_ββ in"), "{error}");
}

#[test]
fn section_iii_b_centaur_engine() {
    let c = component("centaur_engine.toml");
    assert_step(&c, "K_beta", 3.68e5, 0.1);
    assert_step(&c, "mu", -0.7206, 0.01);
    assert_step(&c, "branch_inertia_1", 0.3119e6, 0.05);
    assert_step(&c, "delta_m", 0.2314e6, 0.05);
    assert_step(&c, "branch_k_1", 4.594e6, 0.05);
    assert_step(&c, "phi_C", 0.7067, 0.05);
}

/// A host chain of four joints with a component at joint 2, in both forms.
fn host_with(component: &Component, form: Form, count: usize) -> Model {
    let text = "name = \"host\"\n\
        joints = [{ id = 1, station = 0, inertia = 2e6 }, { id = 2, station = 1, inertia = 1e6 },\n\
                  { id = 3, station = 2, inertia = 3e6 }, { id = 4, station = 3, inertia = 1.5e6 }]\n\
        springs = [{ between = [1, 2], k = 3e9 }, { between = [2, 3], k = 2e9 }, { between = [3, 4], k = 4e9 }]\n";
    let mut model = Model::from_spec_str(text, "host.toml", LoadOptions::default()).unwrap();
    let ids: Vec<JointId> = (0..component.modal.len() as u32)
        .map(|i| JointId::new(100 + i))
        .collect();
    beco::synthesis::attach(&mut model, component, JointId::new(2), form, count, &ids).unwrap();
    model
}

#[test]
fn modal_and_branch_forms_agree_for_every_shipped_component() {
    for name in [
        "ranger_survey.toml",
        "atlas_engine.toml",
        "centaur_engine.toml",
    ] {
        let c = component(name);
        let modal = modal::solve(&host_with(&c, Form::Modal, 1)).unwrap();
        let branches = modal::solve(&host_with(&c, Form::Branches, 1)).unwrap();
        assert_eq!(modal.len(), branches.len(), "{name}");
        for r in 1..modal.len() {
            let (a, b) = (modal.frequency_hz[r], branches.frequency_hz[r]);
            assert!(
                (a - b).abs() <= 1e-9 * b,
                "{name} mode {r}: modal {a} branches {b}"
            );
        }
        // The host joints move the same in both forms (branch joints come after 1-4).
        for r in 1..modal.len() {
            let dot: f64 = (0..4)
                .map(|j| modal.component(r, j) * branches.component(r, j))
                .sum();
            for j in 0..4 {
                let d = modal.component(r, j) - dot.signum() * branches.component(r, j);
                assert!(
                    d.abs() <= 1e-7 * modal.shapes.col(r).norm_max(),
                    "{name} mode {r}"
                );
            }
        }
    }
}

#[test]
fn a_measured_non_diagonal_generalized_mass_is_re_orthogonalized() {
    // Two modes with a measured coupling in M_ee, as Eq. (1) shows surveys have.
    let text = "kind = \"modal\"\nname = \"coupled\"\ninertia_unit = \"lb*in^2\"\nm_rr = 2.0e5\n\
        m_ee_matrix = [[1.0e3, 0.04e3], [0.04e3, 2.0e3]]\n\
        [[modes]]\nfrequency_hz = 40.0\nm_re = 3.0e3\n\
        [[modes]]\nfrequency_hz = 90.0\nm_re = 2.0e3\n";
    let c = Component::from_str(text, "coupled.toml").unwrap();
    assert!(!c.modal.is_diagonal());
    let modal = modal::solve(&host_with(&c, Form::Modal, 1)).unwrap();
    let branches = modal::solve(&host_with(&c, Form::Branches, 1)).unwrap();
    for r in 1..modal.len() {
        let (a, b) = (modal.frequency_hz[r], branches.frequency_hz[r]);
        assert!((a - b).abs() <= 1e-9 * b, "mode {r}: {a} vs {b}");
    }
}

#[test]
fn branch_form_of_the_engines_is_the_final_model() {
    // Two Atlas engines combined into branches at joint 41 of the initial Ranger model
    // (without the engines) give the final model's joints 46, 47 and ΔW on joint 41.
    let path = common::spec_path("ranger_initial.toml");
    let text = std::fs::read_to_string(&path).unwrap();
    let (head, tail) = text.split_once("[[components]]").unwrap();
    let reference = &tail[tail.find("[reference]").unwrap()..];
    let origin = path.display().to_string();
    let options = LoadOptions::default();
    let mut bare = Model::from_spec_str(&format!("{head}{reference}"), &origin, options).unwrap();
    assert!(bare.attached().is_empty());
    let engine = component("atlas_engine.toml");
    beco::synthesis::attach(
        &mut bare,
        &engine,
        JointId::new(41),
        Form::Branches,
        2,
        &[JointId::new(46), JointId::new(47)],
    )
    .unwrap();
    let j41 = bare.joint_index(JointId::new(41)).unwrap();
    assert!(
        (bare.joints()[j41].inertia - 0.79192e7).abs() / 0.79192e7 < 1e-3,
        "{}",
        bare.joints()[j41].inertia
    );
    let j46 = bare.joint_index(JointId::new(46)).unwrap();
    assert!((bare.joints()[j46].inertia - 0.4089e7).abs() / 0.4089e7 < 1e-3);
}

#[test]
fn ranger_initial_reproduces_table_3() {
    let model = Model::load(
        common::spec_path("ranger_initial.toml"),
        LoadOptions::default(),
    )
    .unwrap();
    assert_eq!(model.attached().len(), 2, "two separate engines");
    let modes = modal::solve(&model).unwrap();
    let comparison = compare(&model, &modes, model.reference().as_ref().unwrap());
    assert_eq!(comparison.rows.len(), 10);
    for row in &comparison.rows {
        let d = row.frequency_deviation_pct.unwrap();
        assert!(d.abs() <= 0.6, "{} Hz: {d:+.3} %", row.reference_hz);
        if row.vanishing {
            // The symmetric engine modes: φ41 and φ43 vanish.
            assert!(
                row.shape_within,
                "{} Hz: {:?}",
                row.reference_hz, row.computed_shape
            );
        } else if !(79.0..81.0).contains(&row.reference_hz) {
            // φ43, φ41 within a few per cent, except the sensitive close pair near 80 Hz.
            for dev in &row.shape_deviation_pct {
                assert!(dev.abs() <= 3.0, "{} Hz: φ {dev:+.2} %", row.reference_hz);
            }
        }
    }
    let symmetric: Vec<f64> = comparison
        .rows
        .iter()
        .filter(|r| r.vanishing)
        .map(|r| r.computed_hz.unwrap())
        .collect();
    assert!(
        (symmetric[0] - 11.96).abs() < 0.01 && (symmetric[1] - 53.72).abs() < 0.02,
        "{symmetric:?}"
    );
}

fn assert_bad_component(text: &str, expected: &str) {
    let error = Component::from_str(text, "bad.toml")
        .unwrap_err()
        .to_string();
    assert!(error.starts_with("bad.toml:"), "{error}");
    assert!(error.contains(expected), "{error}");
}

#[test]
fn bad_component_data_is_refused() {
    let modal = |m_rr: &str, mode: &str| {
        format!("kind = \"modal\"\nname = \"x\"\nm_rr = {m_rr}\n[[modes]]\n{mode}\n")
    };
    assert_bad_component(
        &modal("1e5", "frequency_hz = 50.0\nm_re = 1e3\nm_ee = -10.0"),
        "mode 1 has generalized mass -10",
    );
    assert_bad_component(
        &modal("1e3", "frequency_hz = 50.0\nm_re = 1e3\nm_ee = 10.0"),
        "Σ M_re²/M_ee",
    );
    assert_bad_component(
        "kind = \"modal\"\nname = \"x\"\nm_rr = 1e5\nm_ee_matrix = [[1.0]]\n[[modes]]\nfrequency_hz = 1.0\nm_re = 1.0\n[[modes]]\nfrequency_hz = 2.0\nm_re = 1.0\n",
        "mismatched lengths",
    );
    let survey = std::fs::read_to_string(component_path("ranger_survey.toml")).unwrap();
    assert_bad_component(
        &survey.replace("attachment_station = 232.5", "attachment_station = 230.0"),
        "no station at the attachment station 230",
    );
    assert_bad_component(
        &survey.replace("shapes = [0.0812]", "shapes = [0.0812, 0.1]"),
        "mismatched lengths",
    );
    assert_bad_component(
        "kind = \"rocket\"\nname = \"x\"\n",
        "unknown variant `rocket`",
    );
}

#[test]
fn survey_quality_of_equation_1() {
    // Eq. (1): the generalized mass of the five surveyed modes, unit diagonal; its
    // largest off-diagonal term is −0.044 (modes 4 and 5).
    let rows = [
        [1.000, -0.003, -0.012, 0.000, 0.007],
        [-0.003, 1.000, 0.017, -0.042, 0.023],
        [-0.012, 0.017, 1.000, -0.040, 0.013],
        [0.000, -0.042, -0.040, 1.000, -0.044],
        [0.007, 0.023, 0.013, -0.044, 1.000],
    ];
    let m = Mat::from_fn(5, 5, |i, j| rows[i][j]);
    assert_eq!(beco::synthesis::derive::survey_quality(&m), (-0.044, 4, 5));
    // From raw shapes: two measured modes of a survey, Σ I θ_r θ_s normalized.
    let text = "kind = \"survey\"\nname = \"two modes\"\nattachment_station = 0.0\n\
        frequencies_hz = [20.0, 50.0]\n\
        [[stations]]\nlabel = \"base\"\nstation = 0.0\nizz = 0.0\nshapes = [0.0, 0.0]\n\
        [[stations]]\nlabel = \"a\"\nstation = 1.0\nizz = 100.0\nshapes = [1.0, 1.0]\n\
        [[stations]]\nlabel = \"b\"\nstation = 2.0\nizz = 100.0\nshapes = [2.0, -0.9]\n\
        [[stations]]\nlabel = \"c\"\nstation = 3.0\nizz = 1000.0\nshapes = [0.1, 0.0]\n";
    let c = Component::from_str(text, "two.toml").unwrap();
    // M12 = 100·1·1 + 100·2·(−0.9) = −80; M11 = 100 + 400 + 10 = 510; M22 = 100 + 81 = 181.
    let expected = -80.0 / (510.0f64 * 181.0).sqrt();
    assert!((step(&c, "largest_off_diagonal").value - expected).abs() < 1e-12);
}

#[test]
fn craig_bampton_converges_to_the_direct_solution() {
    for (spec, split, modes_checked) in [
        ("surveyor_final.toml", 13, 16),
        ("ranger_final.toml", 31, 8),
    ] {
        let model = Model::load(common::spec_path(spec), LoadOptions::default()).unwrap();
        let direct = modal::solve(&model).unwrap();
        let split = model.joint_index(JointId::new(split)).unwrap();
        let mut previous = f64::INFINITY;
        for keep in [10, 15, 20, 30, 40] {
            let (cms, _) = beco::synthesis::cms::solve(&model, split, keep).unwrap();
            assert_eq!(cms.rigid_count, 1);
            // Synthesis frequencies bound the direct ones from above (Rayleigh-Ritz).
            let worst = (1..=modes_checked)
                .map(|r| {
                    let (c, d) = (cms.frequency_hz[r], direct.frequency_hz[r]);
                    assert!(
                        c >= d * (1.0 - 1e-10),
                        "{spec} keep {keep} mode {r}: {c} < {d}"
                    );
                    (c - d) / d
                })
                .fold(0.0, f64::max);
            assert!(
                worst <= previous + 1e-11,
                "{spec}: error grew from {previous:e} to {worst:e} at keep {keep}"
            );
            previous = worst;
        }
        assert!(
            previous < 1e-6,
            "{spec}: error {previous:e} with 40 modes kept"
        );
    }
}

#[test]
fn craig_bampton_keeping_every_mode_is_exact() {
    let model = Model::load(
        common::spec_path("ranger_initial.toml"),
        LoadOptions::default(),
    )
    .unwrap();
    let direct = modal::solve(&model).unwrap();
    let (cms, reduction) =
        beco::synthesis::cms::solve(&model, model.joint_index(JointId::new(31)).unwrap(), 1000)
            .unwrap();
    assert_eq!(cms.len(), direct.len(), "kept {:?}", reduction.kept);
    for r in 1..direct.len() {
        let (c, d) = (cms.frequency_hz[r], direct.frequency_hz[r]);
        assert!((c - d).abs() <= 1e-8 * d, "mode {r}: {c} vs {d}");
    }
}

#[test]
fn tune_places_the_spacecraft_mode() {
    // Vary K44-45 of the final Ranger model so that its 4th elastic mode is at 66.4 Hz,
    // and check the result by solving the updated model directly.
    let model = Model::load(
        common::spec_path("ranger_final.toml"),
        LoadOptions::default(),
    )
    .unwrap();
    let s = model
        .springs()
        .iter()
        .position(|s| {
            (model.joints()[s.a].id, model.joints()[s.b].id) == (JointId::new(44), JointId::new(45))
        })
        .unwrap();
    let (solved, updated) = tune::tune_model(&model, tune::Vary::Spring(s), 4, 66.4).unwrap();
    let check = modal::solve(&updated).unwrap();
    assert!((check.frequency_hz[4] - 66.4).abs() < 1e-8);
    assert!((updated.springs()[s].k - solved.value).abs() == 0.0);
    assert!(
        solved.value < model.springs()[s].k,
        "a lower frequency needs a softer spring"
    );
}

/// Mode `r` of `b` signed to agree with mode `r` of `a` on the first four joints.
fn aligned_sign(a: &beco::Modes, b: &beco::Modes, r: usize) -> f64 {
    let dot: f64 = (0..4).map(|j| a.component(r, j) * b.component(r, j)).sum();
    dot.signum()
}

#[test]
fn spacecraft_participation_equals_the_modal_form() {
    // φ_k = φ44 + μ(φ45 − φ44) α_k from the branch form equals θ_att + q α_k from the
    // modal form, where q is the component's modal coordinate.
    let c = component("ranger_survey.toml");
    let modal_form = modal::solve(&host_with(&c, Form::Modal, 1)).unwrap();
    let branch_model = host_with(&c, Form::Branches, 1);
    let branch_form = modal::solve(&branch_model).unwrap();
    let (attach, branch) = (1, branch_model.joint_index(JointId::new(100)).unwrap());
    for r in 1..modal_form.len() {
        let sign = aligned_sign(&modal_form, &branch_form, r);
        let theta = modal_form.component(r, attach);
        let q = modal_form.shapes[(4, r)];
        let k = |j| sign * branch_form.component(r, j);
        let stations = c.participation(k(attach), &[k(branch)]).unwrap();
        for (point, (_, phi)) in c.stations.iter().zip(&stations) {
            let expected = theta + q * point.alpha[0];
            assert!(
                (phi - expected).abs() <= 1e-7 * theta.abs().max(q.abs()),
                "mode {r} {}",
                point.label
            );
        }
    }
}

#[test]
fn engine_effective_angle_equals_the_modal_form() {
    // φ_B = −x_T/a: from the branch form with the 0.5725/0.4273 coefficients, and from
    // the modal form as α − Σ (e_i + r) q_i / a.
    let c = component("atlas_engine.toml");
    let (a, r_cg) = (5.0, 2.5);
    let e = [step(&c, "e1").value, step(&c, "e2").value];
    let modal_form = modal::solve(&host_with(&c, Form::Modal, 1)).unwrap();
    let branch_model = host_with(&c, Form::Branches, 1);
    let branch_form = modal::solve(&branch_model).unwrap();
    let (b1, b2) = (
        branch_model.joint_index(JointId::new(100)).unwrap(),
        branch_model.joint_index(JointId::new(101)).unwrap(),
    );
    for r in 1..modal_form.len() {
        let sign = aligned_sign(&modal_form, &branch_form, r);
        let alpha = modal_form.component(r, 1);
        let q = [modal_form.shapes[(4, r)], modal_form.shapes[(5, r)]];
        let expected = alpha - (0..2).map(|i| (e[i] + r_cg) * q[i] / a).sum::<f64>();
        let k = |j| sign * branch_form.component(r, j);
        let phi_b = c.effective_angle(k(1), &[k(b1), k(b2)]).unwrap();
        assert!(
            (phi_b - expected).abs() <= 1e-7 * expected.abs().max(alpha.abs()),
            "mode {r}: {phi_b} vs {expected}"
        );
    }
}
