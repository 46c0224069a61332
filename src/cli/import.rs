//! `dmbd import`: other projects' instance files as editable RON worlds (`cl-cbs`: the
//! CL-CBS car-like benchmark, [`crate::import::cl_cbs`]).

use std::path::PathBuf;

use anyhow::{Context, Result};
use clap::{Args, Subcommand};

use crate::import::cl_cbs;
use crate::world;

/// The arguments of `dmbd import`.
#[derive(Debug, Args)]
pub struct ImportArgs {
    #[command(subcommand)]
    format: Format,
}

/// The formats `dmbd import` reads.
#[derive(Debug, Subcommand)]
enum Format {
    /// A CL-CBS benchmark instance (YAML: map dimensions, obstacle centres, agents' start
    /// and goal poses) as a RON world, by the mapping and parameter rule README's "CL-CBS
    /// instances" describes.
    ClCbs {
        /// The instance file (`map_50by50_obst25_agents10_ex0.yaml`).
        file: PathBuf,
        /// Write the world here instead of to standard output.
        #[arg(long, value_name = "FILE")]
        out: Option<PathBuf>,
    },
}

/// Run `dmbd import`: 0 when the world was written, an error (exit 2) when the instance is
/// malformed or fails the world checks.
pub fn cmd_import(a: ImportArgs) -> Result<i32> {
    match a.format {
        Format::ClCbs { file, out } => {
            let w = cl_cbs::import(&file)?;
            // the same checks `dmbd world` runs on it
            world::build(w.clone(), &file, 0)?;
            let text = world::to_ron(&w);
            match out {
                Some(p) => std::fs::write(&p, text)
                    .with_context(|| format!("cannot write {}", p.display()))?,
                None => print!("{text}"),
            }
            Ok(0)
        }
    }
}
