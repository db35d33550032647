//! `beco frf` and `beco simulate`, run as the built binary: outputs, and clear errors
//! (non-zero exit, no panic, a message naming the file, row and problem) on bad input.

use crate::common;
use std::path::Path;
use std::process::{Command, Output};

const RANGER: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/specs/ranger_final.toml");

fn beco(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_beco"))
        .args(args)
        .output()
        .expect("run beco")
}

fn stderr(output: &Output) -> String {
    String::from_utf8_lossy(&output.stderr).into_owned()
}

fn stdout(output: &Output) -> String {
    String::from_utf8_lossy(&output.stdout).into_owned()
}

fn write(dir: &Path, name: &str, text: &str) -> String {
    let path = dir.join(name);
    std::fs::write(&path, text).unwrap();
    path.display().to_string()
}

/// Exits with `code`, without a panic, and says `needle` on stderr.
fn assert_fails(output: &Output, code: i32, needles: &[&str]) {
    let message = stderr(output);
    assert_eq!(output.status.code(), Some(code), "stderr: {message}");
    assert!(!message.contains("panicked"), "{message}");
    for needle in needles {
        assert!(message.contains(needle), "`{needle}` not in: {message}");
    }
}

#[test]
fn frf_csv_and_json() {
    let csv = beco(&[
        "frf",
        RANGER,
        "--input",
        "gimbal_block",
        "--output",
        "43",
        "--freq",
        "0:100:50",
        "--format",
        "csv",
    ]);
    assert!(csv.status.success(), "{}", stderr(&csv));
    let text = stdout(&csv);
    let lines: Vec<&str> = text.lines().collect();
    assert_eq!(lines[0], "frequency_hz,real,imag,magnitude,phase_deg");
    assert_eq!(lines.len(), 4);
    // At 0 Hz the acceleration per torque is the rigid-body 1/I_total (g / ΣI).
    let at_zero: f64 = lines[1].split(',').nth(1).unwrap().parse().unwrap();
    let inertia_total_lb_in2 = 41_073_364.0;
    assert!(
        (at_zero - 386.0 / inertia_total_lb_in2).abs() < 1e-12,
        "{at_zero}"
    );
    let json = beco(&[
        "frf",
        RANGER,
        "--input",
        "41",
        "--output",
        "5-43",
        "--quantity",
        "torque",
        "--fft",
        "8:0.01",
        "--format",
        "json",
    ]);
    assert!(json.status.success(), "{}", stderr(&json));
    let value: serde_json::Value = serde_json::from_str(&stdout(&json)).unwrap();
    assert_eq!(value["quantity"], "torque");
    assert_eq!(value["frf"].as_array().unwrap().len(), 5);
}

#[test]
fn frf_zeta_override() {
    // At the 34.56 Hz resonance the response scales as 1/ζ.
    let at = |zeta: &str| -> f64 {
        let run = beco(&[
            "frf",
            RANGER,
            "--input",
            "41",
            "--output",
            "43",
            "--freq",
            "34.56:34.56:1",
            "--format",
            "csv",
            "--zeta",
            zeta,
        ]);
        assert!(run.status.success(), "{}", stderr(&run));
        stdout(&run)
            .lines()
            .nth(1)
            .unwrap()
            .split(',')
            .nth(3)
            .unwrap()
            .parse()
            .unwrap()
    };
    let ratio = at("0.01") / at("0.02");
    assert!((ratio - 2.0).abs() < 0.1, "{ratio}");
    let negative = beco(&[
        "frf",
        RANGER,
        "--input",
        "41",
        "--output",
        "43",
        "--zeta=-0.1",
    ]);
    assert_fails(&negative, 2, &["damping ratio -0.1"]);
}

