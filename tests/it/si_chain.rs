//! An SI copy of `specs/ranger_final.toml` (m, kg·m², N·m/rad, g = 386 in/s² in m/s²)
//! through `deconvolve`, `qualify` and `batch`: every torque is named and valued in
//! N·m, the inch-pound run's numbers × 0.1129848 (1 in·lb = 4.4482216 N × 0.0254 m),
//! and what has no torque unit (θ̈, the target's response) is unchanged.

use crate::common;
use std::path::Path;

const N_M_PER_IN_LB: f64 = 4.448_221_615_260_5 * 0.0254;

fn root() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

/// Runs beco in the package root, which must succeed; its stdout and stderr.
fn beco(args: &[&str]) -> (String, String) {
    let output = common::beco(args);
    let text = |bytes: &[u8]| String::from_utf8_lossy(bytes).into_owned();
    let (stdout, stderr) = (text(&output.stdout), text(&output.stderr));
    assert!(output.status.success(), "{args:?}: {stderr}");
    (stdout, stderr)
}

/// The Ranger spec in SI units, sensors included (radii in m).
fn ranger_in_si() -> String {
    let text = std::fs::read_to_string(root().join("specs/ranger_final.toml")).unwrap();
    let mut value: toml::Value = toml::from_str(&text).unwrap();
    let table = value.as_table_mut().unwrap();
    table.remove("reference");
    let scale = |entries: &mut toml::Value, key: &str, factor: f64| {
        for entry in entries.as_array_mut().unwrap() {
            let entry = entry.as_table_mut().unwrap();
            let v = entry[key].as_float().unwrap() * factor;
            entry.insert(key.into(), v.into());
        }
    };
    scale(&mut table["joints"], "station", 0.0254);
    scale(&mut table["joints"], "inertia", N_M_PER_IN_LB / 386.0);
    scale(&mut table["springs"], "k", N_M_PER_IN_LB);
    scale(&mut table["sensors"], "radius", 0.0254);
    let mut units = toml::Table::new();
    units.insert("station".into(), "m".into());
    units.insert("inertia".into(), "kg*m^2".into());
    units.insert("stiffness".into(), "N*m/rad".into());
    units.insert("g".into(), (386.0 * 0.0254).into());
    table.insert("units".into(), units.into());
    toml::to_string(&value).unwrap()
}

/// A CSV file's header and columns.
fn read_csv(path: &Path) -> (Vec<String>, Vec<Vec<f64>>) {
    let text = std::fs::read_to_string(path).unwrap();
    let mut lines = text.lines();
    let header: Vec<String> = lines.next().unwrap().split(',').map(String::from).collect();
    let mut columns = vec![Vec::new(); header.len()];
    for line in lines {
        for (c, cell) in line.split(',').enumerate() {
            columns[c].push(cell.parse().unwrap_or(f64::NAN));
        }
    }
    (header, columns)
}

fn column<'a>(csv: &'a (Vec<String>, Vec<Vec<f64>>), name: &str) -> &'a [f64] {
    let at = csv.0.iter().position(|h| h == name);
    &csv.1[at.unwrap_or_else(|| panic!("no column {name} in {:?}", csv.0))]
}

/// `si` = `ip` × `factor`, sample by sample, to 1e-6 of the largest value.
fn assert_scaled(si: &[f64], ip: &[f64], factor: f64, what: &str) {
    assert_eq!(si.len(), ip.len(), "{what}");
    let peak = ip.iter().fold(0.0f64, |a, v| a.max(v.abs())) * factor;
    assert!(peak > 0.0, "{what}");
    for (n, (s, i)) in si.iter().zip(ip).enumerate() {
        assert!(
            (s - i * factor).abs() <= 1e-6 * peak,
            "{what}[{n}]: {s} against {} (in·lb {i})",
            i * factor
        );
    }
}

