//! The layers the imports show (see ARCHITECTURE.md), checked on the source text:
//!
//! 1. core — `units`, `model`, `modal`, `response`, `signal`, `shock`, `synthesis`,
//!    `update`:
//!    imports only the core, reads no file, parses no table, draws no plot, knows no flag,
//!    prints nothing;
//! 2. loading and output — `flight`, `io`, `plot`, `synth`: the core and each other;
//! 3. pipeline — everything below it (and `error`, which classifies every layer's
//!    errors);
//! 4. the CLI (`src/cli`, in the binary) on top; no library module names clap.
//!
//! Known exceptions are listed with their reason, and the list must be exact: a new
//! violation fails, and so does a fixed one left on the list.

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};
use std::process::Command;

const CORE: &[&str] = &[
    "units",
    "model",
    "schema",
    "modal",
    "response",
    "signal",
    "shock",
    "synthesis",
    "update",
];
const LOADING: &[&str] = &["flight", "io", "plot", "synth"];
const PIPELINE: &[&str] = &["pipeline", "error"];

/// The core in import order: each module imports only those before it (no circle).
const CORE_ORDER: &[&str] = &[
    "units",
    "signal",
    "model",
    "schema",
    "modal",
    "response",
    "shock",
    "synthesis",
    "update",
];

/// Known arrows against that order: (from, to, why), to be removed.
const CORE_BACK_ARROWS: &[(&str, &str, &str)] = &[];

fn src() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("src")
}

/// The `.rs` files of a top-level module (`name.rs` or the folder `name/`).
fn files_of(module: &str) -> Vec<PathBuf> {
    let file = src().join(format!("{module}.rs"));
    if file.is_file() {
        return vec![file];
    }
    let mut files = Vec::new();
    let mut stack = vec![src().join(module)];
    while let Some(dir) = stack.pop() {
        for entry in std::fs::read_dir(&dir).unwrap().flatten() {
            let path = entry.path();
            if path.is_dir() {
                stack.push(path);
            } else if path.extension().is_some_and(|e| e == "rs") {
                files.push(path);
            }
        }
    }
    files.sort();
    assert!(!files.is_empty(), "module {module} has no source");
    files
}

/// The code of a file without comments (doc examples may print; comments may name
/// anything) and without its `#[cfg(test)]` module (tests may read files).
fn code(path: &Path) -> String {
    let text = std::fs::read_to_string(path).unwrap();
    let text = match text.find("#[cfg(test)]\nmod tests") {
        Some(at) => &text[..at],
        None => &text[..],
    };
    text.lines()
        .map(|line| match line.find("//") {
            Some(at) => &line[..at],
            None => line,
        })
        .collect::<Vec<_>>()
        .join("\n")
}

/// The top-level modules a file names through `crate::`.
fn crate_modules(code: &str) -> BTreeSet<String> {
    code.match_indices("crate::")
        .map(|(at, _)| {
            code[at + 7..]
                .chars()
                .take_while(|c| c.is_ascii_alphanumeric() || *c == '_')
                .collect::<String>()
        })
        .filter(|m| !m.is_empty() && m.chars().next().is_some_and(|c| c.is_ascii_lowercase()))
        .collect()
}

fn relative(path: &Path) -> String {
    path.strip_prefix(src())
        .unwrap()
        .to_string_lossy()
        .replace('\\', "/")
}

fn check_layer(layer: &[&str], allowed: &[&[&str]]) -> Vec<String> {
    let allowed: BTreeSet<&str> = allowed.iter().flat_map(|l| l.iter().copied()).collect();
    let mut wrong = Vec::new();
    for module in layer {
        for file in files_of(module) {
            for used in crate_modules(&code(&file)) {
                if !allowed.contains(used.as_str()) {
                    wrong.push(format!("{} uses crate::{used}", relative(&file)));
                }
            }
        }
    }
    wrong
}

#[test]
fn core_imports_only_the_core() {
    let wrong = check_layer(CORE, &[CORE]);
    assert!(wrong.is_empty(), "the core runs up a layer: {wrong:#?}");
}

