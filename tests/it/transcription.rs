//! Independent check of the hand-transcribed model specs against TM 33-277.
//!
//! This test deliberately uses no `beco` API: it reads `specs/ranger_final.toml` and
//! `specs/surveyor_final.toml` as plain TOML and checks them
//!
//! 1. against counts and totals computed once from the memorandum's Appendix A and C
//!    tables and written here as constants, and
//! 2. when the memorandum text is available (`../shared/seed/TM-33-277.txt` relative to
//!    the crate, or `$BECO_SHARED_DIR/seed/TM-33-277.txt`), against every number of
//!    Tables, C-1, C-2, C-3 and Tables 4 and 7, parsed out of the text.
//!    Without the text that part says SKIPPED and passes, unless `CI` or
//!    `BECO_SHARED_DIR` is set (then it fails).

use std::collections::{BTreeMap, BTreeSet};
use std::path::PathBuf;

use toml::Value;

/// Relative tolerance for "exact" comparisons: the spec writes the printed decimal digits,
/// so both sides parse to the same `f64`; 1e-12 only absorbs nothing but representation.
const EXACT_REL: f64 = 1e-12;

// ---------------------------------------------------------------------------------------
// Totals computed once (exact decimal arithmetic) from the memorandum's tables.
// Ranger: Tables A-1 (stations), A-2 (inertias), A-3 (spring constants).
// Surveyor: Tables C-1, C-2, C-3.
// ---------------------------------------------------------------------------------------

const RANGER_JOINTS: usize = 47;
const RANGER_SPRINGS: usize = 46;
/// Sum of the 47 stations of Table A-1, in.
const RANGER_STATION_SUM: f64 = 34_035.6;
/// Sum of the 47 inertias of Table A-2, lb·in².
const RANGER_INERTIA_SUM: f64 = 41_073_364.0;
/// Sum of the 46 spring constants of Table A-3, in·lb/rad.
const RANGER_K_SUM: f64 = 359_241_100_000.0;

const SURVEYOR_JOINTS: usize = 66;
const SURVEYOR_SPRINGS: usize = 65;
/// Sum of the 66 stations of Table C-1, in.
const SURVEYOR_STATION_SUM: f64 = 38_203.5;
/// Sum of the 66 inertias of Table C-2, lb·in².
const SURVEYOR_INERTIA_SUM: f64 = 71_307_532.55;
/// Sum of the 65 spring constants of Table C-3, in·lb/rad.
const SURVEYOR_K_SUM: f64 = 561_111_913_326.8;

/// Tolerances on the sums: relative, well below one unit in the last printed digit of
/// the smallest-magnitude entry that matters, and far above f64 summation error.
const STATION_SUM_TOL_IN: f64 = 1e-6;
const INERTIA_SUM_REL_TOL: f64 = 1e-12;
const K_SUM_REL_TOL: f64 = 1e-12;

// ---------------------------------------------------------------------------------------
// Reading the specs as plain TOML
// ---------------------------------------------------------------------------------------

fn manifest_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn load_spec(file: &str) -> Value {
    let path = manifest_dir().join("specs").join(file);
    let text = std::fs::read_to_string(&path)
        .unwrap_or_else(|e| panic!("cannot read {}: {e}", path.display()));
    toml::from_str::<Value>(&text)
        .unwrap_or_else(|e| panic!("{} is not valid TOML: {e}", path.display()))
}

fn num(v: &Value, what: &str) -> f64 {
    match v {
        Value::Float(x) => *x,
        Value::Integer(i) => *i as f64,
        other => panic!("{what}: expected a number, found {other:?}"),
    }
}

fn int(v: &Value, what: &str) -> i64 {
    v.as_integer()
        .unwrap_or_else(|| panic!("{what}: expected an integer, found {v:?}"))
}

fn get<'a>(v: &'a Value, key: &str, what: &str) -> &'a Value {
    v.get(key)
        .unwrap_or_else(|| panic!("{what}: missing key `{key}`"))
}

fn array<'a>(v: &'a Value, key: &str, what: &str) -> &'a [Value] {
    get(v, key, what)
        .as_array()
        .unwrap_or_else(|| panic!("{what}: `{key}` is not an array"))
        .as_slice()
}

