//! The memorandum's modal tables reproduced from its appendix data (Table 4 from
//! Appendix A, Table 7 from Appendix C), static condensation of massless joints, and
//! SI specs equal to their inch-pound originals.

use crate::common;

use beco::modal::{self, compare, Modes};
use beco::model::{JointId, LoadOptions, Model};

fn load(name: &str) -> Model {
    Model::load(common::spec_path(name), LoadOptions::default()).expect("shipped spec loads")
}

#[test]
fn ranger_final_reproduces_table_4_modes_1_to_6() {
    let model = load("ranger_final.toml");
    assert_eq!((model.len(), model.springs().len()), (47, 46));
    let modes = modal::solve(&model).unwrap();
    let table = model.reference().expect("Table 4 in the spec");
    let comparison = compare(&model, &modes, table);
    for row in &comparison.rows[..6] {
        let deviation = row.frequency_deviation_pct.unwrap();
        assert!(
            deviation.abs() <= 0.25,
            "mode {}: {deviation:+.3} % in frequency",
            row.elastic_index
        );
        for (k, d) in row.shape_deviation_pct.iter().enumerate() {
            assert!(
                d.abs() <= 2.0,
                "mode {} φ{}: {d:+.2} %",
                row.elastic_index,
                table.joints[k]
            );
        }
    }
    // DESIGN.md: the second mode (first elastic is 12.57 Hz) has |φ43| ≈ 0.01414.
    let j43 = model.joint_index(JointId::new(43)).unwrap();
    let phi43 = modes.component(modes.rigid_count + 1, j43).abs();
    assert!((phi43 - 0.01414).abs() < 0.0001, "|φ43| = {phi43}");
}

#[test]
fn ranger_final_frequencies_as_computed_independently() {
    // DESIGN.md: 12.57, 34.56, 55.27, 67.54, 79.75, 80.40 Hz, then about 110.5 and 147.1
    // where Table 4 prints 104.37 and 144.82 (the appendix and the table disagree).
    let modes = modal::solve(&load("ranger_final.toml")).unwrap();
    let expected = [12.57, 34.56, 55.27, 67.54, 79.75, 80.40, 110.5, 147.1];
    for (e, &f) in expected.iter().enumerate() {
        let computed = modes.frequency_hz[modes.rigid_count + e];
        assert!(
            (computed - f).abs() < 0.06,
            "elastic mode {}: {computed} Hz, expected {f}",
            e + 1
        );
    }
    let comparison = {
        let model = load("ranger_final.toml");
        compare(&model, &modes, model.reference().as_ref().unwrap())
    };
    assert!(comparison.rows[6..]
        .iter()
        .all(|r| r.known_discrepancy && !r.within()));
}

#[test]
fn surveyor_final_reproduces_table_7_up_to_80_hz() {
    let model = load("surveyor_final.toml");
    assert_eq!((model.len(), model.springs().len()), (66, 65));
    let modes = modal::solve(&model).unwrap();
    let comparison = compare(&model, &modes, model.reference().as_ref().unwrap());
    let mut checked = 0;
    for row in comparison.rows.iter().filter(|r| r.reference_hz <= 80.0) {
        let computed = row.computed_hz.unwrap();
        if row.reference_hz == 57.98 {
            // The ninth spacecraft branch (joint 25) alone: its data give 59.94 Hz.
            assert!(
                (computed - 59.94).abs() < 0.01,
                "57.98 row computed {computed}"
            );
            assert!(row.known_discrepancy);
            continue;
        }
        let deviation = row.frequency_deviation_pct.unwrap();
        assert!(
            deviation.abs() <= 0.5,
            "{} Hz row: {deviation:+.3} %",
            row.reference_hz
        );
        checked += 1;
    }
    assert_eq!(
        checked, 16,
        "Table 7 rows up to 80 Hz, less the 57.98 Hz one"
    );
    // The misprinted row: printed 13.58, the sixth mode, 23.58 Hz.
    let sixth = &comparison.rows[5];
    assert_eq!(sixth.printed_hz, Some(13.58));
    assert!((sixth.computed_hz.unwrap() - 23.58).abs() < 0.02);
}

#[test]
fn the_57_98_hz_mode_is_the_ninth_spacecraft_branch_alone() {
    let model = load("surveyor_final.toml");
    let modes = modal::solve(&model).unwrap();
    // Branch 16-25 on a fixed base: ω² = k/J, with J = I25/g.
    let j25 = model.joint_index(JointId::new(25)).unwrap();
    let branch = model
        .springs()
        .iter()
        .find(|s| s.a.max(s.b) == j25)
        .unwrap();
    let alone_hz =
        (branch.k / model.joints()[j25].mass_inertia).sqrt() / (2.0 * std::f64::consts::PI);
    assert!((alone_hz - 59.94).abs() < 0.01, "{alone_hz}");
    let r = (0..modes.len())
        .min_by(|&a, &b| {
            (modes.frequency_hz[a] - alone_hz)
                .abs()
                .total_cmp(&(modes.frequency_hz[b] - alone_hz).abs())
        })
        .unwrap();
    // That mode is joint 25 moving almost alone.
    let largest_other = (0..model.len())
        .filter(|&j| j != j25)
        .map(|j| modes.component(r, j).abs())
        .fold(0.0, f64::max);
    assert!(modes.component(r, j25).abs() > 1e3 * largest_other);
}

