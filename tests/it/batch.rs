//! `beco batch`: good and damaged records side by side (the damaged ones fail alone,
//! with their reasons; the good ones equal single-record runs), resume, shards and
//! their merge, manifests with channel maps, a target, exit codes.

use beco::model::{LoadOptions, Model};
use beco::synth::{self, SynthOptions};
use serde_json::Value;
use std::collections::BTreeMap;
use std::fs;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

const SPEC: &str = "specs/ranger_final.toml";

const SLURM_ARRAY: [&str; 5] = [
    "SLURM_ARRAY_TASK_ID",
    "SLURM_ARRAY_TASK_MIN",
    "SLURM_ARRAY_TASK_MAX",
    "SLURM_ARRAY_TASK_STEP",
    "SLURM_ARRAY_TASK_COUNT",
];

/// `beco ARGS` in the crate's folder, with the Slurm array environment `slurm`
/// (variable, value) and none of the caller's, so that the tests shard alike when
/// `cargo test` itself runs as an array task.
fn beco_in(slurm: &[(&str, String)], args: &[&str]) -> Output {
    let mut command = Command::new(env!("CARGO_BIN_EXE_beco"));
    for name in SLURM_ARRAY {
        command.env_remove(name);
    }
    command
        .envs(slurm.iter().map(|(k, v)| (k, v)))
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .args(args)
        .output()
        .unwrap()
}

fn beco(args: &[&str]) -> Output {
    beco_in(&[], args)
}

fn stderr(output: &Output) -> String {
    String::from_utf8_lossy(&output.stderr).into_owned()
}

fn fresh_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("beco-batch-{name}-{}", std::process::id()));
    let _ = fs::remove_dir_all(&dir);
    fs::create_dir_all(&dir).unwrap();
    dir
}

fn model() -> Model {
    Model::load(
        Path::new(env!("CARGO_MANIFEST_DIR")).join(SPEC),
        LoadOptions::default(),
    )
    .unwrap()
}

fn options(seed: u64) -> SynthOptions {
    SynthOptions {
        flight: format!("test flight {seed}"),
        seed,
        duration_s: 0.6,
        onset_s: 0.2,
        ..SynthOptions::default()
    }
}

/// A synthetic record written by `beco synth`'s own writer.
fn good_mcap(path: &Path, seed: u64) {
    let model = model();
    let options = options(seed);
    let synthetic = synth::synthesize(&model, &options).unwrap();
    let flight = synth::metadata(&options, &synthetic, "tests/batch.rs");
    synth::write_mcap(path, &model, &synthetic, &flight, true).unwrap();
}

/// A record of `seed` with only the sensors of `topics` (spec topic → topic written),
/// uncompressed and without CRCs, so that its bytes can be edited.
fn plain_mcap(path: &Path, seed: u64, topics: &[(&str, &str)]) {
    let model = model();
    let synthetic = synth::synthesize(&model, &options(seed)).unwrap();
    let file = std::io::BufWriter::new(fs::File::create(path).unwrap());
    let mut writer = mcap::WriteOptions::new()
        .compression(None)
        .calculate_chunk_crcs(false)
        .calculate_data_section_crc(false)
        .calculate_summary_section_crc(false)
        .create(file)
        .unwrap();
    let schema = writer
        .add_schema("beco.Block", "jsonschema", b"{}")
        .unwrap();
    let rate = 1.0 / synthetic.dt_s;
    for (sensor, values) in &synthetic.channels {
        let Some((_, topic)) = topics.iter().find(|(t, _)| *t == sensor.topic) else {
            continue;
        };
        let metadata = BTreeMap::from([("unit".to_string(), "g".to_string())]);
        let id = writer
            .add_channel(schema, topic, "json", &metadata)
            .unwrap();
        for (b, chunk) in values.chunks(500).enumerate() {
            let start = synthetic.times_ns[b * 500];
            let data = serde_json::json!({
                "start_time_ns": start, "sample_rate_hz": rate, "values": chunk
            })
            .to_string();
            let header = mcap::records::MessageHeader {
                channel_id: id,
                sequence: b as u32,
                log_time: start as u64,
                publish_time: start as u64,
            };
            writer
                .write_to_known_channel(&header, data.as_bytes())
                .unwrap();
        }
    }
    writer.finish().unwrap();
}

