//! The modal solver against independent oracles: closed forms for 2- and 3-joint
//! chains, nalgebra's eigen-solver on random trees, the eigen-residual and mass
//! orthogonality, and identities that hold for any model (property tests).

use crate::common;

use beco::modal::{self, assemble_stiffness, Modes};
use beco::model::{LoadOptions, Model};
use nalgebra::{DMatrix, SymmetricEigen};
use proptest::prelude::*;
use std::f64::consts::PI;

fn model(text: &str) -> Model {
    Model::from_spec_str(text, "test.toml", LoadOptions::default()).expect("valid spec")
}

/// A chain spec with inertias in lb·in·s² (mass units, so no g) and stiffnesses.
fn chain(inertias: &[f64], stiffnesses: &[f64]) -> String {
    let mut text = String::from("name = \"chain\"\n[units]\ninertia = \"lb*in*s^2\"\n");
    for (i, inertia) in inertias.iter().enumerate() {
        text += &format!(
            "[[joints]]\nid = {}\nstation = {}\ninertia = {inertia:e}\n",
            i + 1,
            i
        );
    }
    for (i, k) in stiffnesses.iter().enumerate() {
        text += &format!("[[springs]]\nbetween = [{}, {}]\nk = {k:e}\n", i + 1, i + 2);
    }
    text
}

fn close(a: f64, b: f64, relative: f64) -> bool {
    (a - b).abs() <= relative * b.abs().max(f64::MIN_POSITIVE)
}

#[test]
fn two_joint_chain_closed_form() {
    let (j1, j2, k) = (3.0, 5.0, 7.0e4);
    let modes = modal::solve(&model(&chain(&[j1, j2], &[k]))).unwrap();
    assert_eq!(modes.rigid_count, 1);
    // ω² = k (1/J1 + 1/J2); shape φ2/φ1 = −J1/J2; unit generalized mass.
    let omega2 = k * (1.0 / j1 + 1.0 / j2);
    assert!(close(modes.omega2[1], omega2, 1e-12));
    assert!(close(
        modes.frequency_hz[1],
        omega2.sqrt() / (2.0 * PI),
        1e-12
    ));
    let (p1, p2) = (modes.component(1, 0), modes.component(1, 1));
    assert!(close(p2 / p1, -j1 / j2, 1e-12));
    assert!(close(j1 * p1 * p1 + j2 * p2 * p2, 1.0, 1e-12));
    // The rigid-body mode is the uniform rotation 1/sqrt(ΣJ).
    let rigid = 1.0 / (j1 + j2).sqrt();
    assert!(close(modes.component(0, 0), rigid, 1e-14));
    assert!(close(modes.component(0, 1), rigid, 1e-14));
    assert_eq!(modes.omega2[0], 0.0);
}

#[test]
fn three_joint_chain_closed_form() {
    let (j1, j2, j3, k1, k2) = (2.0, 7.0, 3.0, 4.0e5, 9.0e5);
    let modes = modal::solve(&model(&chain(&[j1, j2, j3], &[k1, k2]))).unwrap();
    // det(K − λM) = −λ J1 J2 J3 (λ² − bλ + c).
    let b = k1 / j1 + k1 / j2 + k2 / j2 + k2 / j3;
    let c = k1 * k2 * (j1 + j2 + j3) / (j1 * j2 * j3);
    let root = (b * b - 4.0 * c).sqrt();
    assert!(close(modes.omega2[1], (b - root) / 2.0, 1e-12));
    assert!(close(modes.omega2[2], (b + root) / 2.0, 1e-12));
    // Uniform 3-chain: ω² = k/J and 3k/J.
    let uniform = modal::solve(&model(&chain(&[1.0, 1.0, 1.0], &[1.0e4, 1.0e4]))).unwrap();
    assert!(close(uniform.omega2[1], 1.0e4, 1e-12));
    assert!(close(uniform.omega2[2], 3.0e4, 1e-12));
    // The first elastic mode of the uniform chain has its node at the middle joint.
    assert!(uniform.component(1, 1).abs() < 1e-12);
}