#[derive(Debug, Clone, Copy)]
struct Joint {
    id: i64,
    station: f64,
    inertia: f64,
}

#[derive(Debug, Clone, Copy)]
struct Spring {
    a: i64,
    b: i64,
    k: f64,
}

fn joints(spec: &Value) -> Vec<Joint> {
    array(spec, "joints", "spec")
        .iter()
        .enumerate()
        .map(|(i, j)| {
            let what = format!("joints[{i}]");
            Joint {
                id: int(get(j, "id", &what), &what),
                station: num(get(j, "station", &what), &what),
                inertia: num(get(j, "inertia", &what), &what),
            }
        })
        .collect()
}

fn springs(spec: &Value) -> Vec<Spring> {
    array(spec, "springs", "spec")
        .iter()
        .enumerate()
        .map(|(i, s)| {
            let what = format!("springs[{i}]");
            let between = array(s, "between", &what);
            assert_eq!(between.len(), 2, "{what}: `between` must name two joints");
            Spring {
                a: int(&between[0], &what),
                b: int(&between[1], &what),
                k: num(get(s, "k", &what), &what),
            }
        })
        .collect()
}

fn rel_close(a: f64, b: f64, rel: f64) -> bool {
    (a - b).abs() <= rel * a.abs().max(b.abs())
}

/// Counts, ids 1..N in order, spring end points, points, and sums against the constants.
fn check_structure(
    file: &str,
    n_joints: usize,
    n_springs: usize,
    station_sum: f64,
    inertia_sum: f64,
    k_sum: f64,
) -> Value {
    let spec = load_spec(file);
    let js = joints(&spec);
    let ss = springs(&spec);
    assert_eq!(js.len(), n_joints, "{file}: number of joints");
    assert_eq!(ss.len(), n_springs, "{file}: number of springs");
    for (i, j) in js.iter().enumerate() {
        assert_eq!(
            j.id,
            i as i64 + 1,
            "{file}: joints must be listed with ids 1..{n_joints} in order; entry {i} has id {}",
            j.id
        );
        assert!(
            j.inertia.is_finite() && j.inertia > 0.0,
            "{file}: joint {} inertia {} must be positive",
            j.id,
            j.inertia
        );
        assert!(j.station.is_finite(), "{file}: joint {} station", j.id);
    }
    let ids: BTreeSet<i64> = js.iter().map(|j| j.id).collect();
    let mut pairs = BTreeSet::new();
    let mut touched = BTreeSet::new();
    for s in &ss {
        assert!(
            ids.contains(&s.a) && ids.contains(&s.b) && s.a != s.b,
            "{file}: spring {}-{} must join two distinct existing joints",
            s.a,
            s.b
        );
        assert!(
            pairs.insert((s.a.min(s.b), s.a.max(s.b))),
            "{file}: spring {}-{} is listed twice",
            s.a,
            s.b
        );
        assert!(
            s.k.is_finite() && s.k > 0.0,
            "{file}: spring {}-{} k = {} must be positive",
            s.a,
            s.b,
            s.k
        );
        touched.insert(s.a);
        touched.insert(s.b);
    }
    assert_eq!(touched, ids, "{file}: every joint must have a spring");
    // A tree: N joints, N - 1 springs, all connected (checked by a union-find).
    let mut parent: BTreeMap<i64, i64> = ids.iter().map(|&i| (i, i)).collect();
    fn find(p: &mut BTreeMap<i64, i64>, x: i64) -> i64 {
        let mut r = x;
        while p[&r] != r {
            r = p[&r];
        }
        p.insert(x, r);
        r
    }
    for s in &ss {
        let (ra, rb) = (find(&mut parent, s.a), find(&mut parent, s.b));
        parent.insert(ra, rb);
    }
    let roots: BTreeSet<i64> = ids.iter().map(|&i| find(&mut parent, i)).collect();
    assert_eq!(roots.len(), 1, "{file}: the model must be connected");

    let st: f64 = js.iter().map(|j| j.station).sum();
    let inn: f64 = js.iter().map(|j| j.inertia).sum();
    let k: f64 = ss.iter().map(|s| s.k).sum();
    assert!(
        (st - station_sum).abs() <= STATION_SUM_TOL_IN,
        "{file}: sum of stations {st} != {station_sum} (memorandum)"
    );
    assert!(
        rel_close(inn, inertia_sum, INERTIA_SUM_REL_TOL),
        "{file}: sum of inertias {inn} != {inertia_sum} (memorandum)"
    );
    assert!(
        rel_close(k, k_sum, K_SUM_REL_TOL),
        "{file}: sum of spring constants {k} != {k_sum} (memorandum)"
    );

    // Units as the memorandum's.
    let units = get(&spec, "units", file);
    assert_eq!(units.get("station").and_then(Value::as_str), Some("in"));
    assert_eq!(
        units.get("inertia").and_then(Value::as_str),
        Some("lb*in^2")
    );
    assert_eq!(
        units.get("stiffness").and_then(Value::as_str),
        Some("in*lb/rad")
    );
    assert_eq!(num(get(units, "g", file), "units.g"), 386.0);

    // Named points refer to existing joints.
    if let Some(points) = spec.get("points").and_then(Value::as_table) {
        for (name, v) in points {
            let id = int(v, &format!("points.{name}"));
            assert!(
                ids.contains(&id),
                "{file}: point `{name}` = {id} is not a joint"
            );
        }
    }
    // Reference rows refer to existing joints and have one shape entry per joint.
    let reference = get(&spec, "reference", file);
    let rj = array(reference, "joints", "reference");
    for j in rj {
        assert!(
            ids.contains(&int(j, "reference.joints")),
            "{file}: reference joint {j}"
        );
    }
    for (i, m) in array(reference, "modes", "reference").iter().enumerate() {
        assert_eq!(
            array(m, "shape", "reference.modes").len(),
            rj.len(),
            "{file}: reference.modes[{i}].shape length"
        );
    }
    spec
}

