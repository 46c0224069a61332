//! Writes the paper's world families (`dmbd::world::families::all`) as RON files.
//!
//! ```text
//! cargo run --example generate_worlds [DIR]
//! ```
//!
//! `DIR` defaults to `worlds/` in the crate root. Every file starts with a comment saying
//! it is generated; `tests/worlds.rs` checks that the committed files equal this output.

use std::path::PathBuf;

use anyhow::{Context, Result, ensure};
use dmbd::world::{families, parse};

fn main() -> Result<()> {
    let dir = std::env::args_os()
        .nth(1)
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("worlds"));
    std::fs::create_dir_all(&dir).with_context(|| format!("creating {}", dir.display()))?;
    for (name, world) in families::all() {
        let text = families::file_text(&world);
        let path = dir.join(&name);
        let back = parse(&text, &path.display().to_string())?;
        ensure!(
            back == world,
            "{name}: the written text does not parse back to the same world"
        );
        std::fs::write(&path, text).with_context(|| format!("writing {}", path.display()))?;
        println!("wrote {}", path.display());
    }
    Ok(())
}