/// ‖Kφ − ω²Mφ‖ / (‖K‖‖φ‖) over all modes, and max |ΦᵀMΦ − I|.
fn residual_and_orthogonality(model: &Model, modes: &Modes) -> (f64, f64) {
    let k = assemble_stiffness(model);
    let n = model.len();
    let mass: Vec<f64> = model.joints().iter().map(|j| j.mass_inertia).collect();
    let k_norm = k.norm_l2();
    let mut residual: f64 = 0.0;
    for r in 0..modes.len() {
        let phi = modes.shapes.col(r);
        let kphi = &k * phi;
        let error: f64 = (0..n)
            .map(|i| (kphi[i] - modes.omega2[r] * mass[i] * phi[i]).powi(2))
            .sum::<f64>()
            .sqrt();
        residual = residual.max(error / (k_norm * phi.norm_l2()));
    }
    let mut orthogonality: f64 = 0.0;
    for r in 0..modes.len() {
        for s in 0..modes.len() {
            let product: f64 = (0..n)
                .map(|i| modes.shapes[(i, r)] * mass[i] * modes.shapes[(i, s)])
                .sum();
            let expected = if r == s { 1.0 } else { 0.0 };
            orthogonality = orthogonality.max((product - expected).abs());
        }
    }
    (residual, orthogonality)
}

#[test]
fn random_trees_residual_and_orthogonality() {
    for (n, seed, massless) in [(30, 1, 0.0), (100, 2, 0.1), (300, 3, 0.2), (60, 4, 0.5)] {
        let model = model(&common::random_tree_spec(n, seed, massless));
        let modes = modal::solve(&model).unwrap();
        let massive = model
            .joints()
            .iter()
            .filter(|j| j.mass_inertia > 0.0)
            .count();
        assert_eq!(modes.len(), massive, "one mode per joint with inertia");
        assert_eq!(modes.rigid_count, 1);
        let (residual, orthogonality) = residual_and_orthogonality(&model, &modes);
        assert!(residual < 1e-10, "n={n} seed={seed}: residual {residual:e}");
        assert!(
            orthogonality < 1e-10,
            "n={n} seed={seed}: orthogonality {orthogonality:e}"
        );
        assert!(
            modes.frequency_hz.windows(2).all(|w| w[0] <= w[1]),
            "sorted"
        );
    }
}

/// A model condensed and mass-scaled by nalgebra's own algebra: `A = D⁻¹ K_c D⁻¹`
/// on the joints with inertia (`D = √M`), and `K_00⁻¹ K_0m` for the massless ones.
struct Standard {
    a: DMatrix<f64>,
    massive: Vec<usize>,
    massless: Vec<usize>,
    sqrt_mass: Vec<f64>,
    recovery: DMatrix<f64>,
}

fn nalgebra_standard(model: &Model) -> Standard {
    let n = model.len();
    let mut k = DMatrix::<f64>::zeros(n, n);
    for s in model.springs() {
        k[(s.a, s.a)] += s.k;
        k[(s.b, s.b)] += s.k;
        k[(s.a, s.b)] -= s.k;
        k[(s.b, s.a)] -= s.k;
    }
    let m: Vec<usize> = (0..n)
        .filter(|&i| model.joints()[i].mass_inertia > 0.0)
        .collect();
    let z: Vec<usize> = (0..n)
        .filter(|&i| model.joints()[i].mass_inertia == 0.0)
        .collect();
    let pick = |rows: &[usize], cols: &[usize]| {
        DMatrix::from_fn(rows.len(), cols.len(), |i, j| k[(rows[i], cols[j])])
    };
    let mut kc = pick(&m, &m);
    let mut recovery = DMatrix::zeros(z.len(), m.len());
    if !z.is_empty() {
        let k0m = pick(&z, &m);
        recovery = pick(&z, &z).cholesky().expect("SPD").solve(&k0m);
        kc -= k0m.transpose() * &recovery;
    }
    let d: Vec<f64> = m
        .iter()
        .map(|&i| model.joints()[i].mass_inertia.sqrt())
        .collect();
    let a = DMatrix::from_fn(m.len(), m.len(), |i, j| kc[(i, j)] / (d[i] * d[j]));
    Standard {
        a,
        massive: m,
        massless: z,
        sqrt_mass: d,
        recovery,
    }
}