fn assert_same_modes(a: &Modes, b: &Modes, count: usize, relative: f64) {
    for r in 0..count {
        let (fa, fb) = (a.frequency_hz[r], b.frequency_hz[r]);
        assert!(
            (fa - fb).abs() <= relative * fb.max(1.0),
            "mode {r}: {fa} vs {fb}"
        );
        let dot: f64 = (0..a.joint_ids.len())
            .map(|j| a.shapes[(j, r)] * b.shapes[(j, r)])
            .sum();
        let scale = (0..a.joint_ids.len())
            .map(|j| b.shapes[(j, r)].abs())
            .fold(0.0, f64::max);
        for j in 0..a.joint_ids.len() {
            let d = (a.shapes[(j, r)] - dot.signum() * b.shapes[(j, r)]).abs();
            assert!(
                d <= relative * scale.max(1e-300) * 10.0,
                "mode {r} joint {j}: {d:e}"
            );
        }
    }
}

#[test]
fn massless_joint_43_is_condensed_exactly() {
    let model = load("ranger_final.toml");
    let massless = model.with_inertia(JointId::new(43), 0.0).unwrap();
    // 0.1 lb·in²: small enough that its own effect is below 1e-6, large enough that the
    // mass-scaled problem keeps the low modes to better than 1e-7.
    let tiny = model.with_inertia(JointId::new(43), 0.1).unwrap();
    let condensed = modal::solve(&massless).unwrap();
    let with_tiny = modal::solve(&tiny).unwrap();
    let memorandum = modal::solve(&model).unwrap();
    // One mode fewer: joint 43 carries no degree of freedom.
    assert_eq!(condensed.len(), model.len() - 1);
    assert_eq!(with_tiny.len(), model.len());
    // Condensation equals a tiny-mass model within 1e-6 in the band that matters (below
    // 1 kHz; above it the tiny inertia's own dynamics begin to show).
    let below_1khz = condensed
        .frequency_hz
        .iter()
        .filter(|&&f| f < 1000.0)
        .count();
    assert!(below_1khz > 30);
    assert_same_modes(&condensed, &with_tiny, below_1khz, 1e-6);
    // And the memorandum's "arbitrarily small" 100 lb·in² changes the modes of interest little.
    assert_same_modes(&condensed, &memorandum, 12, 2e-4);
    // The massless joint's rotation is the static interpolation between its neighbours.
    let (j5, j43, j44) = (
        model.joint_index(JointId::new(5)).unwrap(),
        model.joint_index(JointId::new(43)).unwrap(),
        model.joint_index(JointId::new(44)).unwrap(),
    );
    let (k1, k2) = (0.6690e9, 0.1970e9);
    for r in 0..condensed.len() {
        let expected =
            (k1 * condensed.component(r, j5) + k2 * condensed.component(r, j44)) / (k1 + k2);
        assert!((condensed.component(r, j43) - expected).abs() <= 1e-9 * expected.abs().max(1e-6));
    }
}

/// The Ranger spec rewritten in SI units (m, kg·m², N·m/rad).
fn ranger_in_si() -> String {
    let text = std::fs::read_to_string(common::spec_path("ranger_final.toml")).unwrap();
    let mut value: toml::Value = toml::from_str(&text).unwrap();
    let n_m_per_in_lb = 4.448_221_615_260_5 * 0.0254;
    let table = value.as_table_mut().unwrap();
    table.remove("reference");
    table.remove("sensors");
    for joint in table["joints"].as_array_mut().unwrap() {
        let joint = joint.as_table_mut().unwrap();
        let station = joint["station"].as_float().unwrap() * 0.0254;
        let inertia = joint["inertia"].as_float().unwrap() / 386.0 * n_m_per_in_lb;
        joint.insert("station".into(), station.into());
        joint.insert("inertia".into(), inertia.into());
    }
    for spring in table["springs"].as_array_mut().unwrap() {
        let spring = spring.as_table_mut().unwrap();
        let k = spring["k"].as_float().unwrap() * n_m_per_in_lb;
        spring.insert("k".into(), k.into());
    }
    let mut units = toml::Table::new();
    units.insert("station".into(), "m".into());
    units.insert("inertia".into(), "kg*m^2".into());
    units.insert("stiffness".into(), "N*m/rad".into());
    table.insert("units".into(), units.into());
    toml::to_string(&value).unwrap()
}

#[test]
fn si_spec_gives_the_same_frequencies() {
    let si =
        Model::from_spec_str(&ranger_in_si(), "ranger_si.toml", LoadOptions::default()).unwrap();
    assert_eq!(si.units().system, beco::units::System::Si);
    let inch_pound = modal::solve(&load("ranger_final.toml")).unwrap();
    let metric = modal::solve(&si).unwrap();
    for r in 0..inch_pound.len() {
        let (a, b) = (metric.frequency_hz[r], inch_pound.frequency_hz[r]);
        assert!((a - b).abs() <= 1e-9 * b.max(1.0), "mode {r}: {a} vs {b}");
    }
    // Unit generalized mass in kg·m²: φ_SI = φ_IP · sqrt(lb·in·s² per kg·m²).
    let factor = beco::units::IN_LB_PER_N_M.sqrt();
    let j43 = si.joint_index(JointId::new(43)).unwrap();
    let (a, b) = (
        metric.component(2, j43),
        inch_pound.component(2, j43) * factor,
    );
    assert!((a - b).abs() <= 1e-9 * b.abs(), "{a} vs {b}");
}

#[test]
fn a_vanishing_inertia_is_refused_with_advice() {
    let model = load("ranger_final.toml")
        .with_inertia(JointId::new(43), 1e-6)
        .unwrap();
    let error = modal::solve(&model).unwrap_err().to_string();
    assert!(error.contains("give it zero inertia"), "{error}");
}