#[test]
fn an_si_spec_gives_n_m_names_and_values_in_every_output() {
    let dir = common::scratch("si", "chain");
    let si_spec = dir.join("ranger_si.toml");
    std::fs::write(&si_spec, ranger_in_si()).unwrap();
    let spec = |si: bool| {
        if si {
            si_spec.to_str().unwrap().to_string()
        } else {
            "specs/ranger_final.toml".to_string()
        }
    };
    for si in [false, true] {
        let tag = if si { "si" } else { "ip" };
        let out = dir.join(tag);
        std::fs::create_dir_all(&out).unwrap();
        let csv = out.join("torque.csv");
        let record = "flight_data/ranger_vi.mcap";
        beco(&[
            "deconvolve",
            record,
            "--spec",
            &spec(si),
            "--out",
            csv.to_str().unwrap(),
        ]);
        // simulate takes deconvolve's CSV as it is (its torque acts, not its band).
        beco(&[
            "simulate",
            &spec(si),
            "--input",
            "gimbal_block",
            "--force",
            csv.to_str().unwrap(),
            "--output",
            "adapter_accelerometers",
            "--out",
            out.join("simulated.csv").to_str().unwrap(),
        ]);
        let qualify = out.join("qualify");
        let qualify = qualify.to_str().unwrap();
        beco(&[
            "qualify",
            "--spec",
            &spec(si),
            "--plots",
            "none",
            "--out",
            qualify,
        ]);
        let batch = out.join("batch");
        let (_, console) = beco(&[
            "batch",
            record,
            "--spec",
            &spec(si),
            "--out",
            batch.to_str().unwrap(),
        ]);
        let unit = if si { "N·m" } else { "in·lb" };
        assert!(console.contains(&format!(" {unit}, λ")), "{console}");
        let (identified, _) = beco(&["identify", record, "--spec", &spec(si)]);
        let after = identified
            .split("torque after the forcing: RMS ")
            .nth(1)
            .unwrap_or_else(|| panic!("{identified}"));
        assert!(
            after.contains(&format!(" {unit} against its 1σ band")),
            "{identified}"
        );
    }
    let (ip, si) = (dir.join("ip"), dir.join("si"));

    // deconvolve's CSV.
    let (a, b) = (
        read_csv(&ip.join("torque.csv")),
        read_csv(&si.join("torque.csv")),
    );
    for stem in ["", "std_", "lo_", "hi_"] {
        let (name_ip, name_si) = (
            format!("torque_41_{stem}in_lb"),
            format!("torque_41_{stem}n_m"),
        );
        assert_scaled(
            column(&b, &name_si),
            column(&a, &name_ip),
            N_M_PER_IN_LB,
            &name_si,
        );
    }
    assert!(!b.0.iter().any(|h| h.contains("in_lb")), "{:?}", b.0);
    // The N·m torque on the SI model moves joint 43 as the in·lb one the inch-pound model.
    let (a, b) = (
        read_csv(&ip.join("simulated.csv")),
        read_csv(&si.join("simulated.csv")),
    );
    assert_eq!(a.0, b.0);
    let accel = a.0.iter().find(|h| h.contains("ddot")).unwrap();
    assert_scaled(column(&b, accel), column(&a, accel), 1.0, accel);

    // qualify's flight CSV, MCAP, summary.json and report.
    let flight = |dir: &Path| read_csv(&dir.join("qualify/flights/ranger_vi.csv"));
    let (a, b) = (flight(&ip), flight(&si));
    assert_scaled(
        column(&b, "torque_41_n_m"),
        column(&a, "torque_41_in_lb"),
        N_M_PER_IN_LB,
        "flight torque",
    );
    assert_scaled(
        column(&b, "truth_torque_41_n_m"),
        column(&a, "truth_torque_41_in_lb"),
        N_M_PER_IN_LB,
        "truth",
    );
    // The target (Surveyor, inch-pound) sees the same torque: the same response.
    assert_scaled(
        column(&b, "target_theta16_ddot_rad_s2"),
        column(&a, "target_theta16_ddot_rad_s2"),
        1.0,
        "target θ̈",
    );
    assert!(
        !b.0.iter()
            .any(|h| h.starts_with("torque") && h.contains("in_lb")),
        "{:?}",
        b.0
    );
    let mcap = std::fs::read(si.join("qualify/flights/ranger_vi.mcap")).unwrap();
    let has = |topic: &str| mcap.windows(topic.len()).any(|w| w == topic.as_bytes());
    assert!(has("/derived/torque_41_n_m") && !has("/derived/torque_41_in_lb"));
    let summary = |dir: &Path| -> serde_json::Value {
        serde_json::from_str(&std::fs::read_to_string(dir.join("qualify/summary.json")).unwrap())
            .unwrap()
    };
    let (a, b) = (summary(&ip), summary(&si));
    let find = |v: &serde_json::Value, key: &str| -> f64 {
        fn walk<'v>(v: &'v serde_json::Value, key: &str) -> Option<&'v serde_json::Value> {
            match v {
                serde_json::Value::Object(map) => map
                    .get(key)
                    .or_else(|| map.values().find_map(|v| walk(v, key))),
                serde_json::Value::Array(items) => items.iter().find_map(|v| walk(v, key)),
                _ => None,
            }
        }
        walk(v, key)
            .and_then(|v| v.as_f64())
            .unwrap_or_else(|| panic!("no {key}"))
    };
    for stem in ["torque_peak", "torque_std"] {
        let (i, s) = (
            find(&a, &format!("{stem}_in_lb")),
            find(&b, &format!("{stem}_n_m")),
        );
        assert!(
            (s - i * N_M_PER_IN_LB).abs() <= 1e-6 * s.abs(),
            "{stem}: {s} against {i}"
        );
    }
    let report = std::fs::read_to_string(si.join("qualify/report.md")).unwrap();
    assert!(report.contains("torque peak, signed (N·m)"), "{report}");

    // batch's torque.csv.
    let torque = |dir: &Path| read_csv(&dir.join("batch/records/ranger_vi.mcap/torque.csv"));
    let (a, b) = (torque(&ip), torque(&si));
    assert_scaled(
        column(&b, "torque_41_n_m"),
        column(&a, "torque_41_in_lb"),
        N_M_PER_IN_LB,
        "batch torque",
    );

    // batch's summary.json and summary.csv.
    let batch_summary = |dir: &Path| -> serde_json::Value {
        serde_json::from_str(&std::fs::read_to_string(dir.join("batch/summary.json")).unwrap())
            .unwrap()
    };
    let (a, b) = (batch_summary(&ip), batch_summary(&si));
    let (a_csv, b_csv) = (
        read_csv(&ip.join("batch/summary.csv")),
        read_csv(&si.join("batch/summary.csv")),
    );
    for stem in ["torque_peak", "torque_std"] {
        let (i, s) = (
            a["records"][0][format!("{stem}_in_lb")].as_f64().unwrap(),
            b["records"][0][format!("{stem}_n_m")].as_f64().unwrap(),
        );
        assert!(
            (s - i * N_M_PER_IN_LB).abs() <= 1e-6 * s.abs(),
            "batch {stem}: {s} against {i}"
        );
        assert_scaled(column(&b_csv, &format!("{stem}_n_m")), &[s], 1.0, stem);
        assert_scaled(column(&a_csv, &format!("{stem}_in_lb")), &[i], 1.0, stem);
    }
    assert!(
        !b_csv.0.iter().any(|h| h.contains("in_lb")),
        "{:?}",
        b_csv.0
    );
    assert_eq!(b["units"], "Si");
    // The model check's torque after the forcing, in the records' rows.
    let (i, s) = (
        &a["records"][0]["model_check"]["torque_after_forcing"],
        &b["records"][0]["model_check"]["torque_after_forcing"],
    );
    for stem in ["rms", "std"] {
        let (i, s) = (
            i[format!("{stem}_in_lb")].as_f64().unwrap(),
            s[format!("{stem}_n_m")].as_f64().unwrap(),
        );
        assert!(
            (s - i * N_M_PER_IN_LB).abs() <= 1e-6 * s.abs(),
            "torque after the forcing, {stem}: {s} against {i}"
        );
    }
    assert!(s.get("rms_in_lb").is_none(), "{s}");

    // A record folder written when every torque was `_in_lb` (values in N·m) is up to
    // date, and the summary names its values in N·m.
    let record_json = si.join("batch/records/ranger_vi.mcap/record.json");
    let text = std::fs::read_to_string(&record_json).unwrap();
    let old = text.replace("_n_m\"", "_in_lb\"");
    assert_ne!(old, text);
    std::fs::write(&record_json, old).unwrap();
    let batch = si.join("batch");
    let (_, console) = beco(&[
        "batch",
        "flight_data/ranger_vi.mcap",
        "--spec",
        si_spec.to_str().unwrap(),
        "--out",
        batch.to_str().unwrap(),
    ]);
    assert!(console.contains("up to date (ok)"), "{console}");
    assert_eq!(batch_summary(&si), b);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn synth_on_an_si_spec_labels_its_truth_in_n_m_and_qualify_reads_it_so() {
    let dir = common::scratch("si", "synth");
    let si_spec = dir.join("ranger_si.toml");
    std::fs::write(&si_spec, ranger_in_si()).unwrap();
    let si_spec = si_spec.to_str().unwrap();
    let path = |name: &str| dir.join(name).to_str().unwrap().to_string();
    for (spec, tag) in [("specs/ranger_final.toml", "ip"), (si_spec, "si")] {
        for extension in ["csv", "mcap"] {
            let out = path(&format!("{tag}.{extension}"));
            let (_, console) = beco(&["synth", spec, "--seed", "6", "--out", &out]);
            let unit = if tag == "si" { "N·m" } else { "in·lb" };
            assert!(
                console.contains(&format!(" {unit}, pulsation")),
                "{console}"
            );
        }
        let qualify = path(&format!("qualify_{tag}"));
        let record = path(&format!("{tag}.csv"));
        beco(&[
            "qualify",
            &record,
            "--spec",
            spec,
            "--envelope",
            "max",
            "--plots",
            "none",
            "--out",
            &qualify,
        ]);
    }
    // The same physical flight: the truth × 0.1129848 under an N·m name, the
    // accelerometers as they were (to a converter step: the SI model's modes differ at
    // round-off, and 12 bits of 0.25 g are 1.2e-4 g).
    let (ip, si) = (read_csv(&dir.join("ip.csv")), read_csv(&dir.join("si.csv")));
    assert_scaled(
        column(&si, "truth_torque_n_m"),
        column(&ip, "truth_torque_in_lb"),
        N_M_PER_IN_LB,
        "synth truth",
    );
    assert!(!si.0.iter().any(|h| h.contains("in_lb")), "{:?}", si.0);
    let step_g = 0.25 / 2048.0;
    for channel in ["ch11", "ch12"] {
        for (s, i) in column(&si, channel).iter().zip(column(&ip, channel)) {
            assert!((s - i).abs() <= 1.01 * step_g, "{channel}: {s} against {i}");
        }
    }
    let output = common::beco(&["replay", &path("si.mcap"), "--format", "json"]);
    let summary: serde_json::Value = serde_json::from_slice(&output.stdout).unwrap();
    let truth = summary["channels"]
        .as_array()
        .unwrap()
        .iter()
        .find(|c| c["name"] == "/truth/torque");
    assert_eq!(
        truth.map(|c| c["unit"].clone()),
        Some("N*m".into()),
        "{summary}"
    );
    // qualify reads the N·m truth as N·m: the recovered torque's error against it is
    // the inch-pound run's (not 1 − 0.113 of the truth off).
    let flight = |tag: &str| read_csv(&dir.join(format!("qualify_{tag}/flights/{tag}.csv")));
    let (a, b) = (flight("ip"), flight("si"));
    assert_scaled(
        column(&b, "truth_torque_41_n_m"),
        column(&a, "truth_torque_41_in_lb"),
        N_M_PER_IN_LB,
        "qualify's truth",
    );
    let error = |tag: &str| -> f64 {
        let text =
            std::fs::read_to_string(dir.join(format!("qualify_{tag}/summary.json"))).unwrap();
        let summary: serde_json::Value = serde_json::from_str(&text).unwrap();
        summary["flights"][0]["truth"]["torque_relative_error"]
            .as_f64()
            .unwrap()
    };
    let (a, b) = (error("ip"), error("si"));
    assert!(a < 0.5 && (a - b).abs() <= 1e-3 * a, "in·lb {a}, SI {b}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn simulate_refuses_a_force_column_in_the_other_unit_system() {
    let dir = common::scratch("si", "force-units");
    let si_spec = dir.join("ranger_si.toml");
    std::fs::write(&si_spec, ranger_in_si()).unwrap();
    let history = |name: &str| {
        let path = dir.join(format!("{name}.csv"));
        std::fs::write(&path, format!("time_s,{name}\n0,0\n0.001,100\n0.002,100\n")).unwrap();
        path.to_str().unwrap().to_string()
    };
    let (n_m, in_lb, plain) = (
        history("torque_41_n_m"),
        history("torque_41_in_lb"),
        history("t"),
    );
    let simulate = |spec: &str, force: &str| {
        common::beco(&[
            "simulate", spec, "--input", "41", "--force", force, "--output", "43",
        ])
    };
    let si_spec = si_spec.to_str().unwrap();
    for (spec, force, column, unit) in [
        ("specs/ranger_final.toml", &n_m, "torque_41_n_m", "N*m"),
        (si_spec, &in_lb, "torque_41_in_lb", "in*lb"),
    ] {
        let output = simulate(spec, force);
        let stderr = String::from_utf8_lossy(&output.stderr);
        assert_eq!(output.status.code(), Some(3), "{stderr}");
        assert!(
            stderr.contains(force.as_str()) && stderr.contains(&format!("`{column}` is in {unit}")),
            "{stderr}"
        );
    }
    // A column in the spec's unit, or one whose name states none, acts as before.
    for (spec, force) in [
        ("specs/ranger_final.toml", &in_lb),
        (si_spec, &n_m),
        (si_spec, &plain),
    ] {
        let output = simulate(spec, force);
        assert!(
            output.status.success(),
            "{}",
            String::from_utf8_lossy(&output.stderr)
        );
    }
    let _ = std::fs::remove_dir_all(&dir);
}