/// nalgebra, on the same tree, condensing massless joints by its own algebra.
fn nalgebra_modes(model: &Model) -> (Vec<f64>, DMatrix<f64>) {
    let n = model.len();
    let standard = nalgebra_standard(model);
    let (m, z, d) = (&standard.massive, &standard.massless, &standard.sqrt_mass);
    let eigen = SymmetricEigen::new(standard.a.clone());
    let mut order: Vec<usize> = (0..m.len()).collect();
    order.sort_by(|&a, &b| eigen.eigenvalues[a].total_cmp(&eigen.eigenvalues[b]));
    let values = order.iter().map(|&r| eigen.eigenvalues[r]).collect();
    let phi_m = DMatrix::from_fn(m.len(), m.len(), |i, r| {
        eigen.eigenvectors[(i, order[r])] / d[i]
    });
    let phi_z = -(&standard.recovery * &phi_m);
    let mut full = DMatrix::zeros(n, m.len());
    for (row, &i) in m.iter().enumerate() {
        full.set_row(i, &phi_m.row(row));
    }
    for (row, &i) in z.iter().enumerate() {
        full.set_row(i, &phi_z.row(row));
    }
    (values, full)
}

/// `max_j ‖A u_j − ω_j² u_j‖ / ‖A‖₂` and `max |UᵀU − I|` of the modes, `u = √m φ` on
/// the joints with inertia, `A` from nalgebra's condensation (what `benches/peers.py
/// residual` checks in scipy).
fn standard_residual_and_orthogonality(model: &Model, modes: &Modes) -> (f64, f64) {
    let standard = nalgebra_standard(model);
    let u = DMatrix::from_fn(standard.massive.len(), modes.len(), |r, c| {
        modes.shapes[(standard.massive[r], c)] * standard.sqrt_mass[r]
    });
    let au = &standard.a * &u;
    let norm = standard.a.clone().symmetric_eigenvalues().amax();
    let residual = (0..modes.len())
        .map(|c| (au.column(c) - u.column(c) * modes.omega2[c]).norm() / norm)
        .fold(0.0, f64::max);
    let gram = u.transpose() * &u - DMatrix::<f64>::identity(modes.len(), modes.len());
    (residual, gram.amax())
}

/// A random tree of `n` joints with, on its joint 1, four identical chains of `length`
/// joints (eigenvalues repeated exactly, three times) and a fifth whose springs are
/// `1 + 1e-9` times theirs (near-repeated ones).
fn symmetric_branches_spec(n: usize, seed: u64, massless: f64, length: usize) -> String {
    let mut text = common::random_tree_spec(n, seed, massless);
    let mut id = n;
    for branch in 0..5 {
        let factor = if branch == 4 { 1.0 + 1e-9 } else { 1.0 };
        for j in 0..length {
            id += 1;
            let parent = if j == 0 { 1 } else { id - 1 };
            let inertia = 1e5 * (1.0 + (j % 3) as f64);
            let k = 3e8 * (1.0 + (j % 4) as f64) * factor;
            text += &format!(
                "[[joints]]\nid = {id}\nstation = {}\ninertia = {inertia:e}\n\n\
                 [[springs]]\nbetween = [{parent}, {id}]\nk = {k:e}\n\n",
                id * 10
            );
        }
    }
    text
}

