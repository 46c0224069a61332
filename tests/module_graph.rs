//! The module graph points one way (issue 22): no import cycle between the crate's
//! top-level modules, and `src/lib.rs`'s architecture map lists every module in an order
//! where each one uses only modules above it.
//!
//! The graph is read from the sources, a small scanner over `crate::<module>` paths (in
//! `use` lines and inline paths) with comments and string literals removed, so doc links do
//! not count. Unit tests are left out: a file's text from its first `#[cfg(test)]` at the
//! start of a line (by the crate's convention the `mod tests` at the bottom) and files
//! named `tests.rs`; tests may reach up the graph to build their fixtures.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

fn src() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("src")
}

fn rust_files(dir: &Path, out: &mut Vec<PathBuf>) {
    for e in std::fs::read_dir(dir).unwrap() {
        let p = e.unwrap().path();
        if p.is_dir() {
            rust_files(&p, out);
        } else if p.extension().is_some_and(|x| x == "rs") {
            out.push(p);
        }
    }
}

/// The text of a Rust file without comments, string and char literals (each replaced by a
/// space), and without its unit tests.
fn code(text: &str) -> String {
    let text = match text.find("\n#[cfg(test)]") {
        Some(i) => &text[..i],
        None => text,
    };
    let b = text.as_bytes();
    let mut out = String::with_capacity(b.len());
    let mut i = 0;
    while i < b.len() {
        if b[i..].starts_with(b"//") {
            while i < b.len() && b[i] != b'\n' {
                i += 1;
            }
        } else if b[i..].starts_with(b"/*") {
            let end = text[i + 2..].find("*/").map_or(b.len(), |j| i + 4 + j);
            i = end;
            out.push(' ');
        } else if b[i] == b'r' && (b[i..].starts_with(b"r\"") || b[i..].starts_with(b"r#")) {
            // raw string: r"…" or r#"…"#
            let hashes = b[i + 1..].iter().take_while(|&&c| c == b'#').count();
            if b.get(i + 1 + hashes) != Some(&b'"') {
                out.push('r');
                i += 1;
                continue;
            }
            let close = format!("\"{}", "#".repeat(hashes));
            let start = i + 2 + hashes;
            i = text[start..]
                .find(&close)
                .map_or(b.len(), |j| start + j + close.len());
            out.push(' ');
        } else if b[i] == b'"' {
            i += 1;
            while i < b.len() && b[i] != b'"' {
                i += if b[i] == b'\\' { 2 } else { 1 };
            }
            i += 1;
            out.push(' ');
        } else if b[i] == b'\'' && b.get(i + 2) == Some(&b'\'') {
            i += 3; // 'x'
            out.push(' ');
        } else if b[i] == b'\'' && b.get(i + 1) == Some(&b'\\') {
            i += 2;
            while i < b.len() && b[i] != b'\'' {
                i += 1;
            }
            i += 1;
            out.push(' ');
        } else {
            let c = text[i..].chars().next().unwrap();
            out.push(c);
            i += c.len_utf8();
        }
    }
    out
}

/// The top-level modules named after `crate::` in `code`, including those inside
/// `crate::{a, b::c}` groups.
fn used_modules(code: &str) -> BTreeSet<String> {
    let mut out = BTreeSet::new();
    let ident = |s: &str| -> String {
        s.chars()
            .take_while(|c| c.is_ascii_alphanumeric() || *c == '_')
            .collect()
    };
    for (i, _) in code.match_indices("crate::") {
        // `$crate::` in macros names this crate too
        let rest = &code[i + "crate::".len()..];
        if let Some(group) = rest.strip_prefix('{') {
            let end = group.find('}').unwrap_or(group.len());
            // top-level items of the group: split at commas outside nested braces
            let mut depth = 0;
            let mut item_start = 0;
            let g = &group[..end];
            let mut items = Vec::new();
            for (j, c) in g.char_indices() {
                match c {
                    '{' => depth += 1,
                    '}' => depth -= 1,
                    ',' if depth == 0 => {
                        items.push(&g[item_start..j]);
                        item_start = j + 1;
                    }
                    _ => {}
                }
            }
            items.push(&g[item_start..]);
            for it in items {
                let name = ident(it.trim_start());
                if !name.is_empty() {
                    out.insert(name);
                }
            }
        } else {
            let name = ident(rest);
            if !name.is_empty() {
                out.insert(name);
            }
        }
    }
    out
}

