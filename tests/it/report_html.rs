//! `report.html`: one self-contained page (no script, nothing fetched), with report.md's
//! tables, every figure inline, the provenance (SHA-256 of the inputs computed here
//! independently, beco's version, the spec files), and the content fixes; rendered in
//! headless Chromium with no console message, a screenshot kept in `target/`.
//!
//! Chromium (Debian's `chromium`, installed by `.ci/run`) is looked for as `$CHROMIUM`,
//! `chromium` or `chromium-browser`. Without it the browser check says SKIPPED and the
//! rest still runs, unless `CI` is set: then a missing browser fails the test.

use sha2::{Digest, Sha256};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

const ROOT: &str = env!("CARGO_MANIFEST_DIR");

fn sha256(path: &Path) -> String {
    Sha256::digest(std::fs::read(path).unwrap())
        .iter()
        .map(|b| format!("{b:02x}"))
        .collect()
}

/// Values of `attribute="..."` in the page.
fn attribute_values<'a>(html: &'a str, attribute: &str) -> Vec<&'a str> {
    let key = format!(" {attribute}=\"");
    html.match_indices(&key)
        .filter_map(|(at, _)| {
            let rest = &html[at + key.len()..];
            rest.find('"').map(|end| &rest[..end])
        })
        .collect()
}

#[test]
fn report_html_is_self_contained_complete_and_renders_in_chromium() {
    let dir = std::env::temp_dir().join(format!("beco-report-html-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let run = Command::new(env!("CARGO_BIN_EXE_beco"))
        .current_dir(ROOT)
        .args(["qualify", "--out", dir.to_str().unwrap()])
        .output()
        .unwrap();
    assert!(
        run.status.success(),
        "{}",
        String::from_utf8_lossy(&run.stderr)
    );
    let html = std::fs::read_to_string(dir.join("report.html")).unwrap();
    let markdown = std::fs::read_to_string(dir.join("report.md")).unwrap();

    // Self-contained: no script, no external stylesheet, every source inline.
    for forbidden in ["<script", "<link", "@import", "url("] {
        assert!(!html.contains(forbidden), "report.html holds {forbidden}");
    }
    for source in attribute_values(&html, "src") {
        assert!(source.starts_with("data:"), "a fetched source: {source}");
    }
    for link in attribute_values(&html, "href") {
        assert!(!link.contains("://"), "a link off the page: {link}");
    }
    // report.md's tables and figures, and each flight's figure, are all there.
    let md_tables = markdown.lines().filter(|l| l.starts_with("|---")).count();
    assert_eq!(
        html.matches("<table>").count(),
        md_tables + 1,
        "+ provenance"
    );
    let flights = std::fs::read_dir(dir.join("flights"))
        .unwrap()
        .filter(|e| {
            e.as_ref()
                .unwrap()
                .path()
                .extension()
                .is_some_and(|x| x == "svg")
        })
        .count();
    assert_eq!(flights, 4);
    assert_eq!(
        html.matches("<svg").count(),
        2 + flights,
        "spec, transient, flights"
    );
    for heading in markdown.lines().filter_map(|l| l.strip_prefix("## ")) {
        assert!(
            html.contains(&format!("<h2>{heading}</h2>")),
            "section {heading}"
        );
    }
    // Provenance: the inputs' SHA-256, computed here, beco's version, the spec files.
    for input in [
        "flight_data/ranger_vi.mcap",
        "flight_data/ranger_ix.mcap",
        "specs/ranger_final.toml",
        "specs/surveyor_final.toml",
    ] {
        let digest = sha256(&Path::new(ROOT).join(input));
        assert!(html.contains(&digest), "no SHA-256 of {input}");
    }
    assert!(html.contains(concat!("beco ", env!("CARGO_PKG_VERSION"))));
    assert!(html.contains("<summary>spec file <code>specs/surveyor_final.toml</code>"));
    // Content: the envelope stated as lognormal, signed torque peaks, units on limits.
    assert!(html.contains("P95/50 normal tolerance limit of log₁₀ SRS (lognormal)"));
    assert!(
        markdown.contains("| [Ranger VI]") && markdown.contains(" | -9"),
        "signed (negative) torque peak in the flights table:\n{markdown}"
    );

    browser_check(&dir.join("report.html"));
    let _ = std::fs::remove_dir_all(&dir);
}

/// Chromium on PATH (or `$CHROMIUM`), if any.
fn chromium() -> Option<PathBuf> {
    if let Some(path) = std::env::var_os("CHROMIUM") {
        return Some(PathBuf::from(path));
    }
    let path = std::env::var_os("PATH")?;
    std::env::split_paths(&path)
        .flat_map(|dir| ["chromium", "chromium-browser"].map(|name| dir.join(name)))
        .find(|candidate| candidate.is_file())
}

/// Renders the page headless: no console message at all (the page has no script, so
/// any is an error: a failed load, a parse problem), and a screenshot.
fn browser_check(page: &Path) {
    let Some(browser) = chromium() else {
        assert!(
            std::env::var_os("CI").is_none(),
            "CI: chromium is not installed (.ci/run installs Debian's `chromium`)"
        );
        eprintln!("SKIPPED: the headless-Chromium render of report.html (no chromium on PATH; `apt-get install chromium`)");
        return;
    };
    let screenshot = Path::new(ROOT).join("target/report-html-screenshot.png");
    let _ = std::fs::remove_file(&screenshot);
    let profile = std::env::temp_dir().join(format!("beco-chromium-{}", std::process::id()));
    let mut child = Command::new(&browser)
        .args([
            "--headless",
            "--no-sandbox",
            "--disable-gpu",
            "--hide-scrollbars",
            "--no-first-run",
            "--enable-logging=stderr",
            "--v=0",
            "--window-size=1280,4000",
        ])
        .arg(format!("--user-data-dir={}", profile.display()))
        .arg(format!("--screenshot={}", screenshot.display()))
        .arg(format!("file://{}", page.display()))
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap_or_else(|e| panic!("{}: {e}", browser.display()));
    let deadline = Instant::now() + Duration::from_secs(180);
    while child.try_wait().unwrap().is_none() {
        if Instant::now() > deadline {
            let _ = child.kill();
            panic!("chromium did not finish rendering report.html in 180 s");
        }
        std::thread::sleep(Duration::from_millis(200));
    }
    let output = child.wait_with_output().unwrap();
    let _ = std::fs::remove_dir_all(&profile);
    let log = String::from_utf8_lossy(&output.stderr);
    let console: Vec<&str> = log.lines().filter(|l| l.contains("CONSOLE")).collect();
    assert!(
        console.is_empty(),
        "console messages:\n{}",
        console.join("\n")
    );
    let png = std::fs::read(&screenshot)
        .unwrap_or_else(|e| panic!("no screenshot ({e}); chromium said:\n{log}"));
    assert!(png.starts_with(b"\x89PNG"), "the screenshot is a PNG");
    eprintln!(
        "report.html rendered in {}; screenshot {}",
        browser.display(),
        screenshot.display()
    );
}
