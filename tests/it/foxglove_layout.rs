//! The Foxglove layout shipped in `contrib/foxglove/beco.json` plots topics that the
//! MCAP files of a `qualify` run hold: every path's topic is a channel of a flight's
//! MCAP or of `transient.mcap`.

use std::path::Path;
use std::process::Command;

#[test]
fn every_plotted_topic_is_in_a_qualify_mcap() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let layout: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(root.join("contrib/foxglove/beco.json")).unwrap(),
    )
    .unwrap();
    let out = std::env::temp_dir().join(format!("beco-foxglove-{}", std::process::id()));
    let status = Command::new(env!("CARGO_BIN_EXE_beco"))
        .current_dir(root)
        .args(["qualify", "--out", out.to_str().unwrap()])
        .output()
        .unwrap();
    assert!(
        status.status.success(),
        "{}",
        String::from_utf8_lossy(&status.stderr)
    );
    let options = beco::flight::ReadOptions::default();
    let records = [
        beco::flight::read_record(&out.join("flights/ranger_vi.mcap"), &options).unwrap(),
        beco::flight::read_record(&out.join("transient.mcap"), &options).unwrap(),
    ];
    let panels = layout["configById"].as_object().unwrap();
    assert_eq!(panels.len(), 3);
    let mut placed = Vec::new();
    leaves(&layout["layout"], &mut placed);
    placed.sort();
    let mut configured: Vec<&str> = panels.keys().map(String::as_str).collect();
    configured.sort();
    assert_eq!(
        placed, configured,
        "the layout tree places every configured panel once"
    );
    let mut paths = 0;
    for (id, panel) in panels {
        assert!(id.starts_with("Plot!"), "{id}: a Plot panel");
        assert!(panel["foxglovePanelTitle"].is_string(), "{id}: titled");
        for path in panel["paths"].as_array().unwrap() {
            let value = path["value"].as_str().unwrap();
            let topic = value
                .strip_suffix(".value")
                .expect("beco.Sample `.value` paths");
            let channel = records.iter().find_map(|r| r.channel(topic));
            let channel = channel.unwrap_or_else(|| panic!("{id}: {topic} is in no qualify MCAP"));
            assert!(!channel.is_empty(), "{id}: {topic} has no samples");
            // `.value` is the one field of a `beco.Sample` message.
            assert_eq!(channel.schema, beco::flight::SAMPLE_SCHEMA, "{id}: {topic}");
            paths += 1;
        }
    }
    assert_eq!(paths, 9);
    let _ = std::fs::remove_dir_all(&out);
}

/// The panel ids at the leaves of a Foxglove layout tree (`first`/`second` splits).
fn leaves<'a>(node: &'a serde_json::Value, out: &mut Vec<&'a str>) {
    match node {
        serde_json::Value::String(id) => out.push(id),
        split => {
            leaves(&split["first"], out);
            leaves(&split["second"], out);
        }
    }
}
