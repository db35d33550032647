//! `beco modes` on bad specs: every class of error exits with the data-error code (3),
//! never panics, and names the file, line and column and the problem.

use crate::common;
use std::path::{Path, PathBuf};
use std::process::Command;

const GOOD: &str = r#"name = "three joints"
joints = [
  { id = 1, station = 0.0, inertia = 1e5 },
  { id = 2, station = 1.0, inertia = 2e5 },
  { id = 3, station = 2.0, inertia = 3e5 },
]
springs = [
  { between = [1, 2], k = 1e8 },
  { between = [2, 3], k = 2e8 },
]
"#;

fn write_spec(name: &str, text: &str) -> PathBuf {
    let path = common::scratch_file("cli-spec", name);
    std::fs::write(&path, text).unwrap();
    path
}

/// Runs `beco modes` on `text` with `from` replaced by `to`; checks a data error whose
/// message starts with `file:line:column:` and contains `expected`.
fn assert_rejected(name: &str, from: &str, to: &str, line: usize, expected: &str) {
    assert!(GOOD.contains(from), "{name}: test text not found");
    let path = write_spec(name, &GOOD.replacen(from, to, 1));
    let output = common::beco(&["modes", path.to_str().unwrap()]);
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert_eq!(output.status.code(), Some(3), "{name}: {stderr}");
    assert!(!stderr.contains("panicked"), "{name}: {stderr}");
    let place = format!("{}:{line}:", path.display());
    assert!(stderr.contains(&place), "{name}: no `{place}` in: {stderr}");
    assert!(
        stderr.contains(expected),
        "{name}: no `{expected}` in: {stderr}"
    );
}

#[test]
fn good_spec_runs() {
    let path = write_spec("good.toml", GOOD);
    let output = common::beco(&["modes", path.to_str().unwrap(), "--format", "json"]);
    assert!(
        output.status.success(),
        "{}",
        String::from_utf8_lossy(&output.stderr)
    );
    let json: serde_json::Value = serde_json::from_slice(&output.stdout).unwrap();
    let modes = json["modes"].as_array().unwrap();
    assert_eq!(modes.len(), 3);
    assert_eq!(modes[0]["rigid"], true);
    assert_eq!(modes[0]["frequency_hz"], 0.0);
    assert_eq!(modes[1]["index"], 2);
    assert_eq!(modes[1]["shape"].as_object().unwrap().len(), 3);
    assert!((modes[1]["generalized_mass"].as_f64().unwrap() - 1.0).abs() < 1e-12);
}

#[test]
fn unknown_joint_in_a_spring() {
    assert_rejected("unknown_joint.toml", "[2, 3]", "[2, 4]", 9, "names joint 4");
}

#[test]
fn duplicate_joint_id() {
    assert_rejected(
        "duplicate_joint.toml",
        "id = 3,",
        "id = 2,",
        5,
        "duplicate joint id 2",
    );
}

#[test]
fn duplicate_spring() {
    assert_rejected(
        "duplicate_spring.toml",
        "[2, 3]",
        "[2, 1]",
        9,
        "duplicate spring",
    );
}

#[test]
fn negative_inertia() {
    assert_rejected(
        "negative_inertia.toml",
        "3e5",
        "-3e5",
        5,
        "joint 3 has inertia -300000",
    );
}

#[test]
fn non_finite_inertia() {
    assert_rejected(
        "nan_inertia.toml",
        "3e5",
        "nan",
        5,
        "joint 3 has inertia NaN",
    );
}

#[test]
fn non_positive_stiffness() {
    assert_rejected(
        "zero_stiffness.toml",
        "k = 2e8",
        "k = 0.0",
        9,
        "spring 2-3 has stiffness 0",
    );
    assert_rejected(
        "negative_stiffness.toml",
        "k = 2e8",
        "k = -2e8",
        9,
        "stiffness -200000000",
    );
}

#[test]
fn non_finite_stiffness() {
    assert_rejected(
        "inf_stiffness.toml",
        "k = 2e8",
        "k = inf",
        9,
        "spring 2-3 has stiffness inf",
    );
}

#[test]
fn joint_with_no_spring() {
    assert_rejected(
        "lone_joint.toml",
        "  { between = [2, 3], k = 2e8 },\n",
        "",
        5,
        "joint 3 has no spring",
    );
}