#[test]
fn the_core_has_no_circle() {
    let mut back = BTreeSet::new();
    for (rank, module) in CORE_ORDER.iter().enumerate() {
        for file in files_of(module) {
            for used in crate_modules(&code(&file)) {
                let later = CORE_ORDER[rank..].iter().skip(1).any(|m| *m == used);
                if later {
                    back.insert((module.to_string(), used, relative(&file)));
                }
            }
        }
    }
    let arrows: BTreeSet<(String, String)> = back
        .iter()
        .map(|(a, b, _)| (a.clone(), b.clone()))
        .collect();
    let known: BTreeSet<(String, String)> = CORE_BACK_ARROWS
        .iter()
        .map(|(a, b, _)| (a.to_string(), b.to_string()))
        .collect();
    assert_eq!(arrows, known, "arrows against the core's order: {back:#?}");
    assert_eq!(CORE_ORDER.len(), CORE.len());
}

#[test]
fn loading_and_output_import_no_pipeline() {
    let wrong = check_layer(LOADING, &[CORE, LOADING]);
    assert!(wrong.is_empty(), "{wrong:#?}");
}

#[test]
fn pipeline_imports_nothing_above_it() {
    let wrong = check_layer(PIPELINE, &[CORE, LOADING, PIPELINE]);
    assert!(wrong.is_empty(), "{wrong:#?}");
}

#[test]
fn every_library_module_has_a_layer() {
    let lib = std::fs::read_to_string(src().join("lib.rs")).unwrap();
    for line in lib.lines() {
        if let Some(module) = line
            .strip_prefix("pub mod ")
            .and_then(|m| m.strip_suffix(';'))
        {
            assert!(
                [CORE, LOADING, PIPELINE]
                    .iter()
                    .any(|l| l.contains(&module)),
                "module {module} has no layer in this test"
            );
        }
    }
}

#[test]
fn the_core_reads_no_file_parses_no_table_draws_nothing_and_knows_no_flag() {
    let forbidden = [
        "std::fs",
        "File::open",
        "read_to_string(",
        "plotters",
        "clap",
        "println!",
        "eprintln!",
        "std::process",
        // A table split into cells: file formats are parsed in the loading layer.
        "split(',')",
    ];
    let mut wrong = Vec::new();
    for module in CORE {
        for file in files_of(module) {
            let code = code(&file);
            for word in forbidden {
                if code.contains(word) {
                    wrong.push(format!("{}: {word}", relative(&file)));
                }
            }
        }
    }
    assert!(wrong.is_empty(), "{wrong:#?}");
}

#[test]
fn no_library_code_names_clap_or_catches_panics_but_the_batch_boundary() {
    let modules: Vec<&str> = CORE
        .iter()
        .chain(LOADING)
        .chain(PIPELINE)
        .copied()
        .collect();
    let mut wrong = Vec::new();
    for module in modules {
        for file in files_of(module) {
            let code = code(&file);
            let name = relative(&file);
            if code.contains("clap") {
                wrong.push(format!("{name}: clap"));
            }
            if code.contains("catch_unwind") && name != "pipeline/batch.rs" {
                wrong.push(format!("{name}: catch_unwind"));
            }
        }
    }
    assert!(wrong.is_empty(), "{wrong:#?}");
}

/// Figures need no system library: the library's and the binary's dependencies (every
/// feature) name no fontconfig, freetype or expat crate.
#[test]
fn the_dependencies_need_no_system_font_library() {
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
    let output = Command::new(cargo)
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .args(["tree", "-p", "beco", "-e", "normal", "--all-features"])
        .args(["--prefix", "none", "--offline"])
        .output()
        .unwrap();
    assert!(
        output.status.success(),
        "{}",
        String::from_utf8_lossy(&output.stderr)
    );
    let tree = String::from_utf8(output.stdout).unwrap();
    assert!(
        tree.contains("plotters") && tree.contains("resvg"),
        "{tree}"
    );
    let system: Vec<&str> = tree
        .lines()
        .filter(|l| {
            ["fontconfig", "freetype", "expat"]
                .iter()
                .any(|n| l.contains(n))
        })
        .collect();
    assert!(system.is_empty(), "system libraries: {system:?}");
}