const BOTH: [(&str, &str); 2] = [
    ("/accel/ch11", "/accel/ch11"),
    ("/accel/ch12", "/accel/ch12"),
];

/// Good records (two MCAP, one CSV in a subfolder) and damaged ones.
fn record_set(dir: &Path) {
    good_mcap(&dir.join("good_a.mcap"), 1);
    good_mcap(&dir.join("good_b.mcap"), 2);
    fs::create_dir_all(dir.join("sub")).unwrap();
    let model = model();
    let synthetic = synth::synthesize(&model, &options(3)).unwrap();
    synth::write_csv(&dir.join("sub/good_c.csv"), &model, &synthetic).unwrap();
    // Truncated: the first 60 % of a good file.
    good_mcap(&dir.join("full.tmp"), 4);
    let bytes = fs::read(dir.join("full.tmp")).unwrap();
    fs::remove_file(dir.join("full.tmp")).unwrap();
    fs::write(dir.join("truncated.mcap"), &bytes[..bytes.len() * 6 / 10]).unwrap();
    // Wrong schema: the schema name rewritten in place.
    plain_mcap(&dir.join("plain.tmp"), 5, &BOTH);
    let mut bytes = fs::read(dir.join("plain.tmp")).unwrap();
    fs::remove_file(dir.join("plain.tmp")).unwrap();
    // In the data section and in the summary's copy of the schema.
    let places: Vec<usize> = bytes
        .windows(10)
        .enumerate()
        .filter(|(_, w)| *w == b"beco.Block")
        .map(|(i, _)| i)
        .collect();
    assert!(!places.is_empty(), "the schema name is in the file");
    for at in places {
        bytes[at..at + 10].copy_from_slice(b"beco.Blurb");
    }
    fs::write(dir.join("wrong_schema.mcap"), &bytes).unwrap();
    // Missing channel: no /accel/ch11.
    plain_mcap(
        &dir.join("missing_channel.mcap"),
        6,
        &[("/accel/ch12", "/accel/ch12")],
    );
    // Not a record at all.
    fs::write(dir.join("garbage.mcap"), b"this is not an MCAP file at all").unwrap();
}

fn summary(out: &Path) -> Value {
    serde_json::from_str(&fs::read_to_string(out.join("summary.json")).unwrap()).unwrap()
}

fn rows(summary: &Value) -> BTreeMap<String, Value> {
    summary["records"]
        .as_array()
        .unwrap()
        .iter()
        .map(|r| (r["record"].as_str().unwrap().to_string(), r.clone()))
        .collect()
}

fn column(path: &Path, index: usize) -> Vec<String> {
    fs::read_to_string(path)
        .unwrap()
        .lines()
        .skip(1)
        .map(|l| l.split(',').nth(index).unwrap().to_string())
        .collect()
}

