//! `report.html`: `report.md` as one self-contained page to sign off and print: its
//! sections and tables rendered from the markdown itself (so the page has whatever
//! sections the report has), every figure inline (SVG as markup, PNG as a data URL),
//! each flight's figure, and the provenance: beco's version, the SHA-256 of every input
//! and the spec files themselves. No script, no stylesheet or font fetched: nothing
//! leaves the file.

use super::qualify::FlightAnalysis;
use super::report::{flight_stem, RunInputs};
use super::PipelineError;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// The page's style: readable on screen, one column on paper (A4, figures kept whole).
const STYLE: &str = "
body { font-family: 'DejaVu Sans', 'Helvetica Neue', Arial, sans-serif; color: #111;
       max-width: 1160px; margin: 2em auto; padding: 0 1em; line-height: 1.45; }
h1 { font-size: 1.6em; border-bottom: 2px solid #1f5aaa; padding-bottom: .2em; }
h2 { font-size: 1.25em; margin-top: 1.6em; border-bottom: 1px solid #ccc; }
table { border-collapse: collapse; margin: .8em 0; font-size: .92em; }
th, td { border: 1px solid #bbb; padding: .25em .6em; text-align: left; vertical-align: top; }
th { background: #eef2f8; }
td { font-variant-numeric: tabular-nums; }
blockquote { border-left: 4px solid #d06e14; margin: 1em 0; padding: .2em 1em; background: #fdf3ea; }
figure { margin: 1em 0; }
figure svg, figure img { max-width: 100%; height: auto; display: block; }
figcaption { font-size: .9em; color: #444; }
code { font-size: .92em; }
pre { background: #f6f6f6; padding: .6em; overflow-x: auto; font-size: .8em; }
.sha { font-family: monospace; font-size: .85em; word-break: break-all; }
@page { size: A4; margin: 14mm; }
@media print {
  body { max-width: none; margin: 0; font-size: 9.5pt; }
  figure, table { break-inside: avoid; }
  h2 { break-after: avoid; }
  a { color: inherit; text-decoration: none; }
  details > pre { white-space: pre-wrap; }
}
";

/// Writes `dir/report.html` from the report's markdown and the figures written beside it.
pub fn write_report_html(
    dir: &Path,
    markdown: &str,
    flights: &[FlightAnalysis],
    inputs: &RunInputs,
) -> Result<PathBuf, PipelineError> {
    let mut body = markdown_html(dir, markdown)?;
    if let Some(extension) = inputs.plots.extension() {
        body.push_str("<h2>Flight figures</h2>\n");
        for flight in flights {
            let figure = format!("flights/{}.{extension}", flight_stem(flight));
            body.push_str(&figure_html(dir, &figure, &flight.name)?);
        }
    }
    body.push_str(&provenance_html(flights, inputs)?);
    let title = markdown
        .lines()
        .find_map(|line| line.strip_prefix("# "))
        .unwrap_or("beco report");
    let page = format!(
        "<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n\
         <meta name=\"viewport\" content=\"width=device-width, initial-scale=1\">\n\
         <meta name=\"generator\" content=\"beco {}\">\n<title>{}</title>\n\
         <style>{STYLE}</style>\n</head>\n<body>\n<main>\n{body}</main>\n</body>\n</html>\n",
        env!("CARGO_PKG_VERSION"),
        escape(title),
    );
    let path = dir.join("report.html");
    crate::io::write_bytes(&path, page.as_bytes())?;
    Ok(path)
}

/// The markdown as HTML (tables on), each image replaced by the figure inline.
fn markdown_html(dir: &Path, markdown: &str) -> Result<String, PipelineError> {
    use pulldown_cmark::{Event, Options, Parser, Tag, TagEnd};
    let mut events = Vec::new();
    let mut image: Option<(String, String)> = None;
    for event in Parser::new_ext(markdown, Options::ENABLE_TABLES) {
        match (&mut image, event) {
            (None, Event::Start(Tag::Image { dest_url, .. })) => {
                image = Some((dest_url.to_string(), String::new()));
            }
            (Some((_, alt)), Event::Text(text) | Event::Code(text)) => alt.push_str(&text),
            (Some(_), Event::End(TagEnd::Image)) => {
                let (source, alt) = image.take().expect("inside an image");
                events.push(Event::Html(figure_html(dir, &source, &alt)?.into()));
            }
            (Some(_), _) => {}
            (None, event) => events.push(event),
        }
    }
    let mut html = String::new();
    pulldown_cmark::html::push_html(&mut html, events.into_iter());
    Ok(html)
}

/// A figure written under `dir`, inline: an SVG's markup, a PNG as a data URL.
fn figure_html(dir: &Path, relative: &str, caption: &str) -> Result<String, PipelineError> {
    let path = dir.join(relative);
    let bytes = std::fs::read(&path).map_err(|e| PipelineError::io(&path, e))?;
    let image = if relative.ends_with(".svg") {
        let svg = String::from_utf8_lossy(&bytes);
        let start = svg.find("<svg").unwrap_or(0);
        svg[start..].to_string()
    } else {
        use base64::Engine as _;
        format!(
            "<img alt=\"{}\" src=\"data:image/png;base64,{}\">",
            escape(caption),
            base64::engine::general_purpose::STANDARD.encode(&bytes)
        )
    };
    Ok(format!(
        "<figure>\n{image}\n<figcaption>{} (<code>{}</code>)</figcaption>\n</figure>\n",
        escape(caption),
        escape(relative)
    ))
}

/// beco's version, every record's and spec's SHA-256, and the spec files' text.
fn provenance_html(
    flights: &[FlightAnalysis],
    inputs: &RunInputs,
) -> Result<String, PipelineError> {
    let mut html = String::from("<h2>Provenance</h2>\n");
    let _ = writeln!(
        html,
        "<p>Made by <code>beco {}</code>. The inputs, as read:</p>\n\
         <table>\n<thead><tr><th>input</th><th>file</th><th>bytes</th><th>SHA-256</th></tr></thead>\n<tbody>",
        env!("CARGO_PKG_VERSION")
    );
    let mut rows: Vec<(String, &Path)> = flights
        .iter()
        .map(|f| (format!("record: {}", f.name), f.path.as_path()))
        .collect();
    rows.push(("spec of the flown vehicle".into(), &inputs.source_spec));
    rows.push(("spec of the target vehicle".into(), &inputs.target_spec));
    let mut specs = Vec::new();
    for (what, path) in rows {
        let bytes = std::fs::read(path).map_err(|e| PipelineError::io(path, e))?;
        let _ = writeln!(
            html,
            "<tr><td>{}</td><td><code>{}</code></td><td>{}</td><td class=\"sha\">{}</td></tr>",
            escape(&what),
            escape(&path.display().to_string()),
            bytes.len(),
            crate::io::sha256_hex(&bytes)
        );
        if what.starts_with("spec") {
            specs.push((path, String::from_utf8_lossy(&bytes).into_owned()));
        }
    }
    html.push_str("</tbody>\n</table>\n");
    for (path, text) in specs {
        let _ = writeln!(
            html,
            "<details><summary>spec file <code>{}</code></summary>\n<pre>{}</pre>\n</details>",
            escape(&path.display().to_string()),
            escape(&text)
        );
    }
    Ok(html)
}

/// Text for HTML: `&`, `<`, `>` and `"` escaped.
fn escape(text: &str) -> String {
    let mut out = String::with_capacity(text.len());
    for c in text.chars() {
        match c {
            '&' => out.push_str("&amp;"),
            '<' => out.push_str("&lt;"),
            '>' => out.push_str("&gt;"),
            '"' => out.push_str("&quot;"),
            c => out.push(c),
        }
    }
    out
}