#[test]
fn trees_with_repeated_eigenvalues_keep_lapack_residuals_and_orthogonality() {
    for (n, seed, massless, length) in [(120, 21, 0.0, 2), (250, 22, 0.1, 10), (900, 23, 0.1, 20)] {
        let model = model(&symmetric_branches_spec(n, seed, massless, length));
        let modes = modal::solve(&model).unwrap();
        let (residual, orthogonality) = standard_residual_and_orthogonality(&model, &modes);
        assert!(residual <= 1e-13, "n={n}: residual {residual:e}");
        assert!(
            orthogonality <= 1e-13,
            "n={n}: orthogonality {orthogonality:e}"
        );
        // The massless joints' rows hold too (K φ = ω² M φ on every joint).
        let (full_residual, _) = residual_and_orthogonality(&model, &modes);
        assert!(
            full_residual <= 1e-13,
            "n={n}: full residual {full_residual:e}"
        );
        let (values, _) = nalgebra_modes(&model);
        let largest = values.last().copied().unwrap();
        let repeated = (1..modes.len())
            .filter(|&r| (modes.omega2[r] - modes.omega2[r - 1]).abs() <= 1e-12 * largest)
            .count();
        assert!(repeated >= 2 * length, "n={n}: {repeated} repeats");
        for (r, (a, b)) in modes.omega2.iter().zip(&values).enumerate() {
            assert!(
                (a - b).abs() <= 1e-12 * largest,
                "n={n} mode {r}: {a:e} vs {b:e}"
            );
        }
    }
}

/// Two random trees of `n` joints each, not joined: a forest of two parts.
fn forest_spec(n: usize) -> String {
    let shift = |line: &str| -> String {
        let number = |text: &str| text.trim().parse::<usize>().unwrap() + n;
        if let Some(id) = line.strip_prefix("id = ") {
            format!("id = {}", number(id))
        } else if let Some(pair) = line.strip_prefix("between = [") {
            let (a, b) = pair.trim_end_matches(']').split_once(',').unwrap();
            format!("between = [{}, {}]", number(a), number(b))
        } else {
            line.to_string()
        }
    };
    let second: String = common::random_tree_spec(n, 32, 0.1)
        .lines()
        .skip(1)
        .map(|line| shift(line) + "\n")
        .collect();
    common::random_tree_spec(n, 31, 0.1) + &second
}

#[test]
fn a_forest_of_two_trees_keeps_lapack_residuals_and_nalgebras_eigenvalues() {
    let model = Model::from_spec_str(
        &forest_spec(150),
        "forest.toml",
        LoadOptions {
            allow_disconnected: true,
        },
    )
    .unwrap();
    let modes = modal::solve(&model).unwrap();
    assert_eq!(modes.rigid_count, 2);
    let (residual, orthogonality) = standard_residual_and_orthogonality(&model, &modes);
    assert!(residual <= 1e-13, "residual {residual:e}");
    assert!(orthogonality <= 1e-13, "orthogonality {orthogonality:e}");
    let (full_residual, _) = residual_and_orthogonality(&model, &modes);
    assert!(full_residual <= 1e-13, "full residual {full_residual:e}");
    let (values, _) = nalgebra_modes(&model);
    let largest = values.last().copied().unwrap();
    for (r, (a, b)) in modes.omega2.iter().zip(&values).enumerate() {
        assert!((a - b).abs() <= 1e-12 * largest, "mode {r}: {a:e} vs {b:e}");
    }
}

#[test]
fn random_trees_agree_with_nalgebra() {
    for (n, seed, massless) in [(40, 11, 0.0), (120, 12, 0.15)] {
        let model = model(&common::random_tree_spec(n, seed, massless));
        let modes = modal::solve(&model).unwrap();
        let (values, shapes) = nalgebra_modes(&model);
        let largest = values.last().copied().unwrap();
        for r in 0..modes.len() {
            assert!(
                (modes.omega2[r] - values[r]).abs() <= 1e-10 * largest,
                "n={n} mode {r}: faer {} nalgebra {}",
                modes.omega2[r],
                values[r]
            );
            if r == 0 {
                continue;
            }
            // Same shape up to sign (frequencies are distinct in these random trees).
            let dot: f64 = (0..n).map(|i| modes.shapes[(i, r)] * shapes[(i, r)]).sum();
            let sign = dot.signum();
            let scale = (0..n).map(|i| shapes[(i, r)].abs()).fold(0.0, f64::max);
            for i in 0..n {
                let difference = (modes.shapes[(i, r)] - sign * shapes[(i, r)]).abs();
                assert!(
                    difference <= 1e-7 * scale,
                    "n={n} mode {r} joint {i}: {difference:e}"
                );
            }
        }
    }
}