#[test]
fn bad_records_fail_alone_and_good_ones_equal_single_runs() {
    let dir = fresh_dir("mixed");
    let inputs = dir.join("in");
    fs::create_dir_all(&inputs).unwrap();
    record_set(&inputs);
    let out = dir.join("out");
    let output = beco(&[
        "batch",
        inputs.to_str().unwrap(),
        "--spec",
        SPEC,
        "--out",
        out.to_str().unwrap(),
        "--jobs",
        "2",
    ]);
    let log = stderr(&output);
    assert_eq!(output.status.code(), Some(4), "{log}");
    let summary = summary(&out);
    let rows = rows(&summary);
    let keys: Vec<&str> = rows.keys().map(String::as_str).collect();
    assert_eq!(
        keys,
        [
            "garbage.mcap",
            "good_a.mcap",
            "good_b.mcap",
            "missing_channel.mcap",
            "sub/good_c.csv",
            "truncated.mcap",
            "wrong_schema.mcap"
        ]
    );
    let reason = |key: &str| rows[key]["error"].as_str().unwrap_or("").to_string();
    let statuses: Vec<String> = rows
        .keys()
        .map(|k| format!("{k}: {} {}", rows[k]["status"], reason(k)))
        .collect();
    assert_eq!(summary["counts"]["ok"], 3, "{statuses:#?}");
    assert_eq!(summary["counts"]["failed"], 4, "{statuses:#?}");
    for key in ["good_a.mcap", "good_b.mcap", "sub/good_c.csv"] {
        assert_eq!(rows[key]["status"], "ok", "{key}: {}", reason(key));
    }
    let expect = [
        ("truncated.mcap", "truncated"),
        ("wrong_schema.mcap", "beco.Blurb"),
        ("missing_channel.mcap", "no channel for sensor ch11"),
        ("garbage.mcap", "garbage.mcap"),
    ];
    for (key, words) in expect {
        assert_eq!(rows[key]["status"], "failed", "{key}");
        let why = reason(key);
        assert!(why.contains(words), "{key}: {why}");
        assert!(why.starts_with(key), "{key}: named by its key: {why}");
        assert!(
            !why.contains(dir.to_str().unwrap()),
            "no absolute path: {why}"
        );
        assert!(log.contains(&format!("failed: {key}")), "{log}");
    }
    let csv = fs::read_to_string(out.join("summary.csv")).unwrap();
    assert_eq!(csv.lines().count(), 8);
    assert!(csv
        .lines()
        .nth(1)
        .unwrap()
        .starts_with("garbage.mcap,failed,"));

    // Each good record equals a single-record run of `beco deconvolve`.
    for key in ["good_a.mcap", "good_b.mcap", "sub/good_c.csv"] {
        let single = dir.join("single.csv");
        let record = inputs.join(key);
        let output = beco(&[
            "deconvolve",
            record.to_str().unwrap(),
            "--spec",
            SPEC,
            "--format",
            "json",
            "--out",
            single.to_str().unwrap(),
        ]);
        assert!(output.status.success(), "{}", stderr(&output));
        let alone: Value = serde_json::from_slice(&output.stdout).unwrap();
        let folder = out.join("records").join(key);
        assert_eq!(
            column(&folder.join("torque.csv"), 1),
            column(&single, 1),
            "{key}: torque"
        );
        assert_eq!(column(&folder.join("torque.csv"), 0), column(&single, 0));
        // accel.csv names θ̈43 as qualify's flight CSV does.
        let accel = fs::read_to_string(folder.join("accel.csv")).unwrap();
        assert!(
            accel.starts_with("time_s,theta43_ddot_rad_s2,theta43_ddot_predicted_rad_s2\n"),
            "{key}: {}",
            accel.lines().next().unwrap_or_default()
        );
        let row = &rows[key];
        for (ours, theirs) in [
            ("torque_peak_in_lb", "torque_peak_in_lb"),
            ("lambda_relative", "lambda_relative"),
            ("residual_rms_rad_s2", "residual_rms_rad_s2"),
            ("criterion", "criterion"),
            ("torque_std_in_lb", "torque_std_in_lb"),
        ] {
            assert_eq!(row[ours], alone[theirs], "{key}: {ours}");
        }
        for file in ["accel.csv", "srs.csv", "record.json"] {
            assert!(folder.join(file).is_file(), "{key}: {file}");
        }
        assert!(!folder.join("target.csv").exists());
        assert_eq!(row["srs_rad_s2"].as_array().unwrap().len(), 65);
    }
    // The SRS of a good record is the library's, of θ̈43 less its bias.
    let recovery = {
        let record = beco::flight::read_record(
            &inputs.join("good_a.mcap"),
            &beco::flight::ReadOptions::default(),
        )
        .unwrap();
        let recoverer =
            beco::pipeline::Recoverer::new(&model(), beco::pipeline::RecoveryOptions::default())
                .unwrap();
        recoverer.recover(&record).unwrap()
    };
    // The default spectra: Q = 10, 1/12 octave from 5 to 200 Hz (64 steps and 200 Hz).
    let freq = beco::shock::band_frequencies(5.0, 200.0, 12).unwrap();
    let plan = beco::shock::SrsPlan::new(&freq, recovery.dt_s, &Default::default()).unwrap();
    let output = recovery.primary();
    let signal: Vec<f64> = output.measured.iter().map(|v| v - output.bias).collect();
    let srs = plan.run(&signal).unwrap().absacc.overall.maximax();
    let ours: Vec<f64> = rows["good_a.mcap"]["srs_rad_s2"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_f64().unwrap())
        .collect();
    assert_eq!(ours, srs);
    // srs.csv names the spectra as summary.csv does (`srs_theta43_…`), and its maximax
    // column is the row's.
    let srs_csv = out.join("records/good_a.mcap/srs.csv");
    let header = fs::read_to_string(&srs_csv).unwrap();
    assert_eq!(
        header.lines().next().unwrap(),
        "frequency_hz,srs_theta43_pos_rad_s2,srs_theta43_neg_rad_s2,srs_theta43_maximax_rad_s2"
    );
    let maximax: Vec<f64> = column(&srs_csv, 3)
        .iter()
        .map(|v| v.parse().unwrap())
        .collect();
    assert_eq!(maximax, srs);
    // Failed records' folders hold their reason only.
    let failed = out.join("records/truncated.mcap");
    assert_eq!(fs::read_dir(&failed).unwrap().count(), 1);
    // No temporary left behind.
    let hidden = walk(&out)
        .into_iter()
        .filter(|p| p.contains("/."))
        .collect::<Vec<_>>();
    assert!(hidden.is_empty(), "{hidden:?}");
    // With --allow-partial a truncated record is recovered from what could be read:
    // here nothing (the file is one chunk, cut), and the reason says so.
    let out2 = dir.join("partial");
    let output = beco(&[
        "batch",
        inputs.join("truncated.mcap").to_str().unwrap(),
        "--spec",
        SPEC,
        "--out",
        out2.to_str().unwrap(),
        "--allow-partial",
    ]);
    assert_eq!(output.status.code(), Some(4), "{}", stderr(&output));
    let row = &rows_of(&out2)["truncated.mcap"];
    assert_eq!(row["status"], "failed");
    let why = row["error"].as_str().unwrap();
    assert!(
        why.contains("no channel for sensor") && why.contains("truncated"),
        "{why}"
    );
    fs::remove_dir_all(&dir).unwrap();
}