fn point(spec: &Value, name: &str) -> i64 {
    int(
        get(get(spec, "points", "spec"), name, "points"),
        &format!("points.{name}"),
    )
}

#[test]
fn ranger_counts_and_totals() {
    let spec = check_structure(
        "ranger_final.toml",
        RANGER_JOINTS,
        RANGER_SPRINGS,
        RANGER_STATION_SUM,
        RANGER_INERTIA_SUM,
        RANGER_K_SUM,
    );
    assert_eq!(point(&spec, "gimbal_block"), 41);
    assert_eq!(point(&spec, "adapter_accelerometers"), 43);
    assert_eq!(point(&spec, "separation_plane"), 44);
    assert_eq!(point(&spec, "spacecraft"), 45);
    assert_eq!(point(&spec, "agena_adapter_base"), 5);

    // Section II-A-4: theta''_43 = (g/d)(a12 + (3.5/4.4) a11), d = 60.5 in, written as
    // the mean over two sensors of polarity * ratio * g * a / radius.
    let sensors = array(&spec, "sensors", "ranger spec");
    assert_eq!(sensors.len(), 2, "ranger: two sensors");
    let g = 386.0;
    let expect = [
        ("ch12", "/accel/ch12", 1.0, 6.4),
        ("ch11", "/accel/ch11", 3.5 / 4.4, 5.1),
    ];
    for (s, (name, topic, ratio, coeff)) in sensors.iter().zip(expect) {
        assert_eq!(s.get("name").and_then(Value::as_str), Some(name));
        assert_eq!(s.get("topic").and_then(Value::as_str), Some(topic));
        assert_eq!(int(get(s, "joint", name), name), 43);
        let radius = num(get(s, "radius", name), name);
        assert_eq!(radius, 30.25, "{name}: radius = d/2 = 60.5/2");
        let r = num(get(s, "ratio", name), name);
        assert!((r - ratio).abs() < 1e-6, "{name}: ratio {r} vs {ratio}");
        assert_eq!(num(get(s, "polarity", name), name), 1.0);
        // Mean over the two sensors: 0.5 * g * ratio / radius; the memo rounds to 6.4 / 5.1.
        let c = 0.5 * g * r / radius;
        assert!(
            (c - coeff).abs() < 0.05,
            "{name}: coefficient {c} vs memorandum's {coeff}"
        );
    }

    let reference = get(&spec, "reference", "ranger");
    assert_eq!(
        array(reference, "joints", "reference")
            .iter()
            .map(|v| int(v, "joint"))
            .collect::<Vec<_>>(),
        vec![43, 41]
    );
    assert_eq!(array(reference, "modes", "reference").len(), 8);
}

