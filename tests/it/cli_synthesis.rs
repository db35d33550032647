//! `beco derive`, `beco tune` and `beco modes --method cms` as a user runs them.

use crate::common;
use std::process::Output;

fn stdout(output: &Output) -> String {
    assert!(
        output.status.success(),
        "{}",
        String::from_utf8_lossy(&output.stderr)
    );
    String::from_utf8_lossy(&output.stdout).into_owned()
}

#[test]
fn derive_prints_the_steps_beside_the_memorandum() {
    let text = stdout(&common::beco(&["derive", "components/atlas_engine.toml"]));
    assert!(
        text.contains("phi_B_1") && text.contains("5.725000e-1"),
        "{text}"
    );
    let json: serde_json::Value = serde_json::from_slice(
        &common::beco(&[
            "derive",
            "components/ranger_survey.toml",
            "--format",
            "json",
        ])
        .stdout,
    )
    .unwrap();
    let k_s = json["steps"]
        .as_array()
        .unwrap()
        .iter()
        .find(|s| s["key"] == "K_s")
        .unwrap();
    assert!((k_s["value"].as_f64().unwrap() - 72.8e6).abs() < 0.2e6);
    assert_eq!(k_s["memorandum"], 95.2e6);
}

#[test]
fn derive_writes_branches_that_load_as_a_spec() {
    let dir = std::env::temp_dir().join(format!("beco-derive-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let fragment = dir.join("engines.toml");
    let output = common::beco(&[
        "derive",
        "components/atlas_engine.toml",
        "--out",
        fragment.to_str().unwrap(),
        "--attach",
        "41",
        "--branch-ids",
        "46,47",
        "--count",
        "2",
    ]);
    stdout(&output);
    let text = std::fs::read_to_string(&fragment).unwrap();
    assert!(
        text.contains("between = [41, 46]") && text.contains("between = [41, 47]"),
        "{text}"
    );
    // A host joint 41 plus the fragment is a valid spec.
    let spec = format!(
        "name = \"engines on a block\"\n{}",
        text.replace(
            "joints = [\n",
            "joints = [\n  { id = 41, station = 0.0, inertia = 7.5662e6 },\n",
        )
    );
    let path = dir.join("spec.toml");
    std::fs::write(&path, spec).unwrap();
    let modes = stdout(&common::beco(&[
        "modes",
        path.to_str().unwrap(),
        "--format",
        "csv",
    ]));
    assert_eq!(modes.lines().count(), 1 + 3);
}

#[test]
fn tune_finds_the_spring_for_a_measured_frequency() {
    let text = stdout(&common::beco(&[
        "tune",
        "specs/ranger_final.toml",
        "--mode",
        "4",
        "--target-hz",
        "66.4",
        "--vary",
        "44-45",
    ]));
    assert!(text.contains("spring 44-45: k = "), "{text}");
    assert!(text.contains("66.4000  <- target"), "{text}");
    let bad = common::beco(&[
        "tune",
        "specs/ranger_final.toml",
        "--mode",
        "4",
        "--target-hz",
        "66.4",
        "--vary",
        "1-45",
    ]);
    assert_eq!(bad.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&bad.stderr).contains("no spring between joints 1 and 45"));
    let impossible = common::beco(&[
        "tune",
        "specs/ranger_final.toml",
        "--mode",
        "1",
        "--target-hz",
        "5000",
        "--vary",
        "44-45",
    ]);
    assert_eq!(impossible.status.code(), Some(3));
    assert!(String::from_utf8_lossy(&impossible.stderr).contains("gives 5000 Hz"));
}

#[test]
fn cms_reports_its_error_against_the_direct_solution() {
    let json: serde_json::Value = serde_json::from_slice(
        &common::beco(&[
            "modes",
            "specs/surveyor_final.toml",
            "--method",
            "cms",
            "--split",
            "13",
            "--keep",
            "20",
            "--count",
            "10",
            "--format",
            "json",
        ])
        .stdout,
    )
    .unwrap();
    let synthesis = &json["synthesis"];
    assert_eq!(
        synthesis["kept_per_substructure"],
        serde_json::json!([20, 20])
    );
    for mode in synthesis["modes"].as_array().unwrap() {
        assert!(mode["error_pct"].as_f64().unwrap().abs() < 1e-3, "{mode}");
    }
    let missing = common::beco(&["modes", "specs/surveyor_final.toml", "--method", "cms"]);
    assert_eq!(missing.status.code(), Some(2));
}

#[test]
fn a_spec_with_a_bad_component_names_both_files() {
    let dir = std::env::temp_dir().join(format!("beco-badcomp-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::write(
        dir.join("engine.toml"),
        "kind = \"modal\"\nname = \"e\"\nm_rr = 1e3\n[[modes]]\nfrequency_hz = 10.0\nm_re = 1e3\nm_ee = 10.0\n",
    )
    .unwrap();
    let spec = dir.join("spec.toml");
    std::fs::write(
        &spec,
        "name = \"x\"\njoints = [{ id = 1, station = 0, inertia = 1e5 }, { id = 2, station = 1, inertia = 1e5 }]\n\
         springs = [{ between = [1, 2], k = 1e8 }]\n\n[[components]]\nfile = \"engine.toml\"\nattach = 2\nform = \"modal\"\n",
    )
    .unwrap();
    let output = common::beco(&["modes", spec.to_str().unwrap()]);
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert_eq!(output.status.code(), Some(3), "{stderr}");
    assert!(
        stderr.contains("spec.toml:5:")
            && stderr.contains("engine.toml")
            && stderr.contains("M_re²/M_ee"),
        "{stderr}"
    );
}
