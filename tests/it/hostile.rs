//! Hostile and unusual input, as a user would meet it on the command line (#13): every
//! run ends with a documented exit code, within a memory limit, and never with a silent
//! wrong answer. Each test names the row of #13 it guards.

use std::fs;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

const SPEC: &str = "specs/ranger_final.toml";

fn command(args: &[&str]) -> Command {
    let mut command = Command::new(env!("CARGO_BIN_EXE_beco"));
    command.current_dir(env!("CARGO_MANIFEST_DIR")).args(args);
    command
}

fn beco(args: &[&str]) -> Output {
    command(args).output().unwrap()
}

/// Runs beco with its address space limited to `limit_bytes` (as `prlimit --as` does),
/// so that a reservation made from a length field's claim fails as it would on a
/// machine with that much memory, instead of being granted lazily by overcommit; and
/// its CPU time to [`CPU_LIMIT_S`], so that a run that loops or whose work grows
/// quadratically is stopped (SIGXCPU, reported as 152) instead of holding the suite.
#[cfg(unix)]
fn beco_limited(args: &[&str], limit_bytes: u64) -> Output {
    use std::os::unix::process::CommandExt;
    let mut command = command(args);
    // SAFETY: setrlimit is async-signal-safe; nothing else runs between fork and exec.
    unsafe {
        command.pre_exec(move || {
            for (resource, value) in [
                (libc::RLIMIT_AS, limit_bytes),
                (libc::RLIMIT_CPU, CPU_LIMIT_S),
            ] {
                let limit = libc::rlimit {
                    rlim_cur: value as libc::rlim_t,
                    rlim_max: value as libc::rlim_t,
                };
                if libc::setrlimit(resource, &limit) != 0 {
                    return Err(std::io::Error::last_os_error());
                }
            }
            Ok(())
        });
    }
    command.output().unwrap()
}

/// CPU seconds a limited run may take: a bound on runaway work, not a speed test (the
/// slowest limited run here, the 1.5 × 10⁶-sample deconvolution, takes about 3 s).
#[cfg(unix)]
const CPU_LIMIT_S: u64 = 120;

#[cfg(not(unix))]
fn beco_limited(args: &[&str], _limit_bytes: u64) -> Output {
    beco(args)
}

/// 4 GiB (the limit #13 is checked under): more than any of these runs needs, less than
/// the claims they must not honour. (Not less: on a machine with a large L3 cache, as
/// this one with 480 MiB, every thread that multiplies matrices with faer keeps a
/// packing buffer of twice the L3 size, ~1 GB of address space, so that a 2-job batch
/// needs over 2 GiB.)
const LIMIT: u64 = 4 << 30;

fn stderr(output: &Output) -> String {
    String::from_utf8_lossy(&output.stderr).into_owned()
}

fn stdout(output: &Output) -> String {
    String::from_utf8_lossy(&output.stdout).into_owned()
}

fn fresh_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("beco-hostile-{name}-{}", std::process::id()));
    let _ = fs::remove_dir_all(&dir);
    fs::create_dir_all(&dir).unwrap();
    dir
}

fn shipped(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("flight_data")
        .join(name)
}

/// Exit code, or 128 + signal (as a shell reports it).
fn code(output: &Output) -> i32 {
    #[cfg(unix)]
    {
        use std::os::unix::process::ExitStatusExt;
        if let Some(signal) = output.status.signal() {
            return 128 + signal;
        }
    }
    output.status.code().unwrap_or(-1)
}

fn path_str(path: &Path) -> &str {
    path.to_str().unwrap()
}

/// The records of an MCAP file's summary section: (offset of the opcode, opcode, length).
fn summary_records(bytes: &[u8]) -> Vec<(usize, u8, usize)> {
    let footer = bytes.len() - 37;
    let start = u64::from_le_bytes(bytes[footer + 9..footer + 17].try_into().unwrap()) as usize;
    let mut records = Vec::new();
    let mut at = start;
    while at < footer {
        let len = u64::from_le_bytes(bytes[at + 1..at + 9].try_into().unwrap()) as usize;
        records.push((at, bytes[at], len));
        at += 9 + len;
    }
    records
}

/// Clears the summary CRC of an MCAP file (0: not checked), after the summary was edited.
fn clear_summary_crc(bytes: &mut [u8]) {
    let footer = bytes.len() - 37;
    bytes[footer + 25..footer + 29].fill(0);
}

#[test]
fn d3_a_string_length_of_4_gib_in_a_25_byte_file_is_refused_not_reserved() {
    let dir = fresh_dir("d3");
    let path = dir.join("d3.mcap");
    let mut bytes = mcap::MAGIC.to_vec();
    bytes.push(0x01); // header record
    bytes.extend_from_slice(&8u64.to_le_bytes());
    bytes.extend_from_slice(&u32::MAX.to_le_bytes()); // profile: 4 GiB claimed
    bytes.extend_from_slice(b"beco");
    assert_eq!(bytes.len(), 25);
    fs::write(&path, &bytes).unwrap();
    let output = beco_limited(&["replay", path_str(&path)], LIMIT);
    assert_eq!(code(&output), 3, "{}", stderr(&output));
    let message = stderr(&output);
    assert!(
        message.contains("d3.mcap") && message.contains("claims 4294967295 bytes"),
        "{message}"
    );
}

#[test]
fn d3_a_string_length_claim_in_the_summary_is_refused_not_reserved() {
    let dir = fresh_dir("d3-summary");
    let mut bytes = fs::read(shipped("ranger_vi.mcap")).unwrap();
    let (at, _, _) = summary_records(&bytes)
        .into_iter()
        .find(|&(_, opcode, _)| opcode == 0x04)
        .unwrap();
    // Channel: id (2), schema id (2), then the topic's length.
    bytes[at + 9 + 4..at + 9 + 8].copy_from_slice(&u32::MAX.to_le_bytes());
    clear_summary_crc(&mut bytes);
    let path = dir.join("d3s.mcap");
    fs::write(&path, &bytes).unwrap();
    let output = beco_limited(&["replay", path_str(&path)], LIMIT);
    assert_eq!(code(&output), 3, "{}", stderr(&output));
    assert!(
        stderr(&output).contains("claims 4294967295 bytes"),
        "{}",
        stderr(&output)
    );
}