#[test]
fn surveyor_counts_and_totals() {
    let spec = check_structure(
        "surveyor_final.toml",
        SURVEYOR_JOINTS,
        SURVEYOR_SPRINGS,
        SURVEYOR_STATION_SUM,
        SURVEYOR_INERTIA_SUM,
        SURVEYOR_K_SUM,
    );
    assert_eq!(point(&spec, "gimbal_block"), 52);
    assert_eq!(point(&spec, "field_joint"), 16);
    assert_eq!(point(&spec, "centaur_engine_mount"), 63);
    assert!(spec.get("sensors").is_none(), "surveyor has no sensors");
    let reference = get(&spec, "reference", "surveyor");
    assert_eq!(
        array(reference, "joints", "reference")
            .iter()
            .map(|v| int(v, "joint"))
            .collect::<Vec<_>>(),
        vec![16, 52]
    );
    let modes = array(reference, "modes", "reference");
    assert_eq!(modes.len(), 23);
    // The one misprint: Table 7 prints 13.58 for the sixth mode, 23.58 is meant.
    let misprints: Vec<(f64, f64)> = modes
        .iter()
        .filter_map(|m| {
            m.get("printed_hz").map(|p| {
                (
                    num(p, "printed_hz"),
                    num(get(m, "frequency_hz", "mode"), "f"),
                )
            })
        })
        .collect();
    assert_eq!(misprints, vec![(13.58, 23.58)]);
    // Frequencies (corrected) are ascending.
    let f: Vec<f64> = modes
        .iter()
        .map(|m| num(get(m, "frequency_hz", "mode"), "frequency_hz"))
        .collect();
    assert!(f.windows(2).all(|w| w[0] < w[1]), "ascending: {f:?}");
}

// ---------------------------------------------------------------------------------------
// The strong check: parse the memorandum's tables out of its text
// ---------------------------------------------------------------------------------------

fn read_memo() -> Option<String> {
    let path = crate::common::shared_file("seed/TM-33-277.txt")?;
    Some(std::fs::read_to_string(&path).unwrap())
}

/// Parses a Fortran E-format number as printed in the appendix: `0.11955E 06`,
/// `-0.3500E 02`, `0.0000E 00` (the exponent may be separated by a blank).
fn fortran(s: &str) -> Option<f64> {
    let s: String = s.chars().filter(|c| !c.is_whitespace()).collect();
    let (mant, exp) = match s.find(['E', 'e']) {
        Some(i) => (&s[..i], &s[i + 1..]),
        None => (s.as_str(), "0"),
    };
    mant.parse::<f64>().ok()?;
    let exp: i32 = exp.parse().ok()?;
    // Parse the printed decimal digits so that the result is the correctly rounded value
    // of the printed number, as a TOML parser gives for `0.11955e6`.
    format!("{mant}e{exp}").parse().ok()
}

/// Splits a data line into tokens, re-joining a Fortran exponent that was printed
/// after a blank (`0.7800E 09` is one token).
fn tokens(line: &str) -> Vec<String> {
    let mut out: Vec<String> = Vec::new();
    for t in line.split_whitespace() {
        match out.last_mut() {
            Some(last) if last.ends_with(['E', 'e']) => last.push_str(t),
            _ => out.push(t.to_string()),
        }
    }
    out
}

/// Index of the line that starts (after trimming and markdown emphasis) with `heading`.
fn heading_line(lines: &[&str], heading: &str) -> usize {
    let hits: Vec<usize> = lines
        .iter()
        .enumerate()
        .filter(|(_, l)| l.trim().trim_start_matches('*').starts_with(heading))
        .map(|(i, _)| i)
        .collect();
    assert_eq!(
        hits.len(),
        1,
        "memorandum: expected exactly one heading `{heading}`, found lines {hits:?}"
    );
    hits[0]
}

