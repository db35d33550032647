//! Every example of the README runs as written: each command line of every ```sh block
//! (lines joined at a trailing `\`, `# comments` dropped) is run in a temporary copy of
//! the project, `beco ...` and `cargo run --release -- ...` with the built binary; each
//! must exit 0, write nothing outside `runs/` (and `out/`, the default output of the
//! main command), and change no shipped file. `cargo test`, `cargo bench`, `cargo
//! install`, Python (`python3`, `.venv/`) and Slurm (`sbatch`) lines are not run (the
//! test itself, the benches, the install, the Python stage and the one-node Slurm test
//! of `.ci/run` have their own checks); any other command is an error, so a new example
//! is picked up or refused, never skipped.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::Command;

const ROOT: &str = env!("CARGO_MANIFEST_DIR");

/// The command lines of the README's ```sh blocks, with their line numbers.
fn examples(readme: &str) -> Vec<(usize, String)> {
    let mut out = Vec::new();
    let mut in_block = false;
    let mut pending: Option<(usize, String)> = None;
    for (i, line) in readme.lines().enumerate() {
        let trimmed = line.trim();
        if trimmed.starts_with("```") {
            in_block = !in_block && trimmed == "```sh";
            continue;
        }
        if !in_block {
            continue;
        }
        let code = strip_comment(line);
        let (start, mut text) = pending.take().unwrap_or((i + 1, String::new()));
        text.push(' ');
        text.push_str(code.trim());
        if let Some(joined) = text.trim_end().strip_suffix('\\') {
            pending = Some((start, joined.to_string()));
        } else if !text.trim().is_empty() {
            out.push((start, text.trim().to_string()));
        }
    }
    out
}

/// The line without a `# comment` outside quotes.
fn strip_comment(line: &str) -> &str {
    let mut quoted = false;
    for (i, c) in line.char_indices() {
        match c {
            '"' => quoted = !quoted,
            '#' if !quoted && (i == 0 || line[..i].ends_with(' ')) => return &line[..i],
            _ => {}
        }
    }
    line
}

/// Words, with double quotes grouping.
fn words(line: &str) -> Vec<String> {
    let mut out = Vec::new();
    let mut word = String::new();
    let (mut quoted, mut any) = (false, false);
    for c in line.chars() {
        match c {
            '"' => {
                quoted = !quoted;
                any = true;
            }
            c if c.is_whitespace() && !quoted => {
                if any || !word.is_empty() {
                    out.push(std::mem::take(&mut word));
                }
                any = false;
            }
            c => word.push(c),
        }
    }
    if any || !word.is_empty() {
        out.push(word);
    }
    out
}

/// A word with a `*` expanded to the files of its folder that match (sorted).
fn expand(word: &str, cwd: &Path) -> Vec<String> {
    let Some(star) = word.find('*') else {
        return vec![word.to_string()];
    };
    let (dir, pattern) = word.rsplit_once('/').unwrap_or(("", word));
    let (prefix, suffix) = pattern.split_at(star - (word.len() - pattern.len()));
    let suffix = &suffix[1..];
    let mut names: Vec<String> = std::fs::read_dir(cwd.join(dir))
        .unwrap_or_else(|e| panic!("{word}: {e}"))
        .filter_map(|e| e.ok())
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .filter(|n| n.starts_with(prefix) && n.ends_with(suffix))
        .map(|n| {
            if dir.is_empty() {
                n
            } else {
                format!("{dir}/{n}")
            }
        })
        .collect();
    names.sort();
    assert!(!names.is_empty(), "{word}: no file matches");
    names
}

