//! `beco envelope`, `beco spec`, `beco transient` on tables, against `qualify` (the chain
//! must reproduce it to the last bit) and against independent checks: the exact
//! tolerance factor, a spec typed in by hand, fixed breakpoints, shaker limits.

use beco::shock::{normal_tolerance_factor, round_rate_hz, EnvelopeKind, LogLogLine};
use std::path::{Path, PathBuf};
use std::process::Command;

fn dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("beco-stages-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

fn beco(args: &[&str]) -> (i32, String, String) {
    let output = Command::new(env!("CARGO_BIN_EXE_beco"))
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .args(args)
        .output()
        .unwrap();
    let text = |b: &[u8]| String::from_utf8_lossy(b).into_owned();
    (
        output.status.code().unwrap_or(-1),
        text(&output.stdout),
        text(&output.stderr),
    )
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

fn read(p: &Path) -> String {
    std::fs::read_to_string(p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

#[test]
fn the_stages_on_qualify_tables_reproduce_qualify_to_the_last_bit() {
    let d = dir("chain");
    let q = d.join("q");
    let (code, _, err) = beco(&["qualify", "--out", s(&q)]);
    assert_eq!(code, 0, "{err}");
    let (envelope, breakpoints, transient) = (
        d.join("envelope.csv"),
        d.join("breakpoints.csv"),
        d.join("t"),
    );
    let (code, out, err) = beco(&[
        "envelope",
        s(&q.join("srs.csv")),
        "--method",
        "p95-50",
        "--margin-db",
        "3",
        "--out",
        s(&envelope),
    ]);
    assert_eq!(code, 0, "{err}");
    assert!(out.contains("P95/50 normal tolerance limit of log₁₀ SRS (lognormal)"));
    assert!(out.contains("k = 1.8295") && out.contains("n = 4"), "{out}");
    let (code, out, err) = beco(&["spec", s(&envelope), "--out", s(&breakpoints)]);
    assert_eq!(code, 0, "{err}");
    // The spec covers the whole band: 5 to 200 Hz (not 190.27).
    assert!(out.contains("from 5 to 200 Hz"), "{out}");
    let (code, _, err) = beco(&["transient", s(&breakpoints), "--out", s(&transient)]);
    assert_eq!(code, 0, "{err}");
    assert_eq!(read(&envelope), read(&q.join("envelope.csv")));
    assert_eq!(read(&breakpoints), read(&q.join("breakpoints.csv")));
    assert_eq!(
        read(&transient.join("transient.csv")),
        read(&q.join("transient.csv"))
    );
    let last = read(&breakpoints).lines().last().unwrap().to_string();
    assert!(last.starts_with("200.0,"), "{last}");
    // A round sample rate: 4000 Hz (20 per cycle at 200 Hz), not 20 × 190.27 Hz.
    let times = read(&transient.join("transient.csv"));
    let second: f64 = times
        .lines()
        .nth(2)
        .unwrap()
        .split(',')
        .next()
        .unwrap()
        .parse()
        .unwrap();
    assert_eq!(second, 2.5e-4);
    // Flights in flight order, whatever the file names' order.
    let header = read(&q.join("srs.csv")).lines().next().unwrap().to_string();
    assert_eq!(
        header,
        "frequency_hz,srs_ranger_vi_rad_s2,srs_ranger_vii_rad_s2,srs_ranger_viii_rad_s2,srs_ranger_ix_rad_s2"
    );
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn a_spec_typed_in_by_hand_gets_a_transient_within_tolerance_and_limits_are_errors() {
    let d = dir("hand");
    let spec = d.join("spec.csv");
    std::fs::write(&spec, "frequency_hz,level_g\n10,2\n40,8\n400,8\n1000,4\n").unwrap();
    for basis in ["wavelets", "damped-sines"] {
        let out = d.join(basis);
        let (code, text, err) = beco(&["transient", s(&spec), "--basis", basis, "--out", s(&out)]);
        assert_eq!(code, 0, "{basis}: {err}");
        assert!(text.contains(": within"), "{text}");
        // The SRS against the spec, from the table written: inside -1.5/+3 dB.
        let srs = read(&out.join("transient_srs.csv"));
        for line in srs.lines().skip(1) {
            let error: f64 = line.rsplit(',').next().unwrap().parse().unwrap();
            assert!((-1.5..=3.0).contains(&error), "{basis}: {line}");
        }
        // At rest at the end: velocity and displacement columns end at zero.
        let table = read(&out.join("transient.csv"));
        let last: Vec<f64> = table
            .lines()
            .last()
            .unwrap()
            .split(',')
            .map(|c| c.parse().unwrap())
            .collect();
        let peak_v = table
            .lines()
            .skip(1)
            .map(|l| l.split(',').nth(2).unwrap().parse::<f64>().unwrap().abs())
            .fold(0.0, f64::max);
        assert!(last[2].abs() < 1e-9 * peak_v, "{basis}: {last:?}");
        assert!(table.starts_with("time_s,accel_g,velocity_g_s,displacement_g_s2\n"));
    }
    // 20 × 1000 Hz: 20 kHz.
    assert_eq!(round_rate_hz(20_000.0), 20_000.0);
    assert_eq!(round_rate_hz(3805.465), 4000.0);
    assert_eq!(round_rate_hz(2100.0), 2500.0);
    let limited = d.join("limited");
    let args = [
        "transient",
        s(&spec),
        "--shaker-accel",
        "1",
        "--out",
        s(&limited),
    ];
    let (code, _, err) = beco(&args);
    assert_eq!(code, 3, "{err}");
    assert!(
        err.contains("exceeds the shaker limit") && err.contains("--allow-exceed"),
        "{err}"
    );
    assert!(
        limited.join("transient.csv").exists(),
        "written before the error"
    );
    let mut allowed = args.to_vec();
    allowed.push("--allow-exceed");
    let (code, _, err) = beco(&allowed);
    assert_eq!(code, 0, "{err}");
    assert!(err.contains("warning"), "{err}");
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn other_methods_and_fixed_breakpoints() {
    let d = dir("methods");
    let q = d.join("q");
    assert_eq!(beco(&["qualify", "--out", s(&q)]).0, 0);
    let envelope = d.join("envelope.csv");
    let (code, out, err) = beco(&[
        "envelope",
        s(&q.join("srs.csv")),
        "--method",
        "p99-90",
        "--margin-db",
        "0",
        "--out",
        s(&envelope),
    ]);
    assert_eq!(code, 0, "{err}");
    let k = normal_tolerance_factor(4, 0.99, 0.90).unwrap();
    assert!(out.contains(&format!("k = {k:.4}")), "{out}");
    assert!((k - 5.438).abs() < 2e-3, "k = {k}"); // NASA-HDBK-7005 P99/90, n = 4: 5.438
    assert_eq!(
        EnvelopeKind::parse("p97.5/50"),
        Some(EnvelopeKind::Tolerance {
            coverage: 0.975,
            confidence: 0.5
        })
    );
    assert_eq!(beco(&["envelope", s(&envelope), "--method", "p95"]).0, 2);
    // Breakpoints where the engineer wants them, and a band beyond the data.
    let breakpoints = d.join("bp.csv");
    let (code, out, err) = beco(&[
        "spec",
        s(&envelope),
        "--breakpoints",
        "12,20,70",
        "--fmin",
        "5",
        "--fmax",
        "250",
        "--out",
        s(&breakpoints),
    ]);
    assert_eq!(code, 0, "{err}");
    assert!(err.contains("extended to 5 to 250 Hz"), "{err}");
    let text = read(&breakpoints);
    let freqs: Vec<f64> = text
        .lines()
        .skip(1)
        .map(|l| l.split(',').next().unwrap().parse().unwrap())
        .collect();
    assert_eq!(freqs, [5.0, 12.0, 20.0, 70.0, 250.0], "{out}");
    // At or above the envelope at every frequency of the table.
    let line = line_of(&text);
    for row in read(&envelope).lines().skip(1) {
        let cells: Vec<f64> = row.split(',').map(|c| c.parse().unwrap()).collect();
        let level = *cells.last().unwrap();
        assert!(line.eval(cells[0]) >= level * (1.0 - 1e-9), "{row}");
    }
    let (code, _, err) = beco(&["spec", s(&envelope), "--breakpoints", "300"]);
    assert_eq!(code, 2, "{err}");
    let _ = std::fs::remove_dir_all(&d);
}

fn line_of(table: &str) -> LogLogLine {
    let breakpoints = table
        .lines()
        .skip(1)
        .map(|l| {
            let c: Vec<&str> = l.split(',').collect();
            beco::shock::Breakpoint {
                frequency_hz: c[0].parse().unwrap(),
                level: c[1].parse().unwrap(),
            }
        })
        .collect();
    LogLogLine::from_breakpoints(breakpoints).unwrap()
}
