//! The self-contained HTML viewer and the animated GIF (the bench page, [`crate::bench::page`],
//! reuses its page helpers).
//!
//! This module owns what a person looks at after a run:
//! * [`scene`]: the `scene` and `history` sections of `report.json` — the drawable world
//!   with the planned poses, and the kept denoising iterates rolled out to positions;
//! * [`input`]: [`ViewerInput`], everything one page shows, with the optional execution
//!   overlay ([`ViewerExecution`]) and replanning cycles ([`ViewerCycle`]) as plain data for
//!   the modules that make them; reading it back from a saved `report.json`;
//! * [`page`]: the compact data embedded in the page and the one-file `index.html`
//!   (`assets/viewer/`: the page skeleton, CSS and the canvas player in plain JavaScript,
//!   included at compile time; a Content-Security-Policy forbids every load);
//! * [`colour`]: the colour of each robot in every picture;
//! * [`gif`]: the animation as an animated GIF (tiny-skia rasterises, gif encodes).
//!
//! Nothing here changes a plan: it only reads scenarios, poses and verdicts.

pub mod colour;
pub mod gif;
pub mod input;
pub mod page;
pub mod scene;

use std::path::{Path, PathBuf};

use thiserror::Error;

pub use input::{
    ExecutionContact, PageMeta, PlanContact, ViewerCycle, ViewerExecution, ViewerInput,
};
pub use page::{CSP, index_html};
pub use scene::{History, HistoryStep, Scene, SceneFootprint, SceneRobot, default_history_every};

/// Why a page or a GIF could not be made.
#[derive(Debug, Error)]
pub enum ViewerError {
    /// A file could not be read or written.
    #[error("{}: {error}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// The OS error (in the message, not chained again).
        error: std::io::Error,
    },
    /// A saved report is not valid JSON of the expected shape.
    #[error("{}: not a dmbd report: {message}", path.display())]
    Json {
        /// The file.
        path: PathBuf,
        /// What the parser said.
        message: String,
    },
    /// A saved report predates the viewer.
    #[error(
        "{}: the report has no `scene` section (written by an older dmbd?); run `dmbd world … --out DIR` again",
        path.display()
    )]
    NoScene {
        /// The file.
        path: PathBuf,
    },
    /// The pieces of a report do not fit together.
    #[error("{}: inconsistent report: {why}", path.display())]
    Inconsistent {
        /// The file.
        path: PathBuf,
        /// What does not fit.
        why: String,
    },
    /// The GIF could not be made.
    #[error("cannot render the GIF: {0}")]
    Gif(String),
}

/// Where `dmbd view ARG` finds the report: `ARG` itself if it is a file, else
/// `ARG/report.json`.
pub fn report_path(arg: &Path) -> PathBuf {
    if arg.is_dir() {
        arg.join("report.json")
    } else {
        arg.to_path_buf()
    }
}

/// Read a saved report into a viewer input (plus warnings about parts left out).
pub fn load_report(path: &Path) -> Result<(ViewerInput, Vec<String>), ViewerError> {
    let text = std::fs::read_to_string(path).map_err(|error| ViewerError::Io {
        path: path.to_path_buf(),
        error,
    })?;
    ViewerInput::from_report_json(&text, path)
}

/// Write `index.html` of `input` into `dir`; returns its path.
pub fn write_index(dir: &Path, input: &ViewerInput) -> Result<PathBuf, ViewerError> {
    let p = dir.join("index.html");
    std::fs::write(&p, index_html(input)).map_err(|error| ViewerError::Io {
        path: p.clone(),
        error,
    })?;
    Ok(p)
}