/// module → modules it uses (top level only, itself excluded).
fn graph() -> BTreeMap<String, BTreeSet<String>> {
    let root = src();
    let mut files = Vec::new();
    rust_files(&root, &mut files);
    let mut g: BTreeMap<String, BTreeSet<String>> = BTreeMap::new();
    for f in files {
        let rel = f.strip_prefix(&root).unwrap();
        let first = rel
            .components()
            .next()
            .unwrap()
            .as_os_str()
            .to_string_lossy();
        if first == "lib.rs" || first == "main.rs" || f.file_name().unwrap() == "tests.rs" {
            continue;
        }
        let module = first.trim_end_matches(".rs").to_string();
        let text = std::fs::read_to_string(&f).unwrap();
        let uses = used_modules(&code(&text));
        let entry = g.entry(module.clone()).or_default();
        entry.extend(uses.into_iter().filter(|m| *m != module));
    }
    g
}

/// The modules `lib.rs` declares, and its architecture map's order (the first
/// ``[`name`]`` of each `//! - ` line).
fn lib_modules() -> (BTreeSet<String>, Vec<String>) {
    let lib = std::fs::read_to_string(src().join("lib.rs")).unwrap();
    let declared = lib
        .lines()
        .filter_map(|l| l.strip_prefix("pub mod "))
        .map(|l| l.trim_end_matches(';').to_string())
        .collect();
    let map = lib
        .lines()
        .filter_map(|l| l.strip_prefix("//! - [`"))
        .map(|l| l[..l.find('`').unwrap()].to_string())
        .collect();
    (declared, map)
}

#[test]
fn the_scanner_sees_groups_paths_and_ignores_comments_and_strings() {
    let c = code(
        "use crate::{a::X, b, c::{d, e}};\nlet x = crate::f::g();\n// crate::h\n\
         let s = \"crate::i\"; let r = r#\"crate::j\"#;\n/* crate::k */\n#[cfg(test)]\nuse crate::l;",
    );
    let got: Vec<String> = used_modules(&c).into_iter().collect();
    assert_eq!(got, ["a", "b", "c", "f"]);
}

#[test]
fn no_import_cycle_between_top_level_modules() {
    let g = graph();
    // depth-first search with colours; report the first cycle found as a path
    fn visit(
        m: &str,
        g: &BTreeMap<String, BTreeSet<String>>,
        state: &mut BTreeMap<String, u8>,
        path: &mut Vec<String>,
    ) -> Option<Vec<String>> {
        state.insert(m.to_string(), 1);
        path.push(m.to_string());
        for n in g.get(m).into_iter().flatten() {
            match state.get(n.as_str()).copied().unwrap_or(0) {
                0 => {
                    if let Some(c) = visit(n, g, state, path) {
                        return Some(c);
                    }
                }
                1 => {
                    let i = path.iter().position(|p| p == n).unwrap();
                    let mut c = path[i..].to_vec();
                    c.push(n.clone());
                    return Some(c);
                }
                _ => {}
            }
        }
        path.pop();
        state.insert(m.to_string(), 2);
        None
    }
    let mut state = BTreeMap::new();
    for m in g.keys() {
        if state.get(m.as_str()).copied().unwrap_or(0) == 0 {
            let mut path = Vec::new();
            if let Some(c) = visit(m, &g, &mut state, &mut path) {
                panic!("import cycle: {}", c.join(" → "));
            }
        }
    }
}

#[test]
fn the_architecture_map_lists_every_module_below_what_it_uses() {
    let g = graph();
    let (declared, map) = lib_modules();
    let listed: BTreeSet<String> = map.iter().cloned().collect();
    assert_eq!(
        declared, listed,
        "src/lib.rs: `pub mod`s vs the map's entries"
    );
    let pos = |m: &str| map.iter().position(|x| x == m).unwrap();
    for (m, uses) in &g {
        for u in uses {
            assert!(
                pos(u) < pos(m),
                "src/lib.rs map: `{m}` uses `{u}`, so `{u}` must be listed above it"
            );
        }
    }
}

/// Lines a source file may have before its module doc must say why it is one file.
const LONG_FILE_LINES: usize = 950;

#[test]
fn source_files_stay_readable_in_one_sitting() {
    let mut files = Vec::new();
    rust_files(&src(), &mut files);
    for f in files {
        let text = std::fs::read_to_string(&f).unwrap();
        let n = text.lines().count();
        assert!(
            n <= LONG_FILE_LINES || text.contains("//! One file because"),
            "{} has {n} lines: split it by what its parts own, or say in its module doc \
             (\"//! One file because …\") why it stays whole",
            f.display()
        );
    }
}