fn rows_of(out: &Path) -> BTreeMap<String, Value> {
    rows(&summary(out))
}

/// Every file under `dir`, relative, sorted.
fn walk(dir: &Path) -> Vec<String> {
    fn go(base: &Path, dir: &Path, out: &mut Vec<String>) {
        for entry in fs::read_dir(dir).unwrap() {
            let path = entry.unwrap().path();
            if path.is_dir() {
                go(base, &path, out);
            } else {
                out.push(
                    path.strip_prefix(base)
                        .unwrap()
                        .to_string_lossy()
                        .replace('\\', "/"),
                );
            }
        }
    }
    let mut out = Vec::new();
    go(dir, dir, &mut out);
    out.sort();
    out.iter().map(|p| format!("/{p}")).collect()
}

fn tree(dir: &Path) -> BTreeMap<String, Vec<u8>> {
    walk(dir)
        .into_iter()
        .map(|p| {
            let bytes = fs::read(dir.join(&p[1..])).unwrap();
            (p, bytes)
        })
        .collect()
}

fn up_to_date(log: &str) -> Vec<String> {
    log.lines()
        .filter(|l| l.contains("up to date ("))
        .map(|l| {
            l.split("] ")
                .nth(1)
                .unwrap()
                .split(':')
                .next()
                .unwrap()
                .to_string()
        })
        .collect()
}

