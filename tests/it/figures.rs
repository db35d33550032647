//! Figures that read right: log axes label each round value once, the spec plot's
//! legend names the tolerance lines, the flight figure shows the ±1σ band where it can
//! be seen, and PNGs are report-sized by default and follow `--dpi`.

use crate::common;
use std::path::Path;

/// The text of every `<text>` element of an SVG.
fn texts(svg: &str) -> Vec<String> {
    svg.split("<text")
        .skip(1)
        .filter_map(|rest| {
            let body = &rest[rest.find('>')? + 1..];
            Some(body[..body.find("</text>")?].trim().to_string())
        })
        .collect()
}

/// Width and height of a PNG, from its header.
fn png_size(path: &Path) -> (u32, u32) {
    let bytes = std::fs::read(path).unwrap();
    assert!(
        bytes.starts_with(b"\x89PNG\r\n\x1a\n"),
        "{}",
        path.display()
    );
    let word = |at: usize| u32::from_be_bytes(bytes[at..at + 4].try_into().unwrap());
    (word(16), word(20))
}

#[test]
fn log_axes_legends_bands_and_png_resolution() {
    let dir = std::env::temp_dir().join(format!("beco-figures-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let out = dir.to_str().unwrap();
    let run = common::beco(&["qualify", "--out", out, "--plots", "svg"]);
    assert!(
        run.status.success(),
        "{}",
        String::from_utf8_lossy(&run.stderr)
    );

    let spec = texts(&std::fs::read_to_string(dir.join("spec.svg")).unwrap());
    // 5–200 Hz: the frequency axis is labelled at 1, 2 and 5 × 10ᵏ, each label once.
    for label in ["5", "10", "20", "50", "100", "200"] {
        let count = spec.iter().filter(|t| *t == label).count();
        assert_eq!(count, 1, "label {label} drawn {count} times: {spec:?}");
    }
    for name in ["flights", "spec", "synthesized", "tolerance -1.5/+3 dB"] {
        assert!(
            spec.iter().any(|t| t == name),
            "legend lacks {name}: {spec:?}"
        );
    }

    let flight = texts(&std::fs::read_to_string(dir.join("flights/ranger_vi.svg")).unwrap());
    assert!(flight.iter().any(|t| t == "recovered ±1σ"), "{flight:?}");
    assert!(
        flight
            .iter()
            .any(|t| t.starts_with("error of the torque at joint 41, ±1σ = ")),
        "the band panel: {flight:?}"
    );
    assert!(
        flight.iter().any(|t| t.contains("θ\u{308}43")),
        "{flight:?}"
    );

    // PNG: the default resolution gives a report-sized figure; --dpi scales it.
    let envelope = dir.join("envelope.csv");
    let envelope = envelope.to_str().unwrap();
    let (default_png, fine_png) = (dir.join("spec.png"), dir.join("spec_300.png"));
    let run = common::beco(&["spec", envelope, "--plot", default_png.to_str().unwrap()]);
    assert!(
        run.status.success(),
        "{}",
        String::from_utf8_lossy(&run.stderr)
    );
    let (width, height) = png_size(&default_png);
    assert!(width >= 1600, "{width} × {height} px");
    let fine = fine_png.to_str().unwrap();
    let run = common::beco(&["spec", envelope, "--plot", fine, "--dpi", "300"]);
    assert!(
        run.status.success(),
        "{}",
        String::from_utf8_lossy(&run.stderr)
    );
    let (fine_width, fine_height) = png_size(&fine_png);
    assert_eq!(fine_width, width * 2);
    assert!(
        fine_height.abs_diff(height * 2) <= 1,
        "{fine_height} vs {height}"
    );
    let run = common::beco(&["spec", envelope, "--plot", fine, "--dpi", "5000"]);
    assert_eq!(run.status.code(), Some(2), "an absurd dpi is a usage error");
    let _ = std::fs::remove_dir_all(&dir);
}
