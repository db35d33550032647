//! `[uncertainty]` in specs, model updating against modes of a perturbed "true" vehicle,
//! the updated spec, and the Monte Carlo over model uncertainty.

mod common;

use beco::model::{DampingScope, LoadOptions, Model, ModelError};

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
            ranger.joint_index(a).unwrap(),
            ranger.joint_index(b).unwrap(),
        );
        ranger
            .springs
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
