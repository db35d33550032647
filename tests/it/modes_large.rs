//! The lowest modes of large models by sparse shift-invert Lanczos, against the dense
//! solve and closed forms; the modal plan against the general dense path; the dense
//! size guard.

use crate::common;

use beco::modal::{self, Assembly, Method, ModalError, ModalPlan};
use beco::model::{LoadOptions, Model};
use std::fmt::Write as _;

fn model(text: &str) -> Model {
    Model::from_spec_str(text, "test.toml", LoadOptions::default()).unwrap()
}

/// A free-free chain of `n` equal joints (inertia `inertia` lb·in², springs `k`).
fn uniform_chain(n: usize, inertia: f64, k: f64) -> String {
    let mut text = format!("name = \"chain {n}\"\n\n");
    for id in 1..=n {
        let _ = writeln!(
            text,
            "[[joints]]\nid = {id}\nstation = {id}.0\ninertia = {inertia:e}\n"
        );
    }
    for id in 1..n {
        let _ = writeln!(
            text,
            "[[springs]]\nbetween = [{id}, {}]\nk = {k:e}\n",
            id + 1
        );
    }
    text
}

/// Largest `|M-weighted cosine| − 1` between matching shapes of two solutions.
fn shape_mismatch(a: &modal::Modes, b: &modal::Modes, mass: &[f64], count: usize) -> f64 {
    (0..count)
        .map(|r| {
            let dot: f64 = (0..mass.len())
                .map(|i| a.shapes[(i, r)] * mass[i] * b.shapes[(i, r)])
                .sum();
            (dot.abs() - 1.0).abs()
        })
        .fold(0.0, f64::max)
}

#[test]
fn lanczos_matches_the_dense_solve_on_a_2000_joint_tree() {
    let model = model(&common::random_tree_spec(2000, 7, 0.1));
    let dense = modal::solve_with(&model, Some(13), Method::Dense).unwrap();
    let sparse = modal::solve_with(&model, Some(13), Method::Lanczos).unwrap();
    assert_eq!(sparse.len(), 14);
    assert_eq!(sparse.rigid_count, 1);
    for r in 0..14 {
        let (d, s) = (dense.omega2[r], sparse.omega2[r]);
        assert!(
            (d - s).abs() <= 1e-10 * d.abs(),
            "mode {r}: dense ω² {d:e}, Lanczos {s:e}, relative {:e}",
            (d - s).abs() / d.abs().max(f64::MIN_POSITIVE)
        );
    }
    let mass: Vec<f64> = model.joints().iter().map(|j| j.mass_inertia).collect();
    let mismatch = shape_mismatch(&dense, &sparse, &mass, 14);
    assert!(mismatch < 1e-8, "shapes differ by {mismatch:e}");
    // Unit generalized mass and the sign rule, as the dense solve.
    assert!(sparse
        .generalized_mass
        .iter()
        .all(|m| (m - 1.0).abs() < 1e-12));
    // The auto method picks Lanczos at this size and gives the same.
    let auto = modal::solve_with(&model, Some(13), Method::Auto).unwrap();
    assert_eq!(auto.omega2, sparse.omega2);
}

#[test]
fn lanczos_on_a_long_chain_matches_the_closed_form() {
    // Free-free chain: ω_r² = (2k/m)(1 − cos(rπ/n)).
    let (n, inertia, k) = (20_000usize, 386.0e3, 1.0e9);
    let model = model(&uniform_chain(n, inertia, k));
    let modes = modal::solve_lowest(&model, 13).unwrap();
    let m = inertia / 386.0;
    for r in 1..=13 {
        let exact = 2.0 * k / m * (1.0 - (r as f64 * std::f64::consts::PI / n as f64).cos());
        let got = modes.omega2[r];
        assert!(
            (got - exact).abs() <= 1e-8 * exact,
            "mode {r}: {got:e} against {exact:e}"
        );
    }
    // The rigid-body mode is the uniform rotation, at exactly 0 Hz.
    assert_eq!(modes.omega2[0], 0.0);
    let first = modes.shapes[(0, 0)];
    assert!((0..n).all(|i| (modes.shapes[(i, 0)] - first).abs() < 1e-15));
}

#[test]
fn lanczos_finds_one_rigid_mode_per_part() {
    // Without the spring 750–751: two chains of 750.
    let mut text = uniform_chain(1500, 1e5, 1e8);
    let cut = text.find("between = [750, 751]").unwrap();
    let start = text[..cut].rfind("[[springs]]").unwrap();
    let end = cut + text[cut..].find("\n\n").unwrap() + 2;
    text.replace_range(start..end, "");
    let model = Model::from_spec_str(
        &text,
        "two.toml",
        LoadOptions {
            allow_disconnected: true,
        },
    )
    .unwrap();
    let sparse = modal::solve_lowest(&model, 5).unwrap();
    let dense = modal::solve(&model).unwrap();
    assert_eq!((sparse.rigid_count, dense.rigid_count), (2, 2));
    for r in 2..7 {
        let (d, s) = (dense.omega2[r], sparse.omega2[r]);
        assert!((d - s).abs() <= 1e-9 * d, "mode {r}: {d:e} vs {s:e}");
    }
}

