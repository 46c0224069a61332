//! `dmbd worlds`: the shipped worlds with one line each (robots, horizon, description).

use std::path::PathBuf;

use anyhow::Result;

use crate::world;

/// A world file's stem, split into its text and a trailing team size for ordering
/// (`circ_swap_8` before `circ_swap_10`).
fn sort_key(p: &std::path::Path) -> (String, u64) {
    let stem = p
        .file_stem()
        .unwrap_or_default()
        .to_string_lossy()
        .to_string();
    match stem.rsplit_once('_') {
        Some((head, n)) if n.chars().all(|c| c.is_ascii_digit()) && !n.is_empty() => {
            (head.to_string(), n.parse().unwrap_or(0))
        }
        _ => (stem, 0),
    }
}

/// The `.ron` files of the first of [`world::world_dirs`] that exists, in name order.
pub fn shipped_worlds() -> (Option<PathBuf>, Vec<PathBuf>) {
    let Some(dir) = world::world_dirs().into_iter().find(|d| d.is_dir()) else {
        return (None, Vec::new());
    };
    let mut files: Vec<PathBuf> = std::fs::read_dir(&dir)
        .into_iter()
        .flatten()
        .flatten()
        .map(|e| e.path())
        .filter(|p| p.extension().is_some_and(|e| e == "ron"))
        .collect();
    files.sort_by_key(|p| sort_key(p));
    (Some(dir), files)
}

/// `dmbd worlds`: print every shipped world: name, robots, horizon and its description.
pub fn cmd_worlds() -> Result<i32> {
    let (dir, files) = shipped_worlds();
    let Some(dir) = dir else {
        let searched: Vec<String> = world::world_dirs()
            .iter()
            .map(|d| d.display().to_string())
            .collect();
        anyhow::bail!(
            "no worlds directory found; looked in {}",
            searched.join(", ")
        );
    };
    println!("worlds in {} (run one: dmbd world NAME)", dir.display());
    let width = files
        .iter()
        .map(|p| p.file_stem().map_or(0, |s| s.len()))
        .max()
        .unwrap_or(0);
    for f in &files {
        let name = f.file_stem().unwrap_or_default().to_string_lossy();
        let file = f.display().to_string();
        match std::fs::read_to_string(f)
            .map_err(|e| e.to_string())
            .and_then(|t| world::parse(&t, &file).map_err(|e| e.to_string()))
        {
            Ok(w) => println!(
                "  {name:<width$}  {:>3} robots  {:>4} steps of {} s  {}",
                w.robots.len(),
                w.horizon,
                w.dt,
                w.description
            ),
            Err(e) => println!("  {name:<width$}  (cannot be read: {e})"),
        }
    }
    Ok(0)
}
