//! Every command and flag `--help` lists appears in README.md or a page under docs/, so the
//! documentation cannot fall behind the command line (issue 19).

use std::path::Path;
use std::process::Command;

fn help(args: &[&str]) -> String {
    let o = Command::new(env!("CARGO_BIN_EXE_dmbd"))
        .args(args)
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(0), "{args:?}");
    String::from_utf8(o.stdout).unwrap()
}

/// The subcommands in `dmbd --help`'s "Commands:" section (without `help`).
fn commands() -> Vec<String> {
    let h = help(&["--help"]);
    let mut out = Vec::new();
    let mut inside = false;
    for l in h.lines() {
        if l.starts_with("Commands:") {
            inside = true;
            continue;
        }
        if inside {
            if !l.starts_with("  ") {
                break;
            }
            let name = l.split_whitespace().next().unwrap_or("");
            if !name.is_empty() && name != "help" && l.starts_with("  ") && !l.starts_with("    ") {
                out.push(name.to_string());
            }
        }
    }
    out
}

/// The long flags an option list shows (`--name` at the start of an option line).
fn flags(help: &str) -> Vec<String> {
    help.lines()
        .filter_map(|l| {
            let t = l.trim_start();
            let t = t
                .strip_prefix("-")
                .filter(|r| r.len() > 1 && r.as_bytes()[1] == b',')
                .map_or(t, |_| t[3..].trim_start());
            t.strip_prefix("--").map(|r| {
                let n: String = r
                    .chars()
                    .take_while(|c| c.is_ascii_alphanumeric() || *c == '-')
                    .collect();
                format!("--{n}")
            })
        })
        .filter(|f| f != "--help" && f != "--version")
        .collect()
}

fn docs() -> String {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let mut s = std::fs::read_to_string(root.join("README.md")).unwrap();
    for e in std::fs::read_dir(root.join("docs")).unwrap() {
        let p = e.unwrap().path();
        if p.extension().is_some_and(|x| x == "md") {
            s += &std::fs::read_to_string(p).unwrap();
        }
    }
    s
}

#[test]
fn the_flag_scanner_reads_clap_option_lines() {
    let h = "Options:\n  -v, --verbose  Talk\n      --out <OUT>  Dir\n  -h, --help  Help\n";
    assert_eq!(flags(h), ["--verbose", "--out"]);
}

#[test]
fn every_command_and_flag_is_documented() {
    let docs = docs();
    let cmds = commands();
    assert!(cmds.len() >= 9, "{cmds:?}");
    let mut missing = Vec::new();
    for c in &cmds {
        if !docs.contains(&format!("dmbd {c}")) {
            missing.push(format!("command `dmbd {c}`"));
        }
        for f in flags(&help(&[c, "--help"])) {
            if !docs.contains(&f) {
                missing.push(format!("`dmbd {c}` flag {f}"));
            }
        }
    }
    assert!(
        missing.is_empty(),
        "not in README.md or docs/*.md:\n{}",
        missing.join("\n")
    );
}