#[test]
fn resume_skips_complete_records_and_redoes_changed_or_deleted_ones() {
    let dir = fresh_dir("resume");
    let inputs = dir.join("in");
    fs::create_dir_all(&inputs).unwrap();
    for seed in 1..=3 {
        good_mcap(&inputs.join(format!("r{seed}.mcap")), seed);
    }
    fs::write(inputs.join("bad.mcap"), b"not an mcap").unwrap();
    let out = dir.join("out");
    let run = || {
        let output = beco(&[
            "batch",
            inputs.to_str().unwrap(),
            "--spec",
            SPEC,
            "--out",
            out.to_str().unwrap(),
        ]);
        assert_eq!(output.status.code(), Some(4), "{}", stderr(&output));
        stderr(&output)
    };
    let first_log = run();
    assert!(up_to_date(&first_log).is_empty(), "{first_log}");
    let first = tree(&out);
    // Again: everything is up to date, and the outputs are the same bytes.
    let log = run();
    let mut skipped = up_to_date(&log);
    skipped.sort();
    assert_eq!(
        skipped,
        ["bad.mcap", "r1.mcap", "r2.mcap", "r3.mcap"],
        "{log}"
    );
    assert_eq!(tree(&out), first);
    // A deleted output file and a changed input are redone; the others are not.
    fs::remove_file(out.join("records/r1.mcap/torque.csv")).unwrap();
    good_mcap(&inputs.join("r2.mcap"), 22);
    let log = run();
    let mut skipped = up_to_date(&log);
    skipped.sort();
    assert_eq!(skipped, ["bad.mcap", "r3.mcap"], "{log}");
    let now = tree(&out);
    assert_eq!(
        now["/records/r1.mcap/torque.csv"],
        first["/records/r1.mcap/torque.csv"]
    );
    assert_ne!(
        now["/records/r2.mcap/torque.csv"],
        first["/records/r2.mcap/torque.csv"]
    );
    let rows = rows_of(&out);
    assert_eq!(rows["r2.mcap"]["flight"], "test flight 22");
    // Other options are another batch: nothing is up to date.
    let output = beco(&[
        "batch",
        inputs.to_str().unwrap(),
        "--spec",
        SPEC,
        "--out",
        out.to_str().unwrap(),
        "--q",
        "20",
    ]);
    assert!(up_to_date(&stderr(&output)).is_empty());
    // --force redoes all.
    let output = beco(&[
        "batch",
        inputs.to_str().unwrap(),
        "--spec",
        SPEC,
        "--out",
        out.to_str().unwrap(),
        "--q",
        "20",
        "--force",
    ]);
    assert!(up_to_date(&stderr(&output)).is_empty());
    fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn a_rerun_removes_the_folders_beco_wrote_for_records_no_longer_in_the_inputs_and_nothing_else() {
    let dir = fresh_dir("stale");
    let inputs = dir.join("in");
    fs::create_dir_all(inputs.join("sub")).unwrap();
    good_mcap(&inputs.join("r1.mcap"), 1);
    good_mcap(&inputs.join("sub/r2.mcap"), 2);
    fs::write(inputs.join("bad.mcap"), b"not an mcap").unwrap();
    let out = dir.join("out");
    let run = || {
        beco(&[
            "batch",
            inputs.to_str().unwrap(),
            "--spec",
            SPEC,
            "--out",
            out.to_str().unwrap(),
        ])
    };
    assert_eq!(run().status.code(), Some(4));
    let records = out.join("records");
    assert!(records.join("sub/r2.mcap/torque.csv").is_file());
    assert!(records.join("bad.mcap/record.json").is_file());
    // The user's own files: one in a folder beco wrote, a folder of theirs, and a
    // `record.json` that beco did not write.
    fs::write(records.join("sub/r2.mcap/notes.txt"), "mine").unwrap();
    fs::create_dir_all(records.join("mine")).unwrap();
    fs::write(records.join("mine/torque.csv"), "mine").unwrap();
    fs::create_dir_all(records.join("fake")).unwrap();
    fs::write(records.join("fake/record.json"), "{}").unwrap();
    let kept = tree(&records.join("r1.mcap"));
    fs::remove_file(inputs.join("sub/r2.mcap")).unwrap();
    fs::remove_file(inputs.join("bad.mcap")).unwrap();
    let output = run();
    let log = stderr(&output);
    assert_eq!(output.status.code(), Some(0), "{log}");
    for key in ["bad.mcap", "sub/r2.mcap"] {
        assert!(
            log.lines()
                .any(|l| l.contains("removed") && l.contains(key) && l.contains("no longer")),
            "{key}: {log}"
        );
    }
    assert!(!records.join("bad.mcap").exists());
    assert_eq!(walk(&records.join("sub")), ["/r2.mcap/notes.txt"]);
    assert_eq!(
        fs::read_to_string(records.join("mine/torque.csv")).unwrap(),
        "mine"
    );
    assert_eq!(
        fs::read_to_string(records.join("fake/record.json")).unwrap(),
        "{}"
    );
    assert_eq!(tree(&records.join("r1.mcap")), kept);
    assert_eq!(rows_of(&out).keys().collect::<Vec<_>>(), ["r1.mcap"]);
    fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn shards_cover_every_record_once_and_merge_to_the_unsharded_batch() {
    let dir = fresh_dir("shards");
    let inputs = dir.join("in");
    fs::create_dir_all(&inputs).unwrap();
    for seed in 1..=7 {
        good_mcap(&inputs.join(format!("r{seed}.mcap")), seed);
    }
    plain_mcap(
        &inputs.join("missing.mcap"),
        8,
        &[("/accel/ch12", "/accel/ch12")],
    );
    let batch = |out: &Path, extra: &[&str]| {
        let mut args = vec![
            "batch",
            inputs.to_str().unwrap(),
            "--spec",
            SPEC,
            "--out",
            out.to_str().unwrap(),
            "--jobs",
            "2",
        ];
        args.extend_from_slice(extra);
        let output = beco(&args);
        assert!(
            matches!(output.status.code(), Some(0 | 4)),
            "{}",
            stderr(&output)
        );
    };
    let whole = dir.join("whole");
    batch(&whole, &[]);
    let n = 3;
    let mut shard_dirs = Vec::new();
    let mut seen: Vec<String> = Vec::new();
    for k in 1..=n {
        let out = dir.join(format!("shard{k}"));
        batch(&out, &["--shard", &format!("{k}/{n}")]);
        let s = summary(&out);
        assert_eq!(s["shard"]["index"], k);
        assert_eq!(s["shard"]["of_records"], 8);
        seen.extend(rows(&s).into_keys());
        shard_dirs.push(out);
    }
    seen.sort();
    let all: Vec<String> = rows_of(&whole).into_keys().collect();
    assert_eq!(seen, all, "every record exactly once");
    // Merged: the same summary and record folders, byte for byte.
    let merged = dir.join("merged");
    let mut args = vec!["batch", "--merge"];
    let names: Vec<String> = shard_dirs
        .iter()
        .rev()
        .map(|d| d.to_str().unwrap().to_string())
        .collect();
    args.extend(names.iter().map(String::as_str));
    args.extend(["--out", merged.to_str().unwrap()]);
    let output = beco(&args);
    assert_eq!(output.status.code(), Some(4), "{}", stderr(&output));
    assert!(stderr(&output).contains("failed: missing.mcap"));
    for file in ["summary.json", "summary.csv"] {
        assert_eq!(
            fs::read(merged.join(file)).unwrap(),
            fs::read(whole.join(file)).unwrap(),
            "{file}"
        );
    }
    assert_eq!(tree(&merged), tree(&whole));
    // A shard missing, a shard twice, or shards of another batch: refused.
    let first_two = [
        shard_dirs[0].to_str().unwrap(),
        shard_dirs[1].to_str().unwrap(),
    ];
    let bad = dir.join("bad");
    let output = beco(&[
        "batch",
        "--merge",
        first_two[0],
        first_two[1],
        "--out",
        bad.to_str().unwrap(),
    ]);
    assert_eq!(output.status.code(), Some(3), "{}", stderr(&output));
    assert!(stderr(&output).contains("missing"), "{}", stderr(&output));
    let output = beco(&[
        "batch",
        "--merge",
        first_two[0],
        first_two[0],
        shard_dirs[2].to_str().unwrap(),
        "--out",
        bad.to_str().unwrap(),
    ]);
    assert_eq!(output.status.code(), Some(3), "{}", stderr(&output));
    let other = dir.join("other");
    batch(&other, &["--shard", "2/3", "--q", "5"]);
    let output = beco(&[
        "batch",
        "--merge",
        first_two[0],
        other.to_str().unwrap(),
        shard_dirs[2].to_str().unwrap(),
        "--out",
        bad.to_str().unwrap(),
    ]);
    assert_eq!(output.status.code(), Some(3), "{}", stderr(&output));
    assert!(stderr(&output).contains("other specs, options"));
    fs::remove_dir_all(&dir).unwrap();
}

/// The environment of task `id` of `sbatch --array=MIN-MAX:STEP`.
fn array_task(id: u64, min: u64, max: u64, step: u64) -> Vec<(&'static str, String)> {
    let count = (max - min) / step + 1;
    SLURM_ARRAY
        .into_iter()
        .zip([id, min, max, step, count])
        .map(|(name, value)| (name, value.to_string()))
        .collect()
}

#[test]
fn slurm_array_tasks_take_their_shard_from_the_environment() {
    let dir = fresh_dir("slurm");
    let inputs = dir.join("in");
    fs::create_dir_all(&inputs).unwrap();
    for seed in 1..=4 {
        good_mcap(&inputs.join(format!("r{seed}.mcap")), seed);
    }
    let run = |out: &Path, slurm: &[(&str, String)], extra: &[&str]| {
        let mut args = vec![
            "batch",
            inputs.to_str().unwrap(),
            "--spec",
            SPEC,
            "--out",
            out.to_str().unwrap(),
            "--jobs",
            "1",
        ];
        args.extend_from_slice(extra);
        beco_in(slurm, &args)
    };
    // Tasks 10, 12, 14 of --array=10-14:2 are shards 1/3, 2/3, 3/3: their summaries
    // equal those of --shard K/3, byte for byte.
    for (k, id) in [(1, 10), (2, 12), (3, 14)] {
        let from_env = dir.join(format!("task{id}"));
        let output = run(&from_env, &array_task(id, 10, 14, 2), &[]);
        assert_eq!(output.status.code(), Some(0), "{}", stderr(&output));
        assert!(
            stderr(&output).contains(&format!(
                "shard {k}/3 from the Slurm array task {id} of 10-14:2"
            )),
            "{}",
            stderr(&output)
        );
        let from_flag = dir.join(format!("shard{k}"));
        let output = run(&from_flag, &[], &["--shard", &format!("{k}/3")]);
        assert_eq!(output.status.code(), Some(0), "{}", stderr(&output));
        for file in ["summary.json", "summary.csv"] {
            assert_eq!(
                fs::read(from_env.join(file)).unwrap(),
                fs::read(from_flag.join(file)).unwrap(),
                "task {id}: {file}"
            );
        }
        // The same shard given both ways is fine.
        let output = run(
            &from_env,
            &array_task(id, 10, 14, 2),
            &["--shard", &format!("{k}/3")],
        );
        assert_eq!(output.status.code(), Some(0), "{}", stderr(&output));
    }
    // A --shard that disagrees with the task's is a usage error, naming both.
    let out = dir.join("conflict");
    let output = run(&out, &array_task(12, 10, 14, 2), &["--shard", "1/3"]);
    assert_eq!(output.status.code(), Some(2), "{}", stderr(&output));
    assert!(
        stderr(&output).contains(
            "--shard 1/3 disagrees with the Slurm array task 12 of 10-14:2, whose shard is 2/3"
        ),
        "{}",
        stderr(&output)
    );
    // An array that is not one range (--array=1,6-7,12) has no shard numbers.
    let mut irregular = array_task(6, 1, 12, 1);
    irregular[4].1 = "4".into();
    let output = run(&out, &irregular, &[]);
    assert_eq!(output.status.code(), Some(2), "{}", stderr(&output));
    assert!(
        stderr(&output).contains("not one range"),
        "{}",
        stderr(&output)
    );
    // ... unless --shard says which; --shard all runs every record in a task.
    let output = run(&out, &irregular, &["--shard", "2/3"]);
    assert_eq!(output.status.code(), Some(0), "{}", stderr(&output));
    let output = run(&out, &array_task(12, 10, 14, 2), &["--shard", "all"]);
    assert_eq!(output.status.code(), Some(0), "{}", stderr(&output));
    assert_eq!(rows_of(&out).len(), 4);
    assert!(summary(&out)["shard"].is_null());
    fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn manifest_maps_channels_and_target_carries_the_torque() {
    let dir = fresh_dir("manifest");
    let renamed = [("/accel/ch11", "/tlm/a11"), ("/accel/ch12", "/tlm/a12")];
    plain_mcap(&dir.join("renamed.mcap"), 9, &renamed);
    plain_mcap(&dir.join("plain.mcap"), 9, &BOTH);
    // Swapped topics, swapped back by the map.
    let swapped = [
        ("/accel/ch11", "/accel/ch12"),
        ("/accel/ch12", "/accel/ch11"),
    ];
    plain_mcap(&dir.join("swapped.mcap"), 9, &swapped);
    fs::write(
        dir.join("manifest.csv"),
        "path,map\n\
         # the same flight three ways\n\
         renamed.mcap,ch11=/tlm/a11;ch12=/tlm/a12\n\
         plain.mcap,\n\
         swapped.mcap,ch11=/accel/ch12;ch12=/accel/ch11\n",
    )
    .unwrap();
    let out = dir.join("out");
    let output = beco(&[
        "batch",
        dir.join("manifest.csv").to_str().unwrap(),
        "--spec",
        SPEC,
        "--target",
        "specs/surveyor_final.toml",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(output.status.code(), Some(0), "{}", stderr(&output));
    let summary = summary(&out);
    assert_eq!(summary["target_joint"], 16);
    let rows = rows(&summary);
    let torque = |key: &str| fs::read(out.join("records").join(key).join("torque.csv")).unwrap();
    assert_eq!(torque("renamed.mcap"), torque("plain.mcap"));
    assert_eq!(torque("swapped.mcap"), torque("plain.mcap"));
    let row = &rows["plain.mcap"];
    assert!(row["target_peak_rad_s2"].as_f64().unwrap() > 0.0);
    assert_eq!(row["target_srs_rad_s2"].as_array().unwrap().len(), 65);
    let srs = fs::read_to_string(out.join("records/plain.mcap/srs.csv")).unwrap();
    assert!(
        srs.starts_with(
            "frequency_hz,srs_theta43_pos_rad_s2,srs_theta43_neg_rad_s2,\
             srs_theta43_maximax_rad_s2,srs_target_theta16_pos_rad_s2,"
        ),
        "{}",
        srs.lines().next().unwrap_or_default()
    );
    let target = fs::read_to_string(out.join("records/plain.mcap/target.csv")).unwrap();
    assert!(
        target.starts_with("time_s,theta16_ddot_rad_s2,"),
        "{target}"
    );
    // The target response is the library's carry of the recovered torque.
    let torque_values: Vec<f64> = column(&out.join("records/plain.mcap/torque.csv"), 1)
        .iter()
        .map(|v| v.parse().unwrap())
        .collect();
    let surveyor = Model::load(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("specs/surveyor_final.toml"),
        LoadOptions::default(),
    )
    .unwrap();
    let carrier = beco::pipeline::Carrier::new(&surveyor, "gimbal_block", "field_joint").unwrap();
    let dt = row["dt_s"].as_f64().unwrap();
    let carried = carrier
        .carry(&torque_values, beco::units::System::InchPound, dt)
        .unwrap();
    assert_eq!(
        row["target_peak_rad_s2"].as_f64().unwrap(),
        carried.accel_peak_rad_s2()
    );
    let csv = fs::read_to_string(out.join("summary.csv")).unwrap();
    assert!(csv
        .lines()
        .next()
        .unwrap()
        .contains("target_theta16_peak_rad_s2"));
    // Without the map, the renamed record has no channel for its sensors.
    let output = beco(&[
        "batch",
        dir.join("renamed.mcap").to_str().unwrap(),
        "--spec",
        SPEC,
        "--out",
        dir.join("out2").to_str().unwrap(),
    ]);
    assert_eq!(output.status.code(), Some(4));
    assert!(stderr(&output).contains("no channel for sensor"));
    // A map naming a sensor the spec does not have fails that record, with the reason.
    let output = beco(&[
        "batch",
        dir.join("plain.mcap").to_str().unwrap(),
        "--spec",
        SPEC,
        "--map",
        "ch13=/accel/ch11",
        "--out",
        dir.join("out3").to_str().unwrap(),
    ]);
    assert_eq!(output.status.code(), Some(4));
    assert!(
        stderr(&output).contains("no sensor `ch13`"),
        "{}",
        stderr(&output)
    );
    fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn exit_codes() {
    let dir = fresh_dir("exit");
    good_mcap(&dir.join("r.mcap"), 1);
    let r = dir.join("r.mcap");
    let out = dir.join("out");
    let code = |args: &[&str]| beco(args).status.code();
    let (r, o) = (r.to_str().unwrap(), out.to_str().unwrap());
    assert_eq!(code(&["batch", r, "--spec", SPEC, "--out", o]), Some(0));
    assert_eq!(code(&["batch", r, "--out", o]), Some(2), "no spec");
    assert_eq!(
        code(&["batch", r, "--spec", SPEC, "--out", o, "--shard", "4/3"]),
        Some(2)
    );
    assert_eq!(
        code(&["batch", "no/such/file.mcap", "--spec", SPEC, "--out", o]),
        Some(2)
    );
    let empty = dir.join("empty");
    fs::create_dir_all(&empty).unwrap();
    assert_eq!(
        code(&["batch", empty.to_str().unwrap(), "--spec", SPEC, "--out", o]),
        Some(2),
        "no records"
    );
    fs::write(dir.join("bad.toml"), "name = \"x\"\njoints = 3\n").unwrap();
    assert_eq!(
        code(&[
            "batch",
            r,
            "--spec",
            dir.join("bad.toml").to_str().unwrap(),
            "--out",
            o
        ]),
        Some(3)
    );
    assert_eq!(
        code(&["batch", "--merge", empty.to_str().unwrap(), "--out", o]),
        Some(3),
        "no summary to merge: a data error"
    );
    fs::remove_dir_all(&dir).unwrap();
}