fn copy_tree(from: &Path, to: &Path, files: &mut BTreeMap<PathBuf, Vec<u8>>, rel: &Path) {
    std::fs::create_dir_all(to).unwrap();
    for entry in std::fs::read_dir(from).unwrap() {
        let entry = entry.unwrap();
        let name = entry.file_name();
        let skip = [".git", "target", "runs", "out", "batch_out"];
        if rel.as_os_str().is_empty() && skip.iter().any(|s| name == *s) {
            continue;
        }
        let (src, dst, r) = (entry.path(), to.join(&name), rel.join(&name));
        if src.is_dir() {
            if name == "target" || name == "__pycache__" {
                continue;
            }
            copy_tree(&src, &dst, files, &r);
        } else {
            let bytes = std::fs::read(&src).unwrap();
            std::fs::write(&dst, &bytes).unwrap();
            files.insert(r, bytes);
        }
    }
}

fn walk(dir: &Path, rel: &Path, out: &mut Vec<PathBuf>) {
    for entry in std::fs::read_dir(dir).unwrap() {
        let entry = entry.unwrap();
        let r = rel.join(entry.file_name());
        if entry.path().is_dir() {
            walk(&entry.path(), &r, out);
        } else {
            out.push(r);
        }
    }
}

#[test]
fn every_readme_example_runs_on_shipped_files_and_writes_only_under_runs() {
    let readme = std::fs::read_to_string(Path::new(ROOT).join("README.md")).unwrap();
    let commands = examples(&readme);
    assert!(commands.len() > 20, "{} examples found", commands.len());
    let copy = std::env::temp_dir().join(format!("beco-readme-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&copy);
    let mut shipped = BTreeMap::new();
    copy_tree(Path::new(ROOT), &copy, &mut shipped, Path::new(""));
    let beco = env!("CARGO_BIN_EXE_beco");
    let mut ran = 0;
    for (line, command) in &commands {
        let w = words(command);
        let args: Vec<String> = match w.iter().map(String::as_str).collect::<Vec<_>>()[..] {
            ["beco", ..] => w[1..].to_vec(),
            ["cargo", "run", "--release", "--", ..] => w[4..].to_vec(),
            ["cargo", "test" | "bench" | "install", ..] | ["python3", ..] => continue,
            // The Slurm array needs a cluster (contrib/slurm/test_one_node.sh runs it in
            // .ci/run); the Python package has its own stage there.
            [first, ..] if first == "sbatch" || first.starts_with("jid=") => continue,
            [first, ..] if first.starts_with(".venv/") => continue,
            _ => panic!("README.md:{line}: `{command}`: not a beco command this test knows"),
        };
        let args: Vec<String> = args.iter().flat_map(|a| expand(a, &copy)).collect();
        let output = Command::new(beco)
            .args(&args)
            .current_dir(&copy)
            .output()
            .unwrap();
        assert!(
            output.status.success(),
            "README.md:{line}: `{command}` exited {:?}:\n{}",
            output.status.code(),
            String::from_utf8_lossy(&output.stderr)
        );
        ran += 1;
    }
    let mut now = Vec::new();
    walk(&copy, Path::new(""), &mut now);
    for file in &now {
        match shipped.get(file) {
            Some(bytes) => assert!(
                std::fs::read(copy.join(file)).unwrap() == *bytes,
                "a README example overwrote the shipped file {}",
                file.display()
            ),
            // `out/` is where `qualify` writes by default (the README's main command).
            None => assert!(
                file.starts_with("runs") || file.starts_with("out"),
                "a README example wrote {} outside runs/ (and out/)",
                file.display()
            ),
        }
    }
    eprintln!("ran {ran} README examples");
    let _ = std::fs::remove_dir_all(&copy);
}

#[test]
fn the_parser_joins_lines_drops_comments_and_keeps_quotes() {
    let text = "```sh\nbeco a \\\n    --b c   # note\n# only a comment\nbeco synth --flight \"Ranger VI\"\n```\n```toml\nx = 1\n```\n";
    let found = examples(text);
    assert_eq!(found.len(), 2);
    assert_eq!(words(&found[0].1), ["beco", "a", "--b", "c"]);
    assert_eq!(
        words(&found[1].1),
        ["beco", "synth", "--flight", "Ranger VI"]
    );
}
