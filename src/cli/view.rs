//! `dmbd view` and the viewer outputs of `world` (`index.html`, `--gif`).

use std::path::{Path, PathBuf};

use anyhow::{Context, Result};

use crate::viewer::{self, ViewerInput, gif::GifOptions};

/// `dmbd view DIR|report.json`: write `index.html` next to the report and open it in the
/// user's browser when there is a graphical session (else, or with `no_open`, print its
/// `file://` URL to open by hand).
pub fn cmd_view(arg: &Path, no_open: bool) -> Result<i32> {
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
    let url = file_url(&page);
    if !no_open && has_desktop() {
        match open::that_detached(&page) {
            Ok(()) => println!("opened {url} in the default browser"),
            Err(e) => println!("could not open a browser ({e}); open {url}"),
        }
    } else {
        println!("open {url} in a browser");
    }
    Ok(0)
}

/// The `file://` URL of `path` (made absolute; characters outside the unreserved set and
/// `/` percent-encoded).
pub fn file_url(path: &Path) -> String {
    let abs = std::path::absolute(path).unwrap_or_else(|_| path.to_path_buf());
    let mut s = String::from("file://");
    for b in abs.to_string_lossy().bytes() {
        if b.is_ascii_alphanumeric() || b"/-._~".contains(&b) {
            s.push(b as char);
        } else {
            s.push_str(&format!("%{b:02X}"));
        }
    }
    s
}

/// Whether a browser window can appear: always on macOS and Windows; elsewhere only with
/// an X11 or Wayland display (without one, `xdg-open` would start a text browser in this
/// terminal or fail).
fn has_desktop() -> bool {
    cfg!(any(target_os = "macos", target_os = "windows"))
        || ["DISPLAY", "WAYLAND_DISPLAY"]
            .iter()
            .any(|v| std::env::var_os(v).is_some_and(|x| !x.is_empty()))
}

/// Write `index.html` into `dir`.
pub fn write_page(dir: &Path, input: &ViewerInput) -> Result<PathBuf> {
    Ok(viewer::write_index(dir, input)?)
}

/// Render `input`'s animation to the GIF `file`, reporting frames to `progress(done, total)`.
pub fn write_gif(
    file: &Path,
    input: &ViewerInput,
    progress: &dyn Fn(usize, usize),
) -> Result<PathBuf> {
    let bytes = viewer::gif::render_gif_with_progress(input, &GifOptions::default(), progress)?;
    std::fs::write(file, bytes).with_context(|| format!("cannot write {}", file.display()))?;
    Ok(file.to_path_buf())
}