#[test]
fn disconnected_model_is_an_error_unless_allowed() {
    let text = GOOD
        .replace(
            "  { id = 3, station = 2.0, inertia = 3e5 },\n",
            "  { id = 3, station = 2.0, inertia = 3e5 },\n  { id = 4, station = 3.0, inertia = 4e5 },\n",
        )
        .replace("[2, 3]", "[3, 4]");
    let path = write_spec("disconnected.toml", &text);
    let output = common::beco(&["modes", path.to_str().unwrap()]);
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert_eq!(output.status.code(), Some(3), "{stderr}");
    assert!(
        stderr.contains(":5:") && stderr.contains("2 unconnected parts"),
        "{stderr}"
    );
    let allowed = common::beco(&[
        "modes",
        path.to_str().unwrap(),
        "--allow-disconnected",
        "--format",
        "json",
    ]);
    assert!(allowed.status.success());
    let json: serde_json::Value = serde_json::from_slice(&allowed.stdout).unwrap();
    assert_eq!(json["rigid_body_modes"], 2);
}

#[test]
fn unknown_key_with_did_you_mean() {
    assert_rejected(
        "unknown_key.toml",
        "station = 1.0",
        "statoin = 1.0",
        4,
        "did you mean `station`?",
    );
    assert_rejected(
        "unknown_top_key.toml",
        "name =",
        "nmae =",
        1,
        "did you mean `name`?",
    );
}

#[test]
fn unknown_unit() {
    let path = write_spec(
        "unknown_unit.toml",
        &format!("{GOOD}[units]\nstiffness = \"in*oz/rad\"\n"),
    );
    let output = common::beco(&["modes", path.to_str().unwrap()]);
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert_eq!(output.status.code(), Some(3));
    assert!(
        stderr.contains(":12:") && stderr.contains("unknown stiffness unit \"in*oz/rad\""),
        "{stderr}"
    );
}

#[test]
fn malformed_toml() {
    assert_rejected("syntax.toml", "k = 1e8 }", "k = 1e8", 9, "expected");
}

#[test]
fn missing_file() {
    let output = common::beco(&["modes", "/nonexistent/spec.toml"]);
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert_eq!(output.status.code(), Some(3));
    assert!(
        stderr.contains("/nonexistent/spec.toml: cannot read the spec"),
        "{stderr}"
    );
}

#[test]
fn array_of_tables_form_is_the_same_model() {
    let text = "name = \"three joints\"\n\
        [[joints]]\nid = 1\nstation = 0.0\ninertia = 1e5\n\
        [[joints]]\nid = 2\nstation = 1.0\ninertia = 2e5\n\
        [[joints]]\nid = 3\nstation = 2.0\ninertia = 3e5\n\
        [[springs]]\nbetween = [1, 2]\nk = 1e8\n\
        [[springs]]\nbetween = [2, 3]\nk = 2e8\n";
    let inline = write_spec("inline.toml", GOOD);
    let tables = write_spec("tables.toml", text);
    let run = |p: &Path| common::beco(&["modes", p.to_str().unwrap(), "--format", "csv"]).stdout;
    assert_eq!(run(&inline), run(&tables));
}

#[test]
fn unknown_point_is_a_usage_error() {
    let spec = concat!(env!("CARGO_MANIFEST_DIR"), "/specs/ranger_final.toml");
    let output = common::beco(&["modes", spec, "--at", "gimbal_blok"]);
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert_eq!(output.status.code(), Some(2), "{stderr}");
    assert!(stderr.contains("did you mean `gimbal_block`?"), "{stderr}");
}

#[test]
fn bad_flag_is_a_usage_error() {
    let output = common::beco(&["modes", "x.toml", "--format", "xml"]);
    assert_eq!(output.status.code(), Some(2));
}

#[test]
#[cfg(unix)]
fn a_closed_pipe_ends_quietly() {
    use std::io::Read;
    use std::process::Stdio;
    let spec = concat!(env!("CARGO_MANIFEST_DIR"), "/specs/surveyor_final.toml");
    let mut child = Command::new(env!("CARGO_BIN_EXE_beco"))
        .args(["modes", spec, "--format", "json"])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    // Read a little, then close the pipe, as `| head` does.
    let mut first = [0u8; 16];
    child.stdout.take().unwrap().read_exact(&mut first).unwrap();
    let output = child.wait_with_output().unwrap();
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(!stderr.contains("panicked"), "{stderr}");
}