#[test]
fn d4_statistics_claiming_1e8_messages_reserve_no_more_than_the_file_holds() {
    let dir = fresh_dir("d4");
    let record = dir.join("sample.mcap");
    let made = beco(&[
        "synth",
        SPEC,
        "--schema",
        "sample",
        "--out",
        path_str(&record),
    ]);
    assert!(made.status.success(), "{}", stderr(&made));
    let mut bytes = fs::read(&record).unwrap();
    let (at, _, _) = summary_records(&bytes)
        .into_iter()
        .find(|&(_, opcode, _)| opcode == 0x0B)
        .unwrap();
    let body = at + 9;
    bytes[body..body + 8].copy_from_slice(&100_000_000u64.to_le_bytes());
    // The channel message counts: after 8 + 2 + 4·4 + 8 + 8 bytes, a u32 byte length,
    // then (u16 id, u64 count) entries.
    let map = body + 42;
    let len = u32::from_le_bytes(bytes[map..map + 4].try_into().unwrap()) as usize;
    assert!(len >= 10 && len % 10 == 0);
    for entry in (map + 4..map + 4 + len).step_by(10) {
        bytes[entry + 2..entry + 10].copy_from_slice(&(1u64 << 28).to_le_bytes());
    }
    clear_summary_crc(&mut bytes);
    let path = dir.join("d4.mcap");
    fs::write(&path, &bytes).unwrap();
    let output = beco_limited(&["replay", path_str(&path)], LIMIT);
    assert_eq!(code(&output), 0, "{}", stderr(&output));
    assert!(
        stdout(&output).contains("beco.Sample"),
        "{}",
        stdout(&output)
    );
}

/// An MCAP of `beco.Sample` messages on `/accel/ch12` at the given log times, with a
/// summary, written by the mcap crate.
fn sample_mcap(path: &Path, times_ns: impl Iterator<Item = u64>) {
    let file = std::io::BufWriter::new(fs::File::create(path).unwrap());
    let mut writer = mcap::WriteOptions::new()
        .compression(None)
        .create(file)
        .unwrap();
    let schema = writer
        .add_schema("beco.Sample", "jsonschema", b"{}")
        .unwrap();
    let metadata = std::collections::BTreeMap::new();
    let channel = writer
        .add_channel(schema, "/accel/ch12", "json", &metadata)
        .unwrap();
    for (k, time) in times_ns.enumerate() {
        let header = mcap::records::MessageHeader {
            channel_id: channel,
            sequence: k as u32,
            log_time: time,
            publish_time: time,
        };
        let data = format!("{{\"value\": {}}}", (k as f64 * 0.01).sin());
        writer
            .write_to_known_channel(&header, data.as_bytes())
            .unwrap();
    }
    writer.finish().unwrap();
}

#[test]
fn log_times_at_or_beyond_2_pow_63_ns_are_refused_not_clamped() {
    let dir = fresh_dir("u64-time");
    let path = dir.join("late.mcap");
    let start = (1u64 << 63) - 1_000_000;
    sample_mcap(&path, (0..3000u64).map(|k| start + k * 1000));
    let output = beco(&["replay", path_str(&path)]);
    assert_eq!(code(&output), 3, "{}", stdout(&output));
    assert!(
        stderr(&output).contains("beyond the 9223372036854775807 ns"),
        "{}",
        stderr(&output)
    );
    // Just below 2⁶³ the times are read as they are.
    let path = dir.join("early.mcap");
    sample_mcap(&path, (0..1000u64).map(|k| start + k * 1000));
    let output = beco(&["replay", path_str(&path)]);
    assert_eq!(code(&output), 0, "{}", stderr(&output));
    assert!(stdout(&output).contains("1000"), "{}", stdout(&output));
}