#[test]
fn sign_rule_largest_component_positive() {
    let model = model(&common::random_tree_spec(50, 21, 0.1));
    let modes = modal::solve(&model).unwrap();
    for r in 0..modes.len() {
        let col = modes.shapes.col(r);
        let largest = col
            .iter()
            .copied()
            .fold(0.0, |a: f64, b| if b.abs() > a.abs() { b } else { a });
        assert!(largest > 0.0, "mode {r}");
    }
}

#[test]
fn disconnected_model_has_one_rigid_mode_per_part() {
    let text = "name = \"two parts\"\n\
        joints = [{ id = 1, station = 0, inertia = 1e5 }, { id = 2, station = 1, inertia = 2e5 },\n\
                  { id = 3, station = 2, inertia = 3e5 }, { id = 4, station = 3, inertia = 4e5 }]\n\
        springs = [{ between = [1, 2], k = 1e8 }, { between = [3, 4], k = 2e8 }]\n";
    let model = Model::from_spec_str(
        text,
        "two.toml",
        LoadOptions {
            allow_disconnected: true,
        },
    )
    .unwrap();
    let modes = modal::solve(&model).unwrap();
    assert_eq!(modes.rigid_count, 2);
    assert_eq!((modes.omega2[0], modes.omega2[1]), (0.0, 0.0));
    // Each rigid mode is the uniform rotation of one part and zero on the other.
    let g: f64 = 386.0;
    let part = |r: usize| (0..4).map(|i| modes.component(r, i)).collect::<Vec<_>>();
    let first = part(0);
    let expected = 1.0 / ((1e5 + 2e5) / g).sqrt();
    assert!(close(first[0], expected, 1e-12) && close(first[1], expected, 1e-12));
    assert_eq!((first[2], first[3]), (0.0, 0.0));
    let (residual, orthogonality) = residual_and_orthogonality(&model, &modes);
    assert!(residual < 1e-12 && orthogonality < 1e-12);
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 48, rng_seed: proptest::test_runner::RngSeed::Fixed(0xbec0), ..ProptestConfig::default() })]

    /// Completeness: ΦΦᵀ = M⁻¹ when every joint has inertia.
    #[test]
    fn modes_are_complete(
        inertias in prop::collection::vec(1.0f64..100.0, 2..7),
        stiffness_scale in 1.0e3f64..1.0e6,
    ) {
        let n = inertias.len();
        let stiffnesses: Vec<f64> = (1..n).map(|i| stiffness_scale * (1.0 + i as f64)).collect();
        let modes = modal::solve(&model(&chain(&inertias, &stiffnesses))).unwrap();
        for i in 0..n {
            for j in 0..n {
                let sum: f64 = (0..modes.len()).map(|r| modes.shapes[(i, r)] * modes.shapes[(j, r)]).sum();
                let expected = if i == j { 1.0 / inertias[i] } else { 0.0 };
                prop_assert!((sum - expected).abs() < 1e-9 / inertias[i].min(inertias[j]));
            }
        }
    }

    /// Scaling every stiffness by s scales ω² by s and leaves the shapes.
    #[test]
    fn stiffness_scaling(
        inertias in prop::collection::vec(1.0f64..100.0, 2..6),
        s in 0.1f64..10.0,
    ) {
        let n = inertias.len();
        let base: Vec<f64> = (1..n).map(|i| 1.0e4 * i as f64).collect();
        let scaled: Vec<f64> = base.iter().map(|k| k * s).collect();
        let a = modal::solve(&model(&chain(&inertias, &base))).unwrap();
        let b = modal::solve(&model(&chain(&inertias, &scaled))).unwrap();
        for r in 1..a.len() {
            prop_assert!(close(b.omega2[r], s * a.omega2[r], 1e-9));
        }
    }
}