/// Data rows of an appendix table: after the heading, consecutive lines made of
/// `ncols - 1` integers and one E-format number. Stops at the first other line after
/// the rows have begun.
fn appendix_table(lines: &[&str], heading: &str, ncols: usize) -> Vec<(Vec<i64>, f64)> {
    let start = heading_line(lines, heading);
    let mut rows = Vec::new();
    for line in &lines[start + 1..] {
        let t = tokens(line);
        let parsed = (t.len() == ncols)
            .then(|| {
                let ints: Option<Vec<i64>> =
                    t[..ncols - 1].iter().map(|s| s.parse().ok()).collect();
                Some((ints?, fortran(&t[ncols - 1])?))
            })
            .flatten();
        match parsed {
            Some(row) => rows.push(row),
            None if rows.is_empty() => continue,
            None => break,
        }
    }
    assert!(!rows.is_empty(), "memorandum: no rows under `{heading}`");
    rows
}

/// `$-0.12516 \times 10^{-2}$` -> -0.12516e-2 (correctly rounded from the decimal text).
fn latex_number(s: &str) -> Option<f64> {
    let s = s.trim().trim_matches('$').trim();
    match s.split_once("\\times") {
        Some((mant, pow)) => {
            let pow = pow.trim();
            let exp = pow.strip_prefix("10^")?.trim_matches(['{', '}']).trim();
            let exp: i32 = exp.parse().ok()?;
            format!("{}e{}", mant.trim(), exp).parse().ok()
        }
        None => s.parse().ok(),
    }
}

struct ModalTable {
    /// Joint numbers named in the column headings, in column order.
    joints: Vec<i64>,
    /// (frequency as printed, shape at `joints`).
    rows: Vec<(f64, Vec<f64>)>,
}

/// Rows of a modal table (Tables 4 and 7): `f<TAB>$φ_a$<TAB>$φ_b$`.
fn modal_table(lines: &[&str], heading: &str) -> ModalTable {
    let start = heading_line(lines, heading);
    let mut joints = Vec::new();
    let mut rows = Vec::new();
    for line in &lines[start + 1..] {
        let cols: Vec<&str> = line.split('\t').map(str::trim).collect();
        if rows.is_empty() && joints.is_empty() && line.contains("Joint ") {
            // Column headings: "... Joint 43 adapter accelerometers ... Joint 41 ...".
            joints = line
                .split("Joint ")
                .skip(1)
                .filter_map(|s| {
                    s.split(|c: char| !c.is_ascii_digit())
                        .next()
                        .and_then(|d| d.parse().ok())
                })
                .collect();
            continue;
        }
        let parsed = (cols.len() >= 2)
            .then(|| {
                let f: f64 = cols[0].parse().ok()?;
                let shape: Option<Vec<f64>> = cols[1..].iter().map(|c| latex_number(c)).collect();
                Some((f, shape?))
            })
            .flatten();
        match parsed {
            Some(row) => rows.push(row),
            None if rows.is_empty() => continue,
            None => break,
        }
    }
    assert!(!rows.is_empty(), "memorandum: no rows under `{heading}`");
    ModalTable { joints, rows }
}