#[test]
fn plots_are_written_and_bad_extensions_refused() {
    let dir = common::scratch("response-cli", "plots");
    let svg = dir.join("step.svg");
    let run = beco(&[
        "simulate",
        RANGER,
        "--input",
        "41",
        "--force",
        "step:1",
        "--output",
        "43",
        "--duration",
        "0.05",
        "--plot",
        svg.to_str().unwrap(),
    ]);
    assert!(run.status.success(), "{}", stderr(&run));
    assert!(std::fs::read_to_string(&svg).unwrap().starts_with("<svg"));
    let png = dir.join("frf.png");
    let run = beco(&[
        "frf",
        RANGER,
        "--input",
        "41",
        "--output",
        "43",
        "--plot",
        png.to_str().unwrap(),
    ]);
    assert!(run.status.success(), "{}", stderr(&run));
    assert!(std::fs::metadata(&png).unwrap().len() > 1000);
    let jpg = dir.join("frf.jpg");
    let run = beco(&[
        "frf",
        RANGER,
        "--input",
        "41",
        "--output",
        "43",
        "--plot",
        jpg.to_str().unwrap(),
    ]);
    assert_fails(&run, 2, &["frf.jpg", ".svg or .png"]);
    assert_eq!(
        std::fs::read_dir(&dir).unwrap().count(),
        2,
        "nothing left behind"
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn frf_errors() {
    let unknown = beco(&["frf", RANGER, "--input", "gimbal_blok", "--output", "43"]);
    assert_fails(&unknown, 2, &["gimbal_blok", "did you mean `gimbal_block`"]);
    let zero = beco(&[
        "frf",
        RANGER,
        "--input",
        "41",
        "--output",
        "43",
        "--quantity",
        "angle",
        "--freq",
        "0:10:1",
    ]);
    assert_fails(&zero, 2, &["infinite at 0 Hz"]);
    let no_spring = beco(&[
        "frf",
        RANGER,
        "--input",
        "41",
        "--output",
        "1-43",
        "--quantity",
        "torque",
    ]);
    assert_fails(&no_spring, 2, &["no spring joins joints 1 and 43"]);
    let grid = beco(&[
        "frf", RANGER, "--input", "41", "--output", "43", "--freq", "10:0:1",
    ]);
    assert_fails(&grid, 2, &["10:0:1"]);
}

#[test]
fn simulate_writes_named_columns() {
    let dir = common::scratch("response-cli", "columns");
    let out = dir.join("step.csv");
    let run = beco(&[
        "simulate",
        RANGER,
        "--input",
        "gimbal_block",
        "--force",
        "step:1",
        "--output",
        "43",
        "--quantity",
        "acceleration,angle,velocity",
        "--springs",
        "5-43",
        "--duration",
        "0.01",
        "--dt",
        "1e-4",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(run.status.success(), "{}", stderr(&run));
    let text = std::fs::read_to_string(&out).unwrap();
    let mut lines = text.lines();
    assert_eq!(
        lines.next().unwrap(),
        "time_s,theta43_ddot_rad_s2,theta43_rad,theta43_dot_rad_s,torque_5_43_in_lb"
    );
    assert_eq!(lines.count(), 101);
    assert!(stdout(&run).contains("all 46 elastic modes kept"));
    // A CSV history through the same path: the step as a file gives the same result.
    let mut history = String::from("time_s,torque_41\n");
    for k in 0..=100 {
        history.push_str(&format!("{},1\n", k as f64 * 1e-4));
    }
    let force = write(&dir, "force.csv", &history);
    let out2 = dir.join("from_csv.csv");
    let run2 = beco(&[
        "simulate",
        RANGER,
        "--input",
        "41",
        "--force",
        &force,
        "--output",
        "43",
        "--quantity",
        "acceleration,angle,velocity",
        "--springs",
        "5-43",
        "--out",
        out2.to_str().unwrap(),
    ]);
    assert!(run2.status.success(), "{}", stderr(&run2));
    let a: Vec<f64> = text
        .lines()
        .nth(50)
        .unwrap()
        .split(',')
        .map(|v| v.parse().unwrap())
        .collect();
    let text2 = std::fs::read_to_string(&out2).unwrap();
    let b: Vec<f64> = text2
        .lines()
        .nth(50)
        .unwrap()
        .split(',')
        .map(|v| v.parse().unwrap())
        .collect();
    for (x, y) in a.iter().zip(&b) {
        assert!((x - y).abs() <= 1e-9 * x.abs().max(1e-30), "{x} vs {y}");
    }
    let truncated = beco(&[
        "simulate",
        RANGER,
        "--input",
        "41",
        "--force",
        "beco",
        "--output",
        "43",
        "--modes",
        "6",
        "--duration",
        "0.2",
    ]);
    assert!(truncated.status.success(), "{}", stderr(&truncated));
    assert!(stdout(&truncated).contains("6 of 46 elastic modes kept"));
    assert!(stdout(&truncated).contains("trunc_err_peak"));
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn simulate_rejects_bad_csv_histories() {
    let dir = common::scratch("response-cli", "bad");
    let cases = [
        (
            "nonmonotonic.csv",
            "time_s,t\n0,1\n0.001,2\n0.0005,3\n",
            "line 4",
            "time must increase",
        ),
        (
            "nonuniform.csv",
            "time_s,t\n0,1\n0.001,2\n0.003,3\n",
            "line 4",
            "uniformly sampled",
        ),
        (
            "nan.csv",
            "time_s,t\n0,1\n0.001,nan\n0.002,3\n",
            "line 3",
            "must be finite",
        ),
        (
            "header.csv",
            "t,torque\n0,1\n0.001,2\n",
            "line 1",
            "must be `time_s`",
        ),
        (
            "ragged.csv",
            "time_s,t\n0,1\n0.001\n",
            "line 3",
            "1 field(s)",
        ),
        (
            "text.csv",
            "time_s,t\n0,1\n0.001,one\n",
            "line 3",
            "not a number",
        ),
    ];
    for (name, text, line, problem) in cases {
        let path = write(&dir, name, text);
        let run = beco(&[
            "simulate", RANGER, "--input", "41", "--force", &path, "--output", "43",
        ]);
        assert_fails(&run, 3, &[&path, line, problem]);
    }
    let two_columns = write(&dir, "two.csv", "time_s,a,b\n0,1,2\n0.001,1,2\n");
    let run = beco(&[
        "simulate",
        RANGER,
        "--input",
        "41",
        "--force",
        &two_columns,
        "--output",
        "43",
    ]);
    assert_fails(
        &run,
        3,
        &[&two_columns, "2 torque column(s)", "1 input point(s)"],
    );
    let missing = dir.join("missing.csv").display().to_string();
    let run = beco(&[
        "simulate", RANGER, "--input", "41", "--force", &missing, "--output", "43",
    ]);
    assert_fails(&run, 3, &[&missing, "cannot read"]);
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn simulate_usage_errors() {
    let unknown = beco(&[
        "simulate", RANGER, "--input", "41", "--force", "step:1", "--output", "43,99",
    ]);
    assert_fails(&unknown, 2, &["no point or joint named `99`"]);
    let shape = beco(&[
        "simulate",
        RANGER,
        "--input",
        "41",
        "--force",
        "halfsine:1",
        "--output",
        "43",
    ]);
    assert_fails(&shape, 2, &["halfsine:AMP:DURATION_S"]);
    let jpeg = beco(&[
        "simulate", RANGER, "--input", "41", "--force", "beco", "--output", "43", "--out", "x.jpg",
    ]);
    assert_fails(&jpeg, 2, &["--out writes .csv files"]);
    assert!(!Path::new("x.jpg").exists());
    let dt = beco(&[
        "simulate", RANGER, "--input", "41", "--force", "step:1", "--output", "43", "--dt", "0",
    ]);
    assert_fails(&dt, 2, &["time step 0 s"]);
    let nothing = beco(&["simulate", RANGER, "--input", "41", "--force", "step:1"]);
    assert_fails(&nothing, 2, &["--output"]);
}

#[test]
fn simulate_writes_mcap_channels_equal_to_the_csv() {
    let dir = std::env::temp_dir().join(format!("beco-simulate-mcap-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let (csv, mcap) = (dir.join("s.csv"), dir.join("s.mcap"));
    for out in [&csv, &mcap] {
        let output = beco(&[
            "simulate",
            RANGER,
            "--input",
            "41",
            "--force",
            "beco",
            "--output",
            "43",
            "--quantity",
            "angle,acceleration",
            "--duration",
            "0.2",
            "--dt",
            "1e-3",
            "--out",
            out.to_str().unwrap(),
        ]);
        assert!(
            output.status.success(),
            "{}",
            String::from_utf8_lossy(&output.stderr)
        );
    }
    let record = beco::flight::read_record(&mcap, &beco::flight::ReadOptions::default()).unwrap();
    let text = std::fs::read_to_string(&csv).unwrap();
    let header: Vec<&str> = text.lines().next().unwrap().split(',').collect();
    for (column, name) in header.iter().enumerate().skip(1) {
        let channel = record
            .channel(&format!("/simulate/{name}"))
            .expect("channel per column");
        let values: Vec<f64> = text
            .lines()
            .skip(1)
            .map(|line| line.split(',').nth(column).unwrap().parse().unwrap())
            .collect();
        assert_eq!(channel.values.len(), values.len());
        for (a, b) in channel.values.iter().zip(&values) {
            assert!(
                (a - b).abs() <= 1e-12 * b.abs().max(1e-30),
                "{name}: {a} vs {b}"
            );
        }
    }
    assert!(record.spec_text.is_some());
}