/// Runs `command` and waits at most `seconds`; a run still going then is killed and
/// the test fails (a hang is the defect).
fn within(mut command: Command, seconds: u64) -> Output {
    use std::process::Stdio;
    let mut child = command
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let deadline = std::time::Instant::now() + std::time::Duration::from_secs(seconds);
    while child.try_wait().unwrap().is_none() {
        if std::time::Instant::now() > deadline {
            let _ = child.kill();
            let _ = child.wait();
            panic!("still running after {seconds} s");
        }
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    child.wait_with_output().unwrap()
}

/// The four shipped records copied into a fresh `DIR/recs`.
fn records_folder(name: &str) -> (PathBuf, PathBuf) {
    let dir = fresh_dir(name);
    let recs = dir.join("recs");
    fs::create_dir_all(&recs).unwrap();
    for entry in fs::read_dir(Path::new(env!("CARGO_MANIFEST_DIR")).join("flight_data")).unwrap() {
        let path = entry.unwrap().path();
        if path.extension().is_some_and(|e| e == "mcap") {
            fs::copy(&path, recs.join(path.file_name().unwrap())).unwrap();
        }
    }
    (dir, recs)
}

#[cfg(unix)]
#[test]
fn d10_symlink_loops_and_second_paths_count_each_flight_once() {
    use std::os::unix::fs::symlink;
    let (dir, recs) = records_folder("d10");
    symlink(".", recs.join("self")).unwrap();
    fs::create_dir(recs.join("sub")).unwrap();
    symlink("..", recs.join("sub/up")).unwrap(); // a branching loop
    fs::hard_link(recs.join("ranger_vi.mcap"), recs.join("sub/vi_again.mcap")).unwrap();
    symlink("../ranger_vii.mcap", recs.join("sub/vii_link.mcap")).unwrap();
    let out = dir.join("out");
    let output = within(
        command(&["qualify", path_str(&recs), "--out", path_str(&out)]),
        60,
    );
    assert_eq!(code(&output), 0, "{}", stderr(&output));
    assert!(
        stderr(&output).contains("qualify: 4 record(s)"),
        "{}",
        stderr(&output)
    );
    let summary: serde_json::Value =
        serde_json::from_str(&fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    assert_eq!(
        summary["flights"].as_array().map(Vec::len),
        Some(4),
        "{summary}"
    );
    // batch counts them once too, and the same file given twice on the command line
    // (by two paths) is one record.
    let out = dir.join("batch");
    let output = within(
        command(&[
            "batch",
            path_str(&recs),
            path_str(&recs.join("self/ranger_viii.mcap")),
            "--spec",
            SPEC,
            "--out",
            path_str(&out),
        ]),
        60,
    );
    assert_eq!(code(&output), 0, "{}", stderr(&output));
    let summary: serde_json::Value =
        serde_json::from_str(&fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    assert_eq!(
        summary["records"].as_array().map(Vec::len),
        Some(4),
        "{summary}"
    );
}

/// A symlink to the folder that holds it or to one above it is not entered, and the
/// run says so once; a symlink to another folder is still followed. (Before: `up ->
/// ..` walked the folder around the records, here a sixth flight `decoy.mcap`.)
#[cfg(unix)]
#[test]
fn d10_a_symlink_to_an_ancestor_folder_is_not_entered_and_is_named_once() {
    use std::os::unix::fs::symlink;
    let (dir, recs) = records_folder("d10-up");
    fs::copy(recs.join("ranger_vi.mcap"), dir.join("decoy.mcap")).unwrap();
    fs::create_dir(dir.join("other")).unwrap();
    fs::copy(
        recs.join("ranger_vii.mcap"),
        dir.join("other/vii_copy.mcap"),
    )
    .unwrap();
    symlink("..", recs.join("up")).unwrap();
    symlink(".", recs.join("self")).unwrap();
    symlink("../other", recs.join("other")).unwrap();
    let said_once = |output: &Output| {
        let message = stderr(output);
        assert_eq!(message.matches("not followed").count(), 1, "{message}");
        assert!(
            message.contains("2 symlink(s) to the folder that holds them or to one above it")
                && message.contains("recs/self -> .")
                && message.contains("recs/up -> .."),
            "{message}"
        );
    };
    let out = dir.join("q");
    let output = within(
        command(&[
            "qualify",
            path_str(&recs),
            "--plots",
            "none",
            "--out",
            path_str(&out),
        ]),
        60,
    );
    assert_eq!(code(&output), 0, "{}", stderr(&output));
    said_once(&output);
    let summary: serde_json::Value =
        serde_json::from_str(&fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    assert_eq!(
        summary["flights"].as_array().map(Vec::len),
        Some(5),
        "{summary}"
    );
    let out = dir.join("b");
    let output = within(
        command(&[
            "batch",
            path_str(&recs),
            "--spec",
            SPEC,
            "--out",
            path_str(&out),
        ]),
        60,
    );
    assert_eq!(code(&output), 0, "{}", stderr(&output));
    said_once(&output);
    let summary = fs::read_to_string(out.join("summary.csv")).unwrap();
    assert_eq!(summary.lines().count(), 6, "{summary}");
    assert!(
        summary.contains("other/vii_copy.mcap") && !summary.contains("decoy"),
        "{summary}"
    );
    fs::remove_dir_all(&dir).unwrap();
}

/// A command run as the unprivileged user `nobody` when the tests run as root (as CI
/// does), so that a folder without read permission is unreadable to it.
#[cfg(unix)]
fn unprivileged(args: &[&str]) -> Command {
    use std::os::unix::process::CommandExt;
    let mut command = command(args);
    // SAFETY: getuid, setgroups, setgid and setuid are async-signal-safe.
    unsafe {
        command.pre_exec(|| {
            if libc::getuid() == 0
                && (libc::setgroups(0, std::ptr::null()) != 0
                    || libc::setgid(65534) != 0
                    || libc::setuid(65534) != 0)
            {
                return Err(std::io::Error::last_os_error());
            }
            Ok(())
        });
    }
    command
}

#[cfg(unix)]
#[test]
fn d16_an_unreadable_subfolder_fails_alone_and_the_others_complete() {
    use std::os::unix::fs::PermissionsExt;
    let (dir, recs) = records_folder("d16");
    let locked = recs.join("locked");
    fs::create_dir(&locked).unwrap();
    fs::copy(recs.join("ranger_vi.mcap"), locked.join("hidden.mcap")).unwrap();
    fs::set_permissions(&locked, fs::Permissions::from_mode(0o000)).unwrap();
    for d in [&dir, &recs] {
        fs::set_permissions(d, fs::Permissions::from_mode(0o777)).unwrap();
    }
    let out = dir.join("batch");
    let output = within(
        unprivileged(&[
            "batch",
            path_str(&recs),
            "--spec",
            SPEC,
            "--out",
            path_str(&out),
        ]),
        60,
    );
    let summary = fs::read_to_string(out.join("summary.json"));
    fs::set_permissions(&locked, fs::Permissions::from_mode(0o755)).unwrap();
    assert_eq!(code(&output), 4, "{}", stderr(&output));
    let summary: serde_json::Value = serde_json::from_str(&summary.unwrap()).unwrap();
    let rows = summary["records"].as_array().unwrap();
    assert_eq!(rows.len(), 5, "{summary}");
    let failed: Vec<&serde_json::Value> = rows.iter().filter(|r| r["status"] == "failed").collect();
    assert_eq!(failed.len(), 1, "{summary}");
    assert_eq!(failed[0]["record"], "locked");
    assert!(
        failed[0]["error"]
            .as_str()
            .unwrap()
            .contains("cannot be read"),
        "{summary}"
    );
    fs::set_permissions(&locked, fs::Permissions::from_mode(0o000)).unwrap();
    let out = dir.join("qualify");
    let output = within(
        unprivileged(&["qualify", path_str(&recs), "--out", path_str(&out)]),
        60,
    );
    fs::set_permissions(&locked, fs::Permissions::from_mode(0o755)).unwrap();
    assert_eq!(code(&output), 4, "{}", stderr(&output));
    assert!(stderr(&output).contains("locked"), "{}", stderr(&output));
    assert!(out.join("report.md").is_file());
}

/// The 25-byte MCAP of D3 and a Statistics-inflated MCAP of D4, written into `dir`.
fn hostile_mcaps(dir: &Path) {
    let mut d3 = mcap::MAGIC.to_vec();
    d3.push(0x01);
    d3.extend_from_slice(&8u64.to_le_bytes());
    d3.extend_from_slice(&u32::MAX.to_le_bytes());
    d3.extend_from_slice(b"beco");
    fs::write(dir.join("d3.mcap"), &d3).unwrap();
    let sample = dir.parent().unwrap().join("d4-source.mcap");
    let made = beco(&[
        "synth",
        SPEC,
        "--schema",
        "sample",
        "--out",
        path_str(&sample),
    ]);
    assert!(made.status.success(), "{}", stderr(&made));
    let mut bytes = fs::read(&sample).unwrap();
    fs::remove_file(&sample).unwrap();
    let (at, _, _) = summary_records(&bytes)
        .into_iter()
        .find(|&(_, opcode, _)| opcode == 0x0B)
        .unwrap();
    let map = at + 9 + 42;
    let len = u32::from_le_bytes(bytes[map..map + 4].try_into().unwrap()) as usize;
    for entry in (map + 4..map + 4 + len).step_by(10) {
        bytes[entry + 2..entry + 10].copy_from_slice(&(1u64 << 28).to_le_bytes());
    }
    clear_summary_crc(&mut bytes);
    fs::write(dir.join("d4.mcap"), &bytes).unwrap();
}

fn summary_rows(out: &Path) -> Vec<serde_json::Value> {
    let text = fs::read_to_string(out.join("summary.json")).unwrap();
    let summary: serde_json::Value = serde_json::from_str(&text).unwrap();
    summary["records"].as_array().unwrap().clone()
}

#[test]
fn d5_a_batch_with_d3_and_d4_records_completes_under_a_memory_limit() {
    let (dir, recs) = records_folder("d5");
    let out = dir.join("out");
    let args = [
        "batch",
        path_str(&recs),
        "--spec",
        SPEC,
        "--out",
        path_str(&out),
    ];
    let first = beco_limited(&args, LIMIT);
    assert_eq!(code(&first), 0, "{}", stderr(&first));
    hostile_mcaps(&recs);
    let second = beco_limited(&args, LIMIT);
    assert_eq!(code(&second), 4, "{}", stderr(&second));
    let rows = summary_rows(&out);
    assert_eq!(rows.len(), 6);
    for row in &rows {
        let failed = row["record"] == "d3.mcap";
        assert_eq!(row["status"] == "failed", failed, "{row}");
    }
}

#[test]
fn d5_an_interrupted_batch_leaves_the_previous_summaries_in_place() {
    let (dir, recs) = records_folder("d5-kill");
    let out = dir.join("out");
    let args = [
        "batch",
        path_str(&recs),
        "--spec",
        SPEC,
        "--out",
        path_str(&out),
    ];
    let first = beco(&args);
    assert_eq!(code(&first), 0, "{}", stderr(&first));
    let before = fs::read(out.join("summary.json")).unwrap();
    // A record long enough (200 000 samples a channel) to be killed in the middle of.
    let big = recs.join("long.mcap");
    let made = beco(&[
        "synth",
        SPEC,
        "--rate",
        "20000",
        "--duration",
        "10",
        "--out",
        path_str(&big),
    ]);
    assert!(made.status.success(), "{}", stderr(&made));
    let mut child = command(&args).spawn().unwrap();
    std::thread::sleep(std::time::Duration::from_millis(300));
    child.kill().unwrap();
    child.wait().unwrap();
    assert_eq!(fs::read(out.join("summary.json")).unwrap(), before);
    assert!(out.join("summary.csv").is_file());
    // The killed run left no lock: the next run goes ahead and resumes.
    let third = beco(&args);
    assert_eq!(code(&third), 0, "{}", stderr(&third));
    assert_eq!(summary_rows(&out).len(), 5);
}

#[cfg(unix)]
#[test]
fn d11_a_second_run_into_a_folder_in_use_is_refused_with_a_clear_message() {
    let (dir, recs) = records_folder("d11");
    let out = dir.join("out");
    fs::create_dir_all(&out).unwrap();
    // Another run holds the folder (as a running beco does).
    let held = fs::File::open(&out).unwrap();
    #[cfg(unix)]
    {
        use std::os::unix::io::AsRawFd;
        // SAFETY: flock on a descriptor `held` owns.
        assert_eq!(unsafe { libc::flock(held.as_raw_fd(), libc::LOCK_EX) }, 0);
    }
    let args = [
        "batch",
        path_str(&recs),
        "--spec",
        SPEC,
        "--out",
        path_str(&out),
    ];
    let refused = beco(&args);
    assert_eq!(code(&refused), 2, "{}", stderr(&refused));
    assert!(
        stderr(&refused).contains("in use by another beco run"),
        "{}",
        stderr(&refused)
    );
    assert_eq!(fs::read_dir(&out).unwrap().count(), 0, "nothing written");
    let refused = beco(&["qualify", path_str(&recs), "--out", path_str(&out)]);
    assert_eq!(code(&refused), 2, "{}", stderr(&refused));
    drop(held);
    let ran = beco(&args);
    assert_eq!(code(&ran), 0, "{}", stderr(&ran));
    // Two at once: one of them is refused, the other completes; no record is marked
    // failed and every folder is whole.
    let out = dir.join("both");
    let a = command(
        &args[..4]
            .iter()
            .copied()
            .chain(["--out", path_str(&out)])
            .collect::<Vec<_>>(),
    )
    .spawn()
    .unwrap();
    let b = beco(
        &args[..4]
            .iter()
            .copied()
            .chain(["--out", path_str(&out)])
            .collect::<Vec<_>>(),
    );
    let a = a.wait_with_output().unwrap();
    for output in [&a, &b] {
        assert!([0, 2].contains(&code(output)), "{}", stderr(output));
    }
    let rows = summary_rows(&out);
    assert!(rows.iter().all(|r| r["status"] == "ok"), "{rows:?}");
}

/// The shipped Ranger spec with `edit` applied to its text, written as `DIR/NAME`.
fn edited_spec(dir: &Path, name: &str, edit: impl Fn(&str) -> String) -> PathBuf {
    let text = fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join(SPEC)).unwrap();
    let path = dir.join(name);
    fs::write(&path, edit(&text)).unwrap();
    path
}

/// The spec's `[[sensors]]` entry of `name`, as text.
fn sensor_entry(text: &str, name: &str) -> String {
    let start = text
        .find(&format!("[[sensors]]\nname = \"{name}\""))
        .unwrap();
    let end = text[start + 1..]
        .find("\n\n")
        .map_or(text.len(), |e| start + 1 + e);
    text[start..end].to_string() + "\n\n"
}

#[test]
fn d7_a_duplicated_sensor_entry_is_refused_with_file_line_and_problem() {
    let dir = fresh_dir("d7");
    let record = shipped("ranger_vi.mcap");
    let same_name = edited_spec(&dir, "same_name.toml", |t| {
        let entry = sensor_entry(t, "ch12");
        t.replacen(&entry, &(entry.clone() + &entry), 1)
    });
    let same_topic = edited_spec(&dir, "same_topic.toml", |t| {
        let entry = sensor_entry(t, "ch12");
        let copy = entry.replace("name = \"ch12\"", "name = \"ch12_again\"");
        t.replacen(&entry, &(entry.clone() + &copy), 1)
    });
    for (spec, problem) in [
        (&same_name, "another sensor has the same name"),
        (&same_topic, "its topic /accel/ch12 is also sensor `ch12`'s"),
    ] {
        let output = beco(&["deconvolve", path_str(&record), "--spec", path_str(spec)]);
        assert_eq!(code(&output), 3, "{}", stderr(&output));
        let file = spec.file_name().unwrap().to_str().unwrap();
        let message = stderr(&output);
        assert!(
            message.contains(&format!("{file}:")) && message.contains(problem),
            "{message}"
        );
        assert!(stdout(&output).is_empty(), "no torque printed");
    }
}

/// The largest |value| of a CSV record's column.
fn column_peak(path: &Path, column: &str) -> f64 {
    let text = fs::read_to_string(path).unwrap();
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let at = header.iter().position(|h| *h == column).unwrap();
    lines
        .map(|l| l.split(',').nth(at).unwrap().parse::<f64>().unwrap().abs())
        .fold(0.0, f64::max)
}

#[test]
fn d8_a_band_above_the_records_nyquist_is_lowered_with_numbers_not_turned_into_noise() {
    let dir = fresh_dir("d8");
    let record = dir.join("r100.csv");
    // Another vehicle than the interpreting model (no inverse crime).
    let synth = beco(&[
        "synth",
        "specs/test_vehicles/ranger_perturbed.toml",
        "--rate",
        "100",
        "--duration",
        "3",
        "--seed",
        "8",
        "--out",
        path_str(&record),
    ]);
    assert_eq!(code(&synth), 0, "{}", stderr(&synth));
    let truth = column_peak(&record, "truth_torque_in_lb");
    let output = beco(&[
        "deconvolve",
        path_str(&record),
        "--spec",
        SPEC,
        "--format",
        "json",
    ]);
    assert_eq!(code(&output), 0, "{}", stderr(&output));
    let message = stderr(&output);
    assert!(
        message.contains("3/4 of the record's Nyquist frequency 50.0000 Hz")
            && message.contains("recovered in 0–37.5000 Hz only")
            && message.contains("sample at 533.3333 Hz or more"),
        "{message}"
    );
    let row: serde_json::Value = serde_json::from_str(&stdout(&output)).unwrap();
    let peak = row["torque_peak_in_lb"].as_f64().unwrap();
    // Before: 0.5 in·lb against a truth of 10⁴ (λ chosen on noise taken from the band).
    assert!(
        (peak / truth - 1.0).abs() < 0.5,
        "peak {peak} in·lb against the truth {truth}"
    );
    // A band that lies wholly above what the record can give is refused.
    let output = beco(&[
        "deconvolve",
        path_str(&record),
        "--spec",
        SPEC,
        "--band",
        "40:200",
    ]);
    assert_eq!(code(&output), 3, "{}", stderr(&output));
    assert!(
        stderr(&output).contains("the band must lie below 37.5000 Hz"),
        "{}",
        stderr(&output)
    );
}

#[test]
fn d9_samples_beyond_any_converter_are_refused_not_written_as_inf() {
    let dir = fresh_dir("d9");
    let record = dir.join("huge.csv");
    let mut text = String::from("time_s,ch12,ch11\n");
    for n in 0..400 {
        let a = if n == 200 { "1e308" } else { "0.01" };
        text += &format!("{:.6},{a},0.01\n", n as f64 / 4000.0);
    }
    fs::write(&record, text).unwrap();
    let out = dir.join("theta.csv");
    let output = beco(&[
        "replay",
        path_str(&record),
        "--spec",
        SPEC,
        "--out",
        path_str(&out),
    ]);
    assert_eq!(code(&output), 3, "{}", stderr(&output));
    let message = stderr(&output);
    assert!(
        message.contains("huge.csv") && message.contains("beyond any accelerometer's range"),
        "{message}"
    );
    assert!(!stdout(&output).contains("Problems: none"));
    assert!(!out.exists(), "nothing written");
}

#[test]
fn d12_an_output_that_is_an_input_is_refused_before_anything_is_written() {
    let dir = fresh_dir("d12");
    let record = dir.join("r.mcap");
    fs::copy(shipped("ranger_vi.mcap"), &record).unwrap();
    let before = fs::read(&record).unwrap();
    // The same file by another spelling of its path.
    let spelled = dir.join(".").join("r.mcap");
    let output = beco(&[
        "deconvolve",
        path_str(&record),
        "--spec",
        SPEC,
        "--out",
        path_str(&spelled),
    ]);
    assert_eq!(code(&output), 2, "{}", stderr(&output));
    assert!(
        stderr(&output).contains("this output is an input"),
        "{}",
        stderr(&output)
    );
    assert!(stdout(&output).is_empty());
    assert_eq!(fs::read(&record).unwrap(), before, "the input is untouched");
    let csv = dir.join("s.csv");
    let synth = beco(&["synth", SPEC, "--out", path_str(&csv)]);
    assert_eq!(code(&synth), 0, "{}", stderr(&synth));
    let before = fs::read(&csv).unwrap();
    let output = beco(&["replay", path_str(&csv), "--out", path_str(&csv)]);
    assert_eq!(code(&output), 2, "{}", stderr(&output));
    assert_eq!(fs::read(&csv).unwrap(), before, "the input is untouched");
    // synth --out onto its own spec.
    let spec = dir.join("spec.toml");
    fs::copy(SPEC, &spec).unwrap();
    let output = beco(&["synth", path_str(&spec), "--out", path_str(&spec)]);
    assert_eq!(code(&output), 2, "{}", stderr(&output));
}

#[test]
fn d13_two_records_of_one_name_get_two_outputs() {
    let dir = fresh_dir("d13");
    for (folder, flight) in [("a", "ranger_vi.mcap"), ("b", "ranger_vii.mcap")] {
        fs::create_dir_all(dir.join(folder)).unwrap();
        fs::copy(shipped(flight), dir.join(folder).join("r.mcap")).unwrap();
    }
    let out = dir.join("t.csv");
    let output = beco(&[
        "deconvolve",
        path_str(&dir.join("a/r.mcap")),
        path_str(&dir.join("b/r.mcap")),
        "--spec",
        SPEC,
        "--out",
        path_str(&out),
    ]);
    assert_eq!(code(&output), 0, "{}", stderr(&output));
    let a = fs::read(dir.join("t_a_r.csv")).unwrap();
    let b = fs::read(dir.join("t_b_r.csv")).unwrap();
    assert_ne!(a, b, "each record has its own torque");
    assert!(!dir.join("t_r.csv").exists());
}

#[test]
fn d14_a_rate_times_duration_beyond_the_limit_is_refused_up_front_with_the_way_around() {
    let dir = fresh_dir("d14");
    let output = beco_limited(
        &[
            "synth",
            SPEC,
            "--rate",
            "1e9",
            "--duration",
            "10",
            "--out",
            path_str(&dir.join("big.csv")),
        ],
        LIMIT,
    );
    assert_eq!(code(&output), 2, "{}", stderr(&output));
    let message = stderr(&output);
    assert!(
        message.contains("1.000e10 samples per channel")
            && message.contains("rate × duration ≤ 10000000"),
        "{message}"
    );
}

#[test]
fn d15_outputs_that_cannot_be_written_exit_2_before_any_result_is_printed() {
    let dir = fresh_dir("d15");
    let missing = dir.join("missing");
    let runs: [&[&str]; 4] = [
        &[
            "modes",
            SPEC,
            "--plot",
            &format!("{}/m.svg", path_str(&missing)),
        ],
        &[
            "simulate",
            SPEC,
            "--input",
            "41",
            "--force",
            "step:1",
            "--output",
            "43",
            "--out",
            &format!("{}/s.csv", path_str(&missing)),
        ],
        &[
            "deconvolve",
            "flight_data/ranger_vi.mcap",
            "--spec",
            SPEC,
            "--out",
            &format!("{}/t.csv", path_str(&missing)),
        ],
        &[
            "batch",
            "flight_data/ranger_vi.mcap",
            "--spec",
            SPEC,
            "--out",
            "Cargo.toml",
        ],
    ];
    for args in runs {
        let output = beco(args);
        assert_eq!(code(&output), 2, "{args:?}: {}", stderr(&output));
        assert!(stdout(&output).is_empty(), "{args:?}: {}", stdout(&output));
    }
    // A spec without [reference] to compare with: a usage error, nothing printed.
    let spec = edited_spec(&dir, "no_reference.toml", |t| {
        t[..t.find("\n[reference]").unwrap()].to_string()
    });
    let output = beco(&["modes", path_str(&spec), "--compare"]);
    assert_eq!(code(&output), 2, "{}", stderr(&output));
    assert!(stdout(&output).is_empty());
    assert!(stderr(&output).contains("[reference]"));
}

#[cfg(unix)]
#[test]
fn d15_a_read_only_output_folder_is_refused_before_any_record_is_read() {
    use std::os::unix::fs::PermissionsExt;
    let dir = fresh_dir("d15-ro");
    fs::set_permissions(&dir, fs::Permissions::from_mode(0o777)).unwrap();
    let out = dir.join("out");
    fs::create_dir_all(&out).unwrap();
    fs::set_permissions(&out, fs::Permissions::from_mode(0o555)).unwrap();
    // The read-only folder itself, and a folder still to be made inside it.
    for target in [out.clone(), out.join("new")] {
        let output = within(
            unprivileged(&[
                "batch",
                "flight_data/ranger_vi.mcap",
                "--spec",
                SPEC,
                "--out",
                path_str(&target),
            ]),
            60,
        );
        let message = stderr(&output);
        assert_eq!(code(&output), 2, "{target:?}: {message}");
        assert!(
            message.contains("cannot be written") && !message.contains("ranger_vi"),
            "{target:?}: {message}"
        );
    }
    fs::set_permissions(&out, fs::Permissions::from_mode(0o755)).unwrap();
}

#[test]
fn d18_a_missing_file_is_named_once_with_its_os_error_once() {
    let output = beco(&["replay", "no/such/record.mcap"]);
    assert_eq!(code(&output), 3, "{}", stderr(&output));
    let message = stderr(&output);
    assert_eq!(message.matches("os error 2").count(), 1, "{message}");
    assert_eq!(message.matches("record.mcap").count(), 1, "{message}");
}

#[test]
fn replay_offers_only_the_summary_formats_it_has() {
    let output = beco(&["replay", "--help"]);
    assert!(
        stdout(&output).contains("[possible values: table, json]"),
        "{}",
        stdout(&output)
    );
}

#[test]
fn d17_a_wav_tape_is_read_by_deconvolve_and_qualify_with_the_specs_sensor_names() {
    let dir = fresh_dir("d17");
    let tapes = dir.join("tapes");
    fs::create_dir_all(&tapes).unwrap();
    for seed in ["6", "7"] {
        let tape = tapes.join(format!("tape{seed}.wav"));
        let synth = beco(&[
            "synth",
            "specs/test_vehicles/ranger_perturbed.toml",
            "--seed",
            seed,
            "--out",
            path_str(&tape),
        ]);
        assert_eq!(code(&synth), 0, "{}", stderr(&synth));
    }
    let tape = tapes.join("tape6.wav");
    let output = beco(&[
        "deconvolve",
        path_str(&tape),
        "--spec",
        SPEC,
        "--format",
        "json",
    ]);
    assert_eq!(code(&output), 0, "{}", stderr(&output));
    let row: serde_json::Value = serde_json::from_str(&stdout(&output)).unwrap();
    let peak = row["torque_peak_in_lb"].as_f64().unwrap();
    assert!(peak.is_finite() && peak > 1000.0, "{row}");
    // Named otherwise: the names must be the spec's sensors.
    let output = beco(&[
        "deconvolve",
        path_str(&tape),
        "--spec",
        SPEC,
        "--channels",
        "a,b",
    ]);
    assert_eq!(code(&output), 3, "{}", stderr(&output));
    assert!(stderr(&output).contains("no channel for sensor ch12"));
    let out = dir.join("q");
    let output = beco(&[
        "qualify",
        path_str(&tapes),
        "--out",
        path_str(&out),
        "--plots",
        "none",
    ]);
    assert_eq!(code(&output), 0, "{}", stderr(&output));
    assert!(stderr(&output).contains("qualify: 2 record(s)"));
}

/// A two-channel 16-bit WAV of `frames` samples at 4000 Hz: a decaying 60 Hz tone.
fn pcm16_wav(path: &Path, frames: usize) {
    let spec = hound::WavSpec {
        channels: 2,
        sample_rate: 4000,
        bits_per_sample: 16,
        sample_format: hound::SampleFormat::Int,
    };
    let mut writer = hound::WavWriter::create(path, spec).unwrap();
    for n in 0..frames {
        let t = n as f64 / 4000.0;
        let a = 8000.0 * (-4.0 * t).exp() * (2.0 * std::f64::consts::PI * 60.0 * t).sin();
        writer.write_sample(a as i16).unwrap();
        writer.write_sample((0.8 * a) as i16).unwrap();
    }
    writer.finalize().unwrap();
}

#[test]
fn d17_srs_of_a_16_bit_wav_takes_its_full_scale() {
    let dir = fresh_dir("d17-srs");
    let wav = dir.join("pcm16.wav");
    pcm16_wav(&wav, 4000);
    let args = ["srs", path_str(&wav), "--spec", SPEC, "--format", "json"];
    let output = beco(&args);
    assert_eq!(code(&output), 3, "{}", stderr(&output));
    assert!(
        stderr(&output).contains("--full-scale"),
        "{}",
        stderr(&output)
    );
    let mut with_scale = args.to_vec();
    with_scale.extend(["--full-scale", "0.25"]);
    let output = beco(&with_scale);
    assert_eq!(code(&output), 0, "{}", stderr(&output));
    // Twice the full scale, twice the spectrum (the scale is applied, not ignored).
    let mut doubled = args.to_vec();
    doubled.extend(["--full-scale", "0.5"]);
    let spectrum = |output: &Output| -> f64 {
        let value: serde_json::Value = serde_json::from_str(&stdout(output)).unwrap();
        value["signals"][0]["maximax"]
            .as_array()
            .map(|a| a.iter().map(|v| v.as_f64().unwrap()).fold(0.0, f64::max))
            .unwrap_or_else(|| panic!("{value}"))
    };
    let twice = beco(&doubled);
    assert_eq!(code(&twice), 0, "{}", stderr(&twice));
    let ratio = spectrum(&twice) / spectrum(&output);
    assert!((ratio - 2.0).abs() < 1e-9, "{ratio}");
}

#[test]
fn d18_a_stiffness_of_1e300_is_blamed_on_the_stiffness_spread_too() {
    let dir = fresh_dir("d18-k");
    let spec = edited_spec(&dir, "k300.toml", |t| {
        t.replacen("k = 0.1360e10", "k = 1e300", 1)
    });
    let output = beco(&["modes", path_str(&spec)]);
    assert_eq!(code(&output), 3, "{}", stderr(&output));
    let message = stderr(&output);
    assert!(
        message.contains("k300.toml")
            && message.contains("the largest ω² is")
            && message.contains("a spring many orders of magnitude stiffer than the others"),
        "{message}"
    );
}

#[test]
fn d18_an_output_folder_that_is_the_input_folder_is_named_as_such() {
    let (dir, recs) = records_folder("d18-out");
    for command in ["qualify", "batch"] {
        let mut args = vec![command, path_str(&recs), "--out", path_str(&recs)];
        if command == "batch" {
            args.extend(["--spec", SPEC]);
        }
        let output = beco(&args);
        assert_eq!(code(&output), 2, "{}", stderr(&output));
        assert!(
            stderr(&output).contains("this output is an input"),
            "{}",
            stderr(&output)
        );
    }
    let _ = fs::remove_dir_all(dir);
}

#[test]
fn a_csv_records_truth_channels_keep_their_units_and_are_not_clipped() {
    let dir = fresh_dir("truth-units");
    let csv = dir.join("r.csv");
    let synth = beco(&["synth", SPEC, "--out", path_str(&csv)]);
    assert_eq!(code(&synth), 0, "{}", stderr(&synth));
    let output = beco(&["replay", path_str(&csv), "--format", "json"]);
    assert_eq!(code(&output), 0, "{}", stderr(&output));
    let summary: serde_json::Value = serde_json::from_str(&stdout(&output)).unwrap();
    assert_eq!(summary["problems"], serde_json::json!([]), "{summary}");
    let mcap = dir.join("r.mcap");
    let output = beco(&[
        "replay",
        path_str(&csv),
        "--spec",
        SPEC,
        "--out",
        path_str(&mcap),
    ]);
    assert_eq!(code(&output), 0, "{}", stderr(&output));
    let output = beco(&["replay", path_str(&mcap), "--format", "json"]);
    let summary: serde_json::Value = serde_json::from_str(&stdout(&output)).unwrap();
    let unit = |name: &str| {
        summary["channels"]
            .as_array()
            .unwrap()
            .iter()
            .find(|c| c["name"].as_str().unwrap().contains(name))
            .map(|c| c["unit"].clone())
    };
    assert_eq!(unit("truth_torque"), Some(serde_json::json!("in*lb")));
    assert_eq!(unit("truth_theta43"), Some(serde_json::json!("rad/s^2")));
    assert_eq!(unit("ch12"), Some(serde_json::json!("g")));
}

#[test]
fn qualify_reports_a_records_clipping_as_replay_and_batch_do() {
    let record = shipped("ranger_ix.mcap");
    let replay = beco(&["replay", path_str(&record)]);
    assert!(stdout(&replay).contains("saturated"), "{}", stdout(&replay));
    let dir = fresh_dir("ix");
    let output = beco(&[
        "qualify",
        path_str(&record),
        path_str(&shipped("ranger_vi.mcap")),
        "--out",
        path_str(&dir.join("q")),
        "--plots",
        "none",
    ]);
    assert_eq!(code(&output), 0, "{}", stderr(&output));
    assert!(
        stderr(&output).contains("ranger_ix.mcap: saturated samples"),
        "{}",
        stderr(&output)
    );
}

#[test]
fn simulate_takes_the_torque_deconvolve_wrote() {
    let dir = fresh_dir("force");
    let torque = dir.join("torque.csv");
    let output = beco(&[
        "deconvolve",
        path_str(&shipped("ranger_vi.mcap")),
        "--spec",
        SPEC,
        "--out",
        path_str(&torque),
    ]);
    assert_eq!(code(&output), 0, "{}", stderr(&output));
    let args = [
        "simulate",
        "specs/surveyor_final.toml",
        "--input",
        "gimbal_block",
        "--force",
        path_str(&torque),
        "--output",
        "field_joint",
    ];
    let output = beco(&args);
    assert_eq!(code(&output), 0, "{}", stderr(&output));
    let mut two = args.to_vec();
    two.extend(["--force-columns", "torque_41_in_lb,no_such"]);
    let output = beco(&two);
    assert_eq!(code(&output), 3, "{}", stderr(&output));
    assert!(stderr(&output).contains("no column `no_such`"));
}

#[test]
fn several_records_with_one_failing_exit_4_with_the_others_done() {
    let dir = fresh_dir("partial");
    let bad = dir.join("bad.csv");
    fs::write(&bad, "time_s,ch12\n0,1\n").unwrap();
    let output = beco(&[
        "deconvolve",
        path_str(&shipped("ranger_vi.mcap")),
        path_str(&bad),
        "--spec",
        SPEC,
    ]);
    assert_eq!(code(&output), 4, "{}", stderr(&output));
    assert!(stdout(&output).contains("ranger_vi.mcap"));
}

#[test]
fn d15_qualify_checks_its_options_and_record_count_before_any_record_is_processed() {
    let dir = fresh_dir("d15-q");
    let out = path_str(&dir.join("q")).to_string();
    for (flags, expected) in [
        (vec!["--q=-1"], "Q"),
        (vec!["--margin-db", "nan"], "margin NaN dB"),
        (vec!["--segments", "0"], "segment"),
        (vec!["flight_data/ranger_vi.mcap"], "--envelope max"),
    ] {
        let mut args = vec!["qualify", "--out", &out, "--plots", "none"];
        args.extend(flags.iter().copied());
        let output = beco(&args);
        assert_eq!(code(&output), 2, "{flags:?}: {}", stderr(&output));
        let message = stderr(&output);
        assert!(message.contains(expected), "{flags:?}: {message}");
        assert!(
            !message.contains("[1/"),
            "{flags:?}: processed first: {message}"
        );
    }
    let output = beco(&[
        "qualify",
        "--out",
        &out,
        "--plots",
        "none",
        "--shaker-accel",
        "0.001",
    ]);
    assert_eq!(code(&output), 3, "{}", stderr(&output));
    assert!(stderr(&output).contains("exceeds the shaker limit"));
}

/// The input the 20-minute run of the `mcap` fuzz target found (after 107,318
/// executions): an attachment whose data length leaves no room for its CRC, on which the
/// mcap crate sliced past the record and panicked (exit 101).
#[test]
fn an_attachment_without_room_for_its_crc_is_refused_not_a_panic() {
    let hex = [
        "894d434150300d0a010800000000000000000000000000000009410000000000",
        "000002000000000000000100000000000000060000006d7946696c6518000000",
        "6170706c69636174696f6e2f6f637465742d73747265616d0300000000000000",
        "0102082400000000000000001400000000000000000000000000000000000000",
        "00000000b0c9c46f894d43415000000000100000000000b0c9c46f894d434150",
        "300d0a",
    ]
    .concat();
    let bytes: Vec<u8> = (0..hex.len())
        .step_by(2)
        .map(|i| u8::from_str_radix(&hex[i..i + 2], 16).unwrap())
        .collect();
    let dir = fresh_dir("fuzz-attachment");
    let path = dir.join("crash.mcap");
    fs::write(&path, &bytes).unwrap();
    let output = beco(&["replay", path_str(&path)]);
    assert_eq!(code(&output), 3, "{}", stderr(&output));
    assert!(
        stderr(&output).contains("attachment record"),
        "{}",
        stderr(&output)
    );
}

/// A command whose files may grow to `limit_bytes` at most (`ulimit -f`), with SIGXFSZ
/// ignored, so that a write beyond it fails as on a full disk (EFBIG), after the
/// output checks, which write nothing, have passed.
#[cfg(unix)]
fn file_size_limited(args: &[&str], limit_bytes: u64) -> Command {
    use std::os::unix::process::CommandExt;
    let mut command = command(args);
    // SAFETY: signal and setrlimit are async-signal-safe; nothing else runs before exec.
    unsafe {
        command.pre_exec(move || {
            let limit = libc::rlimit {
                rlim_cur: limit_bytes as libc::rlim_t,
                rlim_max: limit_bytes as libc::rlim_t,
            };
            if libc::signal(libc::SIGXFSZ, libc::SIG_IGN) == libc::SIG_ERR
                || libc::setrlimit(libc::RLIMIT_FSIZE, &limit) != 0
            {
                return Err(std::io::Error::last_os_error());
            }
            Ok(())
        });
    }
    command
}

/// Every kind of output, written when the disk fills after the checks: exit 5 (an
/// output that cannot be written, not 1, an internal failure), the file named, and no
/// half-written file under the output's name.
#[cfg(unix)]
#[test]
fn a_write_that_fails_after_the_checks_exits_5_naming_the_file() {
    let dir = fresh_dir("full");
    let at = |name: &str| path_str(&dir.join(name)).to_string();
    let record = "flight_data/ranger_vi.mcap";
    let runs: Vec<(Vec<String>, &str)> = vec![
        (
            vec![
                "deconvolve".into(),
                record.into(),
                "--spec".into(),
                SPEC.into(),
                "--out".into(),
                at("t.csv"),
            ],
            "t.csv",
        ),
        (
            vec!["replay".into(), record.into(), "--out".into(), at("r.csv")],
            "r.csv",
        ),
        (
            vec![
                "synth".into(),
                SPEC.into(),
                "--duration".into(),
                "1".into(),
                "--out".into(),
                at("s.mcap"),
            ],
            "s.mcap",
        ),
        (
            vec!["modes".into(), SPEC.into(), "--plot".into(), at("m.svg")],
            "m.svg",
        ),
        (
            vec![
                "qualify".into(),
                record.into(),
                "flight_data/ranger_vii.mcap".into(),
                "--out".into(),
                at("q"),
            ],
            "q",
        ),
        (
            vec![
                "batch".into(),
                record.into(),
                "--spec".into(),
                SPEC.into(),
                "--out".into(),
                at("b"),
            ],
            "b",
        ),
    ];
    for (args, name) in runs {
        let args: Vec<&str> = args.iter().map(String::as_str).collect();
        let output = within(file_size_limited(&args, 2000), 120);
        let message = stderr(&output);
        assert_eq!(code(&output), 5, "{args:?}: {message}");
        assert!(
            message.contains(&at(name)) && message.contains("cannot be written"),
            "{args:?}: {message}"
        );
        if !name.contains('.') {
            continue; // a folder: the files that fit are whole, each renamed into place
        }
        assert!(!dir.join(name).exists(), "{args:?}: a half-written {name}");
    }
    fs::remove_dir_all(&dir).unwrap();
}

/// D2 under the memory limit: a 1 MHz × 1.5 s record (1.5 × 10⁶ samples) is
/// deconvolved within 4 GiB of address space and 120 s of CPU, to the torque that the
/// same flight sampled at 20 kHz gives. (The end-of-record fit kept each basis
/// function's continuation past the end, 16 bytes per sample per function: 2.2 GB
/// resident, and an abort, exit 134, under the limit; before that the bias was
/// recomputed per sample, over 120 s.)
#[test]
fn d2_a_megahertz_record_is_deconvolved_within_4_gib() {
    let dir = fresh_dir("d2-memory");
    let flight = |rate: &str, name: &str| {
        let record = dir.join(name);
        // Another vehicle than the interpreting model (no inverse crime).
        let made = beco(&[
            "synth",
            "specs/test_vehicles/ranger_perturbed.toml",
            "--rate",
            rate,
            "--duration",
            "1.5",
            "--seed",
            "2",
            "--out",
            path_str(&record),
        ]);
        assert_eq!(code(&made), 0, "{}", stderr(&made));
        record
    };
    let peak = |output: &Output| {
        assert_eq!(code(output), 0, "{}", stderr(output));
        let row: serde_json::Value = serde_json::from_str(&stdout(output)).unwrap();
        row["torque_peak_in_lb"].as_f64().unwrap()
    };
    let fast = flight("1e6", "mhz.mcap");
    let slow = flight("20000", "k20.csv");
    let json = ["--spec", SPEC, "--format", "json"];
    let megahertz = peak(&beco_limited(
        &[&["deconvolve", path_str(&fast)][..], &json].concat(),
        LIMIT,
    ));
    let reference = peak(&beco(
        &[&["deconvolve", path_str(&slow)][..], &json].concat(),
    ));
    // 12,591 against 12,647 in·lb (the truth is 11,525: the nominal model is not the
    // flown vehicle, and the run warns that it does not explain the free response).
    assert!(
        (megahertz / reference - 1.0).abs() < 0.02,
        "1 MHz: {megahertz} in·lb, 20 kHz: {reference} in·lb"
    );
    let truth = column_peak(&slow, "truth_torque_in_lb");
    assert!(
        (megahertz / truth - 1.0).abs() < 0.15,
        "{megahertz} against the truth {truth}"
    );
    fs::remove_dir_all(&dir).unwrap();
}

/// D1's ζ = 0.5 on a 7 s record: the torque's noise band is 4 % of the steady torque
/// held to the record's end, and its peak, the largest of ~2,600 independent noise
/// values, was 3.9σ (17 %) above the truth with no warning. Now the run says by how
/// much noise lifts the peak, and the torque's level there, which is the truth's.
#[test]
fn d1_a_heavily_damped_records_noisy_peak_is_warned_about_with_the_level() {
    let dir = fresh_dir("d1-zeta");
    let spec = edited_spec(&dir, "z05.toml", |text| {
        text.replace("default_zeta = 0.01", "default_zeta = 0.5")
    });
    // Another vehicle, and another damping, than the interpreting model's.
    let perturbed = fs::read_to_string(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("specs/test_vehicles/ranger_perturbed.toml"),
    )
    .unwrap()
    .replace("default_zeta = 0.02", "default_zeta = 0.6");
    let vehicle = dir.join("vehicle.toml");
    fs::write(&vehicle, perturbed).unwrap();
    let record = dir.join("r.csv");
    let synth = beco(&[
        "synth",
        path_str(&vehicle),
        "--duration",
        "7",
        "--seed",
        "3",
        "--out",
        path_str(&record),
    ]);
    assert_eq!(code(&synth), 0, "{}", stderr(&synth));
    let truth = column_peak(&record, "truth_torque_in_lb");
    let output = beco_limited(
        &[
            "deconvolve",
            path_str(&record),
            "--spec",
            path_str(&spec),
            "--format",
            "json",
        ],
        LIMIT,
    );
    assert_eq!(code(&output), 0, "{}", stderr(&output));
    let row: serde_json::Value = serde_json::from_str(&stdout(&output)).unwrap();
    let peak = row["torque_peak_in_lb"].as_f64().unwrap();
    let message = stderr(&output);
    let number_after = |words: &str| -> f64 {
        let at = message.find(words).unwrap_or_else(|| panic!("{message}")) + words.len();
        let rest = &message[at..];
        rest[..rest.find(' ').unwrap()].parse().unwrap()
    };
    let lift = number_after("noise alone lifts the largest of so many by about ");
    let level = number_after("the torque averages ").abs();
    // 12,267 with a lift of 1,643 in·lb, level 10,460, against a truth of 10,492.
    assert!(peak / truth > 1.1, "peak {peak} against the truth {truth}");
    assert!(
        ((peak - lift) / truth - 1.0).abs() < 0.05 && (level / truth - 1.0).abs() < 0.02,
        "peak {peak}, lift {lift}, level {level} against the truth {truth}: {message}"
    );
    fs::remove_dir_all(&dir).unwrap();
}