fn compare_model(memo: &str, file: &str, appendix: char) {
    let lines: Vec<&str> = memo.lines().collect();
    let stations = appendix_table(&lines, &format!("Table {appendix}-1."), 2);
    let inertias = appendix_table(&lines, &format!("Table {appendix}-2."), 2);
    let table_springs = appendix_table(&lines, &format!("Table {appendix}-3."), 3);

    let spec = load_spec(file);
    let js = joints(&spec);
    let ss = springs(&spec);
    let by_id: BTreeMap<i64, Joint> = js.iter().map(|j| (j.id, *j)).collect();
    let mut errors: Vec<String> = Vec::new();

    if stations.len() != js.len() {
        errors.push(format!(
            "Table {appendix}-1 has {} joints, {file} has {}",
            stations.len(),
            js.len()
        ));
    }
    if inertias.len() != js.len() {
        errors.push(format!(
            "Table {appendix}-2 has {} joints, {file} has {}",
            inertias.len(),
            js.len()
        ));
    }
    if table_springs.len() != ss.len() {
        errors.push(format!(
            "Table {appendix}-3 has {} springs, {file} has {}",
            table_springs.len(),
            ss.len()
        ));
    }
    for (ids, station) in &stations {
        match by_id.get(&ids[0]) {
            None => errors.push(format!(
                "joint {}: in Table {appendix}-1, not in {file}",
                ids[0]
            )),
            Some(j) if !rel_close(j.station, *station, EXACT_REL) => errors.push(format!(
                "joint {}: station {} in {file}, {} in Table {appendix}-1",
                j.id, j.station, station
            )),
            Some(_) => {}
        }
    }
    for (ids, inertia) in &inertias {
        match by_id.get(&ids[0]) {
            None => errors.push(format!(
                "joint {}: in Table {appendix}-2, not in {file}",
                ids[0]
            )),
            Some(j) if !rel_close(j.inertia, *inertia, EXACT_REL) => errors.push(format!(
                "joint {}: inertia {} in {file}, {} in Table {appendix}-2",
                j.id, j.inertia, inertia
            )),
            Some(_) => {}
        }
    }
    // Springs in table order, end points as printed.
    for (i, ((ids, k), s)) in table_springs.iter().zip(&ss).enumerate() {
        if (ids[0], ids[1]) != (s.a, s.b) {
            errors.push(format!(
                "spring #{}: {}-{} in {file}, {}-{} in Table {appendix}-3",
                i + 1,
                s.a,
                s.b,
                ids[0],
                ids[1]
            ));
        } else if !rel_close(s.k, *k, EXACT_REL) {
            errors.push(format!(
                "spring {}-{}: k = {} in {file}, {} in Table {appendix}-3",
                s.a, s.b, s.k, k
            ));
        }
    }
    assert!(
        errors.is_empty(),
        "{file} differs from Appendix {appendix}:\n  {}",
        errors.join("\n  ")
    );
}

fn compare_reference(memo: &str, file: &str, table: &str) {
    let lines: Vec<&str> = memo.lines().collect();
    let t = modal_table(&lines, &format!("Table {table}."));
    let spec = load_spec(file);
    let reference = get(&spec, "reference", file);
    let mut errors: Vec<String> = Vec::new();

    let rj: Vec<i64> = array(reference, "joints", "reference")
        .iter()
        .map(|v| int(v, "reference.joints"))
        .collect();
    if rj != t.joints {
        errors.push(format!(
            "reference.joints {rj:?} in {file}, columns {:?} in Table {table}",
            t.joints
        ));
    }
    let modes = array(reference, "modes", "reference");
    if modes.len() != t.rows.len() {
        errors.push(format!(
            "{} reference modes in {file}, {} rows in Table {table}",
            modes.len(),
            t.rows.len()
        ));
    }
    for (i, (m, (f_printed, shape_printed))) in modes.iter().zip(&t.rows).enumerate() {
        let what = format!("reference.modes[{i}]");
        let f = num(get(m, "frequency_hz", &what), &what);
        let printed = m.get("printed_hz").map(|p| num(p, &what));
        let f_spec = printed.unwrap_or(f);
        if !rel_close(f_spec, *f_printed, EXACT_REL) {
            errors.push(format!(
                "Table {table} row {} ({f_printed} Hz): {} {f_spec} in {file}",
                i + 1,
                if printed.is_some() {
                    "printed_hz"
                } else {
                    "frequency_hz"
                }
            ));
        }
        if printed.is_some() && m.get("note").is_none() {
            errors.push(format!(
                "Table {table} row {}: a corrected misprint needs a note",
                i + 1
            ));
        }
        let shape: Vec<f64> = array(m, "shape", &what)
            .iter()
            .map(|v| num(v, &what))
            .collect();
        if shape.len() != shape_printed.len() {
            errors.push(format!(
                "Table {table} row {} ({f_printed} Hz): {} shape entries in {file}, {} printed",
                i + 1,
                shape.len(),
                shape_printed.len()
            ));
            continue;
        }
        for ((a, b), joint) in shape.iter().zip(shape_printed).zip(&t.joints) {
            if !rel_close(*a, *b, EXACT_REL) {
                errors.push(format!(
                    "Table {table} row {} ({f_printed} Hz), phi at joint {joint}: {a:e} in {file}, {b:e} printed",
                    i + 1
                ));
            }
        }
    }
    assert!(
        errors.is_empty(),
        "{file} [reference] differs from Table {table}:\n  {}",
        errors.join("\n  ")
    );
}

