//! `dmbd view` and the viewer outputs of `world` (`index.html`, `--gif`).

use std::path::{Path, PathBuf};

use anyhow::{Context, Result};

use crate::viewer::{self, ViewerInput, gif::GifOptions};

/// `dmbd view DIR|report.json`: write `index.html` next to the report.
pub fn cmd_view(arg: &Path) -> Result<i32> {
    let report = viewer::report_path(arg);
    let (input, warnings) = viewer::load_report(&report)?;
    for w in warnings {
        eprintln!("warning: {w}");
    }
    let dir = report
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    let page = viewer::write_index(dir, &input)?;
    println!("wrote {}", page.display());
    Ok(0)
}

/// Write `index.html` into `dir`.
pub fn write_page(dir: &Path, input: &ViewerInput) -> Result<PathBuf> {
    Ok(viewer::write_index(dir, input)?)
}

/// Render `input`'s animation to the GIF `file`.
pub fn write_gif(file: &Path, input: &ViewerInput) -> Result<PathBuf> {
    let bytes = viewer::gif::render_gif(input, &GifOptions::default())?;
    std::fs::write(file, bytes).with_context(|| format!("cannot write {}", file.display()))?;
    Ok(file.to_path_buf())
}