#[test]
fn the_plan_agrees_with_the_general_dense_path_and_reuses_itself() {
    let model = model(&common::random_tree_spec(120, 11, 0.2));
    let mut plan = ModalPlan::new(&model).unwrap();
    let mut k: Vec<f64> = model.springs().iter().map(|s| s.k).collect();
    let mass: Vec<f64> = model.joints().iter().map(|j| j.mass_inertia).collect();
    for (round, factor) in [1.0, 1.3, 0.7].into_iter().enumerate() {
        k.iter_mut().enumerate().for_each(|(i, x)| {
            if i % 3 == round {
                *x *= factor
            }
        });
        let planned = plan.solve(&k, &mass).unwrap().clone();
        // Oracle: the assembly path (dense mass, its own reduction), same values.
        let mut updated = model.clone();
        for (spring, &v) in k.iter().enumerate() {
            updated.set_stiffness(spring, v).unwrap();
        }
        let eigen = modal::solve_assembly(&Assembly::of(&updated), "oracle").unwrap();
        let largest = eigen.omega2.last().copied().unwrap();
        for (a, b) in planned.omega2.iter().zip(&eigen.omega2) {
            assert!((a - b).abs() <= 1e-12 * largest, "{a:e} vs {b:e}");
        }
        let close: Vec<usize> = (1..planned.len())
            .filter(|&r| {
                let gap = |s: usize| (planned.omega2[r] - planned.omega2[s]).abs();
                (r + 1 >= planned.len() || gap(r + 1) > 1e-6 * largest)
                    && gap(r - 1) > 1e-6 * largest
            })
            .collect();
        for r in close {
            let dot: f64 = (0..mass.len())
                .map(|i| planned.shapes[(i, r)] * mass[i] * eigen.shapes[(i, r)])
                .sum();
            assert!((dot - 1.0).abs() < 1e-9, "mode {r}: {dot}");
        }
    }
    // Mismatched input is refused, not solved.
    assert!(matches!(
        plan.solve(&k[1..], &mass),
        Err(ModalError::PlanMismatch { .. })
    ));
    let mut zero_mass = mass.clone();
    let first_massive = zero_mass.iter().position(|&m| m > 0.0).unwrap();
    zero_mass[first_massive] = 0.0;
    assert!(plan.solve(&k, &zero_mass).is_err());
}

#[test]
fn a_dense_solve_that_cannot_fit_is_refused_up_front() {
    // #13 D6: a 10⁵-joint chain asked for 80 GB. Here 9000 joints (beyond the limit).
    let model = model(&uniform_chain(9000, 1e5, 1e8));
    let error = modal::solve(&model).unwrap_err();
    let text = error.to_string();
    assert!(
        matches!(error, ModalError::TooLarge { dofs: 9000, .. }),
        "{text}"
    );
    assert!(text.contains("--count"), "{text}");
    // The lowest modes of the same model are computed.
    let modes = modal::solve_with(&model, Some(3), Method::Auto).unwrap();
    assert_eq!(modes.len(), 4);
}

#[test]
fn divide_and_conquer_sizes_keep_lapack_residuals() {
    // Equal masses, where faer's divide-and-conquer alone leaves 1e-8: the refined
    // solution (the dense path of a plan) must reach ‖Au − λu‖ ≤ 1e-13 ‖A‖₂
    // (A = M^-1/2 K M^-1/2, ‖A‖₂ by nalgebra) and stay M-orthonormal, as the tree solve
    // of the same model does.
    let text: String = common::random_tree_spec(600, 5, 0.0)
        .lines()
        .map(|l| {
            if l.starts_with("inertia = ") {
                "inertia = 1e5\n".to_string()
            } else {
                format!("{l}\n")
            }
        })
        .collect();
    let model = model(&text);
    let n = model.len();
    let k = modal::assemble_stiffness(&model);
    let mass: Vec<f64> = model.joints().iter().map(|j| j.mass_inertia).collect();
    let a = nalgebra::DMatrix::from_fn(n, n, |i, j| k[(i, j)] / (mass[i] * mass[j]).sqrt());
    let a_norm = a.clone().symmetric_eigenvalues().amax();
    let tree = modal::solve(&model).unwrap();
    let dense = ModalPlan::with_tree_from(&model, usize::MAX)
        .unwrap()
        .solve_model(&model)
        .unwrap()
        .clone();
    for (path, modes) in [("tree", &tree), ("dense", &dense)] {
        let u = nalgebra::DMatrix::from_fn(n, n, |i, r| modes.shapes[(i, r)] * mass[i].sqrt());
        let au = &a * &u;
        let residual = (0..n)
            .map(|r| (au.column(r) - u.column(r) * modes.omega2[r]).norm() / a_norm)
            .fold(0.0, f64::max);
        assert!(residual <= 1e-13, "{path}: residual {residual:e}");
        let gram = u.transpose() * &u - nalgebra::DMatrix::<f64>::identity(n, n);
        assert!(
            gram.amax() < 1e-10,
            "{path}: orthogonality {:e}",
            gram.amax()
        );
    }
}
