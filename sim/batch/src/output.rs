//! The output folder: the only part of the library that touches the file system.
//!
//! Files: `summary.json`, `summary.txt`, for each figure (`paths`, `wheels`, `coverage`,
//! `sapflow`) an `.svg` and a `.png`, and `report.html`, which shows the summary and the figures.

use std::path::{Path, PathBuf};

use crate::exhibition::Exhibition;
use crate::figures;
use crate::summary::Summary;

/// Why the outputs could not be written.
#[derive(Debug, thiserror::Error)]
pub enum OutputError {
    /// The folder or a file could not be written.
    #[error("cannot write {path}: {source}")]
    Write {
        /// The path.
        path: PathBuf,
        /// The I/O error.
        source: std::io::Error,
    },
}

/// The names of the files [`write()`] produces, in order.
pub const FILES: &[&str] = &[
    "summary.json",
    "summary.txt",
    "paths.svg",
    "paths.png",
    "wheels.svg",
    "wheels.png",
    "coverage.svg",
    "coverage.png",
    "sapflow.svg",
    "sapflow.png",
    "report.html",
];

/// The figures of a run: file stem and what it shows (the report's captions).
pub const FIGURES: &[(&str, &str)] = &[
    ("paths", "Paths of the trees' trunks (figure D-10)"),
    ("wheels", "Marks of the wheels (figure D-12)"),
    ("coverage", "Coverage: when each goal cell was last visited"),
    ("sapflow", "The sap-flow map as the trees learned it"),
];

/// Text made safe inside HTML.
fn escape(text: &str) -> String {
    text.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}

/// The report: the run's title, the summary table and every figure (its SVG, linked to its PNG),
/// in one self-describing page next to the files it shows.
pub fn report(summary: &Summary, title: &str) -> String {
    let mut html = String::new();
    html.push_str("<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n");
    html.push_str(&format!("<title>{}</title>\n", escape(title)));
    html.push_str(
        "<style>body{font-family:sans-serif;margin:2em;color:#282828}\
         pre{background:#f6f6f6;padding:1em;overflow-x:auto}\
         figure{margin:2em 0}img{max-width:100%;border:1px solid #ddd}</style>\n</head>\n<body>\n",
    );
    html.push_str(&format!("<h1>{}</h1>\n", escape(title)));
    let verdict = if summary.invariants.all() {
        "Every invariant of the specification held."
    } else {
        "Some invariant of the specification was VIOLATED: see the summary."
    };
    html.push_str(&format!("<p>{verdict} Files: <a href=\"summary.json\">summary.json</a>, <a href=\"summary.txt\">summary.txt</a>.</p>\n"));
    html.push_str("<h2>Summary</h2>\n<pre>");
    html.push_str(&escape(&summary.table()));
    html.push_str("</pre>\n<h2>Figures</h2>\n");
    for (name, caption) in FIGURES {
        html.push_str(&format!(
            "<figure id=\"{name}\">\n<img src=\"{name}.svg\" alt=\"{caption}\">\n<figcaption>{caption} \
             (<a href=\"{name}.svg\">SVG</a>, <a href=\"{name}.png\">PNG</a>)</figcaption>\n</figure>\n"
        ));
    }
    html.push_str("</body>\n</html>\n");
    html
}

fn put(dir: &Path, name: &str, bytes: &[u8]) -> Result<(), OutputError> {
    let path = dir.join(name);
    std::fs::write(&path, bytes).map_err(|source| OutputError::Write { path, source })
}

/// Writes the summary and the figures of a run into `dir` (created if needed); returns the summary.
pub fn write(dir: &Path, run: &Exhibition) -> Result<Summary, OutputError> {
    std::fs::create_dir_all(dir).map_err(|source| OutputError::Write {
        path: dir.to_owned(),
        source,
    })?;
    let summary = Summary::of(run);
    put(dir, "summary.json", summary.to_json().as_bytes())?;
    put(dir, "summary.txt", summary.table().as_bytes())?;
    for (name, figure) in [
        ("paths", figures::paths(run)),
        ("wheels", figures::wheels(run)),
        ("coverage", figures::coverage(run)),
        ("sapflow", figures::sapflow(run)),
    ] {
        put(dir, &format!("{name}.svg"), figure.svg().as_bytes())?;
        put(dir, &format!("{name}.png"), &figure.png())?;
    }
    let title = format!("sim-batch: {}", figures::when(run));
    put(dir, "report.html", report(&summary, &title).as_bytes())?;
    Ok(summary)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_report_shows_the_summary_and_every_figure() {
        let dir = tempfile::tempdir().expect("tempdir");
        let site = transhumus_proto::site::Site::load("venice-2015").expect("site");
        let calendar = crate::Calendar::venice_2015()
            .with_hours(0.05)
            .expect("hours");
        let config = crate::RunConfig {
            days: calendar.days(Some(1)),
            seconds_open: calendar.seconds_open,
            site,
            overrides: crate::Overrides::default(),
            dt: 1.0,
            seed: 1,
            strategy: transhumus_trajectory::Strategy::Sapflow,
            alert: crate::metrics::OperatorAlert { after: 600.0 },
            trace_step: 0.05,
        };
        let range = transhumus_granier_protocol::ProbeRange::new(0.0, 5.0).expect("range");
        let source = crate::SapflowSource::Random(crate::sapflow::RandomProbes::new(3, range, 1));
        let mut run = Exhibition::new(config, source).expect("run");
        run.run();
        let summary = write(dir.path(), &run).expect("written");
        for file in FILES {
            assert!(dir.path().join(file).is_file(), "{file}");
        }
        let html = std::fs::read_to_string(dir.path().join("report.html")).expect("report");
        assert!(html.contains("<title>sim-batch: venice-2015, 2015-05-05 (1 opening day)</title>"));
        for (name, _) in FIGURES {
            assert!(html.contains(&format!("<img src=\"{name}.svg\"")), "{name}");
            assert!(html.contains(&format!("href=\"{name}.png\"")), "{name}");
        }
        // The summary's table, escaped.
        let first = summary.table().lines().next().expect("a row").to_owned();
        assert!(html.contains(&escape(&first)), "{first}");
        // The figures carry axes in metres, a scale bar and the legend.
        let svg = std::fs::read_to_string(dir.path().join("paths.svg")).expect("svg");
        for text in [
            ">x (m)<",
            ">y (m)<",
            ">5 m<",
            ">-20<",
            "esplanade west",
            "square: where",
        ] {
            assert!(svg.contains(text), "{text}");
        }
        assert!(svg.contains("venice-2015, 2015-05-05 (1 opening day): paths of the trees"));
    }
}