#[test]
fn ranger_matches_memorandum_appendix_a() {
    let Some(memo) = read_memo() else { return };
    compare_model(&memo, "ranger_final.toml", 'A');
}

#[test]
fn ranger_reference_matches_memorandum_table_4() {
    let Some(memo) = read_memo() else { return };
    compare_reference(&memo, "ranger_final.toml", "4");
}

#[test]
fn surveyor_matches_memorandum_appendix_c() {
    let Some(memo) = read_memo() else { return };
    compare_model(&memo, "surveyor_final.toml", 'C');
}

#[test]
fn surveyor_reference_matches_memorandum_table_7() {
    let Some(memo) = read_memo() else { return };
    compare_reference(&memo, "surveyor_final.toml", "7");
}

/// The memorandum's own totals agree with the constants above (so the constants are
/// not merely copied from the specs).
#[test]
fn memorandum_totals_match_constants() {
    let Some(memo) = read_memo() else { return };
    let lines: Vec<&str> = memo.lines().collect();
    let cases = [
        (
            'A',
            RANGER_STATION_SUM,
            RANGER_INERTIA_SUM,
            RANGER_K_SUM,
            RANGER_JOINTS,
            RANGER_SPRINGS,
        ),
        (
            'C',
            SURVEYOR_STATION_SUM,
            SURVEYOR_INERTIA_SUM,
            SURVEYOR_K_SUM,
            SURVEYOR_JOINTS,
            SURVEYOR_SPRINGS,
        ),
    ];
    for (app, st, inn, k, nj, ns) in cases {
        let a1 = appendix_table(&lines, &format!("Table {app}-1."), 2);
        let a2 = appendix_table(&lines, &format!("Table {app}-2."), 2);
        let a3 = appendix_table(&lines, &format!("Table {app}-3."), 3);
        assert_eq!(
            (a1.len(), a2.len(), a3.len()),
            (nj, nj, ns),
            "Appendix {app} counts"
        );
        let ids: Vec<i64> = a1.iter().map(|(i, _)| i[0]).collect();
        assert_eq!(
            ids,
            (1..=nj as i64).collect::<Vec<_>>(),
            "Table {app}-1 ids"
        );
        let ids: Vec<i64> = a2.iter().map(|(i, _)| i[0]).collect();
        assert_eq!(
            ids,
            (1..=nj as i64).collect::<Vec<_>>(),
            "Table {app}-2 ids"
        );
        let s1: f64 = a1.iter().map(|r| r.1).sum();
        let s2: f64 = a2.iter().map(|r| r.1).sum();
        let s3: f64 = a3.iter().map(|r| r.1).sum();
        assert!(
            (s1 - st).abs() <= STATION_SUM_TOL_IN,
            "Table {app}-1 sum {s1} vs {st}"
        );
        assert!(
            rel_close(s2, inn, INERTIA_SUM_REL_TOL),
            "Table {app}-2 sum {s2} vs {inn}"
        );
        assert!(
            rel_close(s3, k, K_SUM_REL_TOL),
            "Table {app}-3 sum {s3} vs {k}"
        );
    }
}

#[test]
fn fortran_and_latex_number_parsing() {
    assert_eq!(fortran("0.11955E 06"), Some(0.11955e6));
    assert_eq!(fortran("0.1043E 04"), Some(0.1043e4));
    assert_eq!(fortran("-0.3500E 02"), Some(-35.0));
    assert_eq!(fortran("0.0000E 00"), Some(0.0));
    assert_eq!(fortran("0.7800E09"), Some(0.78e9));
    assert_eq!(fortran("0.85180E 03"), Some(851.8));
    assert_eq!(fortran("x"), None);
    assert_eq!(tokens("1\t2\t0.7800E 09"), vec!["1", "2", "0.7800E09"]);
    assert_eq!(
        latex_number("$-0.12516 \\times 10^{-2}$"),
        Some(-0.12516e-2)
    );
    assert_eq!(latex_number("$0.14149 \\times 10^{-1}$"), Some(0.14149e-1));
}
