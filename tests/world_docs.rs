//! The world-format docs cannot drift from the code.
//!
//! * Every field and enum variant the world file deserialises (scanned from the source of
//!   the schema's `#[derive(Deserialize)]` items, reachable from `WorldFile`) has a row in
//!   `docs/world_format.md`'s tables, every row names something the schema has, and the
//!   tables' `default` column says `required` exactly for the fields serde requires.
//! * Every ```ron block of `docs/world_format.md` and `docs/first_world.md` parses: a whole
//!   world (```ron) loads, a fragment (```ron TYPE or ```ron [TYPE]) deserialises as that
//!   type, and a counter-example (```ron wrong …) fails.
//! * The error messages the docs quote are the ones the loader prints.
//! * The complete world at the end of `docs/first_world.md` is `tests/data/first_world.ron`,
//!   and that world passes `dmbd check`, plans and passes validation.
//!
//! Marking a table in the reference: put `<!-- schema: KEY -->` on its own line before the
//! table, KEY being a Rust type (`RobotFile`) or a struct variant (`Term::Speed`); the first
//! column of each row is one backticked name.

mod common;

use std::collections::{BTreeMap, BTreeSet, VecDeque};
use std::path::{Path, PathBuf};
use std::sync::Arc;

use dmbd::backend::cpu::CpuBackend;
use dmbd::planner::PlannerKind;
use dmbd::world::{WorldError, build, load, parse};

/// The source files that hold the types a world file deserialises.
const SCHEMA_SOURCES: &[&str] = &[
    "src/world/schema.rs",
    "src/world/disturbance.rs",
    "src/world/moving.rs",
    "src/settings.rs",
    "src/geometry/mod.rs",
    "src/dynamics/mod.rs",
    "src/cost/mod.rs",
];

/// Capitalised type names in field types that are not schema types.
const EXTERNAL_TYPES: &[&str] = &[
    "Option", "Vec", "String", "BTreeMap", "HashMap", "Box", "Real",
];

const REFERENCE: &str = "docs/world_format.md";
const WALKTHROUGH: &str = "docs/first_world.md";
const FIXTURE: &str = "tests/data/first_world.ron";

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn read(rel: &str) -> String {
    std::fs::read_to_string(root().join(rel)).unwrap_or_else(|e| panic!("{rel}: {e}"))
}

// ---------------------------------------------------------------------------------------
// The schema scanner
// ---------------------------------------------------------------------------------------

/// What a group lists: a struct's (or struct variant's) fields, or an enum's variants.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Kind {
    Fields,
    Variants,
}

/// One name the file format accepts.
#[derive(Clone, Debug, PartialEq, Eq)]
struct Name {
    /// As written in a world file (serde renames applied).
    name: String,
    /// A field serde requires (no `default`, not an `Option`); false for variants.
    required: bool,
}

/// The names of one struct, enum or struct variant.
#[derive(Clone, Debug, PartialEq, Eq)]
struct Group {
    /// `Type` or `Enum::Variant`.
    key: String,
    /// The Rust type the group belongs to.
    ty: String,
    kind: Kind,
    names: Vec<Name>,
    /// Capitalised type names its fields mention (for reachability).
    refs: Vec<String>,
    /// `deny_unknown_fields` applies (an unknown field is an error, not ignored).
    strict: bool,
}

/// Cut a `//` comment (doc comments included) off a line, outside string literals.
fn strip_comment(line: &str) -> &str {
    let b = line.as_bytes();
    let mut in_str = false;
    let mut i = 0;
    while i < b.len() {
        match b[i] {
            b'\\' if in_str => i += 1,
            b'"' => in_str = !in_str,
            b'/' if !in_str && b.get(i + 1) == Some(&b'/') => return &line[..i],
            _ => {}
        }
        i += 1;
    }
    line
}

/// Split `s` at commas that are outside brackets, braces, parentheses, angle brackets and
/// strings.
fn split_top(s: &str) -> Vec<String> {
    let mut out = Vec::new();
    let mut cur = String::new();
    let mut depth = 0i32;
    let mut in_str = false;
    let mut escaped = false;
    for c in s.chars() {
        if in_str {
            cur.push(c);
            match c {
                _ if escaped => escaped = false,
                '\\' => escaped = true,
                '"' => in_str = false,
                _ => {}
            }
            continue;
        }
        match c {
            '"' => in_str = true,
            '(' | '[' | '{' | '<' => depth += 1,
            ')' | ']' | '}' | '>' => depth -= 1,
            ',' if depth == 0 => {
                out.push(std::mem::take(&mut cur));
                continue;
            }
            _ => {}
        }
        cur.push(c);
    }
    out.push(cur);
    out.into_iter()
        .map(|p| p.trim().to_string())
        .filter(|p| !p.is_empty())
        .collect()
}

/// Index just past the bracket that closes the one at `open` (strings skipped).
fn matching(s: &str, open: usize) -> usize {
    let b = s.as_bytes();
    let o = b[open];
    let c = match o {
        b'(' => b')',
        b'[' => b']',
        b'{' => b'}',
        x => panic!("not a bracket: {}", x as char),
    };
    let mut depth = 0;
    let mut in_str = false;
    let mut i = open;
    while i < b.len() {
        match b[i] {
            b'\\' if in_str => i += 1,
            b'"' => in_str = !in_str,
            x if !in_str && x == o => depth += 1,
            x if !in_str && x == c => {
                depth -= 1;
                if depth == 0 {
                    return i + 1;
                }
            }
            _ => {}
        }
        i += 1;
    }
    panic!("unbalanced {} in {s:?}", o as char)
}

/// Leading `#[...]` attributes of `s` (their inner text) and the rest.
fn take_attrs(s: &str) -> (Vec<String>, &str) {
    let mut attrs = Vec::new();
    let mut rest = s.trim_start();
    while rest.starts_with("#[") {
        let end = matching(rest, 1);
        attrs.push(rest[2..end - 1].trim().to_string());
        rest = rest[end..].trim_start();
    }
    (attrs, rest)
}

/// The `key` or `key = "value"` items of every `serde(...)` attribute.
fn serde_items(attrs: &[String]) -> Vec<(String, Option<String>)> {
    let mut out = Vec::new();
    for a in attrs {
        let Some(inner) = a.strip_prefix("serde(").and_then(|x| x.strip_suffix(')')) else {
            continue;
        };
        for item in split_top(inner) {
            match item.split_once('=') {
                Some((k, v)) => out.push((
                    k.trim().to_string(),
                    Some(v.trim().trim_matches('"').to_string()),
                )),
                None => out.push((item.trim().to_string(), None)),
            }
        }
    }
    out
}

/// `rename_all` applied to a Rust identifier.
fn rename_all(rule: &str, ident: &str) -> String {
    let words = || {
        let mut w = Vec::new();
        let mut cur = String::new();
        for c in ident.chars() {
            if c == '_' {
                w.push(std::mem::take(&mut cur));
            } else if c.is_uppercase() && !cur.is_empty() {
                w.push(std::mem::take(&mut cur));
                cur.push(c);
            } else {
                cur.push(c);
            }
        }
        w.push(cur);
        w.retain(|x| !x.is_empty());
        w.into_iter().map(|x| x.to_lowercase()).collect::<Vec<_>>()
    };
    match rule {
        "snake_case" => words().join("_"),
        "kebab-case" => words().join("-"),
        "SCREAMING_SNAKE_CASE" => words().join("_").to_uppercase(),
        "lowercase" => ident.to_lowercase(),
        "UPPERCASE" => ident.to_uppercase(),
        other => panic!("the docs scanner does not know rename_all = {other:?}; teach it"),
    }
}

/// Capitalised identifiers of a type expression that are not external types.
fn type_refs(ty: &str) -> Vec<String> {
    ty.split(|c: char| !(c.is_alphanumeric() || c == '_'))
        .filter(|t| t.starts_with(|c: char| c.is_ascii_uppercase()))
        .filter(|t| !EXTERNAL_TYPES.contains(t))
        .map(str::to_string)
        .collect()
}

/// A field list `{ a: T, #[serde(default)] b: U }`'s body: names, requiredness, type refs.
fn parse_fields(
    body: &str,
    container_default: bool,
    rule: Option<&str>,
) -> (Vec<Name>, Vec<String>) {
    let mut names = Vec::new();
    let mut refs = Vec::new();
    for piece in split_top(body) {
        let (attrs, rest) = take_attrs(&piece);
        let rest = rest
            .strip_prefix("pub(crate)")
            .or_else(|| rest.strip_prefix("pub"))
            .unwrap_or(rest)
            .trim();
        let (ident, ty) = rest
            .split_once(':')
            .unwrap_or_else(|| panic!("not a field: {piece:?}"));
        let (ident, ty) = (ident.trim(), ty.trim());
        let mut name = rule.map_or(ident.to_string(), |r| rename_all(r, ident));
        let mut default = container_default;
        let mut skipped = false;
        for (k, v) in serde_items(&attrs) {
            match k.as_str() {
                "rename" => name = v.expect("rename = \"…\""),
                "default" => default = true,
                "skip" | "skip_deserializing" => skipped = true,
                "skip_serializing_if" | "skip_serializing" => {}
                other => panic!(
                    "the docs scanner does not know field attribute serde({other}); teach it"
                ),
            }
        }
        if skipped {
            continue;
        }
        refs.extend(type_refs(ty));
        names.push(Name {
            name,
            required: !default && !ty.starts_with("Option<"),
        });
    }
    (names, refs)
}

/// Scan Rust source for `#[derive(.. Deserialize ..)]` structs and enums.
fn scan(src: &str) -> Vec<Group> {
    let code: String = src
        .lines()
        .map(strip_comment)
        .collect::<Vec<_>>()
        .join("\n");
    let mut out = Vec::new();
    let mut from = 0;
    while let Some(at) = code[from..].find("#[derive(") {
        let start = from + at;
        if !code[..start]
            .rsplit('\n')
            .next()
            .unwrap_or("")
            .trim()
            .is_empty()
        {
            // not an attribute at the start of a line (e.g. inside a string)
            from = start + 1;
            continue;
        }
        let (attrs, rest) = take_attrs(&code[start..]);
        let item_at = code.len() - rest.len();
        from = item_at;
        let derives_de = attrs.iter().any(|a| {
            a.starts_with("derive(")
                && a.split(|c: char| !(c.is_alphanumeric() || c == '_'))
                    .any(|t| t == "Deserialize")
        });
        let rest = rest
            .strip_prefix("pub(crate)")
            .or_else(|| rest.strip_prefix("pub"))
            .unwrap_or(rest)
            .trim_start();
        let (is_enum, rest) = if let Some(r) = rest.strip_prefix("enum ") {
            (true, r)
        } else if let Some(r) = rest.strip_prefix("struct ") {
            (false, r)
        } else {
            continue;
        };
        let ty: String = rest
            .trim_start()
            .chars()
            .take_while(|c| c.is_alphanumeric() || *c == '_')
            .collect();
        let Some(brace) = rest.find(['{', ';', '(']) else {
            continue;
        };
        let open = code.len() - rest.len() + brace;
        if code.as_bytes()[open] != b'{' {
            // a unit or tuple struct: no named fields
            if derives_de {
                out.push(Group {
                    key: ty.clone(),
                    ty,
                    kind: Kind::Fields,
                    names: Vec::new(),
                    refs: Vec::new(),
                    strict: true,
                });
            }
            continue;
        }
        let close = matching(&code, open);
        from = close;
        if !derives_de {
            continue;
        }
        let body = &code[open + 1..close - 1];
        let mut rule = None;
        let mut container_default = false;
        let mut strict = false;
        for (k, v) in serde_items(&attrs) {
            match k.as_str() {
                "rename_all" => rule = v,
                "default" => container_default = true,
                "deny_unknown_fields" => strict = true,
                "rename" => {}
                other => panic!(
                    "the docs scanner does not know container attribute serde({other}) on {ty}; teach it"
                ),
            }
        }
        if !is_enum {
            let (names, refs) = parse_fields(body, container_default, rule.as_deref());
            out.push(Group {
                key: ty.clone(),
                ty,
                kind: Kind::Fields,
                names,
                refs,
                strict,
            });
            continue;
        }
        let mut variants = Vec::new();
        let mut enum_refs = Vec::new();
        for piece in split_top(body) {
            let (vattrs, rest) = take_attrs(&piece);
            let ident: String = rest
                .chars()
                .take_while(|c| c.is_alphanumeric() || *c == '_')
                .collect();
            let mut name = rule
                .as_deref()
                .map_or(ident.clone(), |r| rename_all(r, &ident));
            let mut skipped = false;
            for (k, v) in serde_items(&vattrs) {
                match k.as_str() {
                    "rename" => name = v.expect("rename = \"…\""),
                    "skip" | "skip_deserializing" => skipped = true,
                    "skip_serializing" => {}
                    other => panic!(
                        "the docs scanner does not know variant attribute serde({other}) on {ty}::{ident}; teach it"
                    ),
                }
            }
            if skipped {
                continue;
            }
            variants.push(Name {
                name,
                required: false,
            });
            let tail = rest[ident.len()..].trim_start();
            if tail.starts_with('{') {
                let end = matching(tail, 0);
                let (names, refs) = parse_fields(&tail[1..end - 1], false, None);
                enum_refs.extend(refs.iter().cloned());
                out.push(Group {
                    key: format!("{ty}::{ident}"),
                    ty: ty.clone(),
                    kind: Kind::Fields,
                    names,
                    refs,
                    strict,
                });
            } else if tail.starts_with('(') {
                let end = matching(tail, 0);
                enum_refs.extend(type_refs(&tail[1..end - 1]));
            }
        }
        out.push(Group {
            key: ty.clone(),
            ty,
            kind: Kind::Variants,
            names: variants,
            refs: enum_refs,
            strict: true,
        });
    }
    out
}

/// The groups a world file can reach from `WorldFile`, by key. Panics when a field names
/// a capitalised type that no scanned file defines (a new section in another file).
fn world_groups() -> BTreeMap<String, Group> {
    let mut by_type: BTreeMap<String, Vec<Group>> = BTreeMap::new();
    for f in SCHEMA_SOURCES {
        for g in scan(&read(f)) {
            by_type.entry(g.ty.clone()).or_default().push(g);
        }
    }
    let mut seen = BTreeSet::new();
    let mut queue = VecDeque::from(["WorldFile".to_string()]);
    let mut out = BTreeMap::new();
    while let Some(t) = queue.pop_front() {
        if !seen.insert(t.clone()) {
            continue;
        }
        let groups = by_type.get(&t).unwrap_or_else(|| {
            panic!(
                "type {t} is part of the world file but none of {SCHEMA_SOURCES:?} defines it \
                 with #[derive(Deserialize)]: add its file to SCHEMA_SOURCES and its tables to {REFERENCE}"
            )
        });
        for g in groups {
            queue.extend(g.refs.iter().cloned());
            out.insert(g.key.clone(), g.clone());
        }
    }
    out
}

#[test]
fn scanner_reads_structs_enums_and_serde_attributes() {
    let src = r##"
use serde::Deserialize;

/// A doc comment with braces { and a quote " and // slashes.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields, rename = "Thing")]
pub struct ThingFile {
    /// Required.
    pub a: Real,
    /// Optional by default.
    #[serde(default = "one")]
    pub b: Vec<Part>,
    // a plain comment: c: u32,
    pub c: Option<BTreeMap<String, Real>>,
    #[serde(rename = "dee")]
    d: (Real, Real),
    #[serde(skip)]
    pub e: usize,
    pub f: Option<super::other::Mode>,
}

#[derive(Clone, Debug, Serialize)]
pub struct NotRead {
    pub z: Real,
}

#[derive(Clone, Copy, Debug,
         Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Mode {
    /// Unit.
    FastMode,
    /// Struct variant.
    Slow {
        /// Field.
        speed: Real,
        #[serde(default)]
        limit: Option<usize>,
    },
    /// Tuple variant.
    Wrapped(Part),
}

#[derive(Deserialize)]
pub struct Part;

fn body() { let s = "#[derive(Deserialize)] struct Fake { x: u8 }"; }
"##;
    let g = scan(src);
    let keys: Vec<_> = g.iter().map(|g| g.key.as_str()).collect();
    assert_eq!(keys, ["ThingFile", "Mode::Slow", "Mode", "Part"]);
    let names = |k: &str| -> Vec<(String, bool)> {
        g.iter()
            .find(|g| g.key == k)
            .unwrap()
            .names
            .iter()
            .map(|n| (n.name.clone(), n.required))
            .collect()
    };
    let own = |v: &[(&str, bool)]| -> Vec<(String, bool)> {
        v.iter().map(|(n, r)| (n.to_string(), *r)).collect()
    };
    assert_eq!(
        names("ThingFile"),
        own(&[
            ("a", true),
            ("b", false),
            ("c", false),
            ("dee", true),
            ("f", false)
        ])
    );
    assert_eq!(
        names("Mode"),
        own(&[("fast_mode", false), ("slow", false), ("wrapped", false)])
    );
    assert_eq!(
        names("Mode::Slow"),
        own(&[("speed", true), ("limit", false)])
    );
    let thing = g.iter().find(|g| g.key == "ThingFile").unwrap();
    assert_eq!(thing.refs, ["Part", "Mode"]);
    assert_eq!(g.iter().find(|g| g.key == "Mode").unwrap().refs, ["Part"]);
    assert!(thing.strict, "deny_unknown_fields");
    assert!(!g.iter().find(|g| g.key == "Mode::Slow").unwrap().strict);
    assert_eq!(rename_all("snake_case", "TargetEss"), "target_ess");
}

#[test]
fn scanner_finds_the_world_schema() {
    let g = world_groups();
    // a few anchors: if these move, the scanner (not the docs) is wrong
    let names = |k: &str| -> Vec<String> { g[k].names.iter().map(|n| n.name.clone()).collect() };
    assert!(names("WorldFile").contains(&"dmbd".to_string()));
    assert_eq!(
        names("Footprint::Rect"),
        ["length", "width", "rear", "height"]
    );
    assert_eq!(names("Profile"), ["paper", "scale"]);
    assert!(
        g["Obstacle"]
            .names
            .iter()
            .any(|n| n.name == "z" && !n.required)
    );
    assert!(
        g["RobotFile"]
            .names
            .iter()
            .any(|n| n.name == "samples" && n.required)
    );
    assert!(!g.contains_key("DmbdSettings"), "not deserialised");
    assert!(g.contains_key("Disturbances") && g.contains_key("Term::RobotCollision"));
}

/// Struct (variant) field lists of the world file that silently ignore an unknown field,
/// because their type lacks `#[serde(deny_unknown_fields)]`. The reference says so where it
/// documents them; a change here must change that note.
const LENIENT: &[&str] = &[];

#[test]
fn unknown_fields_are_errors_except_where_the_reference_says_otherwise() {
    let lenient: Vec<String> = world_groups()
        .into_values()
        .filter(|g| g.kind == Kind::Fields && !g.names.is_empty() && !g.strict)
        .map(|g| g.key)
        .collect();
    assert_eq!(
        lenient, LENIENT,
        "update LENIENT and the note in {REFERENCE} (search 'misspelt')"
    );
    let md = read(REFERENCE);
    for key in LENIENT {
        let variant = key.rsplit("::").next().unwrap();
        assert!(
            md.lines()
                .any(|l| l.contains("misspelt") && l.contains(&format!("`{variant}`"))),
            "{REFERENCE} does not warn that {key} ignores misspelt fields"
        );
    }
}

// ---------------------------------------------------------------------------------------
// The reference's tables
// ---------------------------------------------------------------------------------------

/// One marked table of the reference.
struct DocTable {
    key: String,
    line: usize,
    header: Vec<String>,
    /// (first-column name, cells)
    rows: Vec<(String, Vec<String>)>,
}

/// Cells of a markdown table row (`|` inside backticks or escaped as `\|` does not split).
fn cells(line: &str) -> Vec<String> {
    let inner = line.trim().trim_start_matches('|');
    let inner = inner.strip_suffix('|').unwrap_or(inner);
    let mut out = Vec::new();
    let mut cur = String::new();
    let mut code = false;
    let mut prev = ' ';
    for c in inner.chars() {
        match c {
            '`' => code = !code,
            '|' if !code && prev != '\\' => {
                out.push(std::mem::take(&mut cur).trim().to_string());
                prev = c;
                continue;
            }
            _ => {}
        }
        cur.push(c);
        prev = c;
    }
    out.push(cur.trim().to_string());
    out
}

fn doc_tables(md: &str) -> Vec<DocTable> {
    let lines: Vec<&str> = md.lines().collect();
    let mut out = Vec::new();
    for (i, l) in lines.iter().enumerate() {
        let Some(key) = l
            .trim()
            .strip_prefix("<!-- schema:")
            .and_then(|x| x.strip_suffix("-->"))
        else {
            continue;
        };
        let mut j = i + 1;
        while j < lines.len() && lines[j].trim().is_empty() {
            j += 1;
        }
        assert!(
            j + 1 < lines.len() && lines[j].trim_start().starts_with('|'),
            "{REFERENCE}:{}: schema marker {key:?} is not followed by a table",
            i + 1
        );
        let header: Vec<String> = cells(lines[j]).iter().map(|c| c.to_lowercase()).collect();
        let mut rows = Vec::new();
        for (k, row) in lines.iter().enumerate().skip(j + 2) {
            if !row.trim_start().starts_with('|') {
                break;
            }
            let c = cells(row);
            let first = &c[0];
            let name = first
                .strip_prefix('`')
                .and_then(|x| x.strip_suffix('`'))
                .filter(|x| !x.contains('`') && !x.is_empty())
                .unwrap_or_else(|| {
                    panic!(
                        "{REFERENCE}:{}: the first cell of a schema row must be one `name`, got {first:?}",
                        k + 1
                    )
                });
            rows.push((name.to_string(), c));
        }
        out.push(DocTable {
            key: key.trim().to_string(),
            line: i + 1,
            header,
            rows,
        });
    }
    out
}

#[test]
fn the_reference_lists_every_field_and_variant_of_the_schema_and_nothing_else() {
    let schema = world_groups();
    let md = read(REFERENCE);
    let tables = doc_tables(&md);
    let mut problems = Vec::new();
    let mut documented = BTreeSet::new();
    for t in &tables {
        if !documented.insert(t.key.clone()) {
            problems.push(format!(
                "{REFERENCE}:{}: a second table for {}",
                t.line, t.key
            ));
            continue;
        }
        let Some(g) = schema.get(&t.key) else {
            problems.push(format!(
                "{REFERENCE}:{}: table for {}, which the world schema does not have",
                t.line, t.key
            ));
            continue;
        };
        let want: BTreeSet<&str> = g.names.iter().map(|n| n.name.as_str()).collect();
        let mut have = BTreeSet::new();
        for (name, _) in &t.rows {
            if !have.insert(name.as_str()) {
                problems.push(format!(
                    "{REFERENCE}:{}: {}: `{name}` listed twice",
                    t.line, t.key
                ));
            }
        }
        for n in want.difference(&have) {
            problems.push(format!(
                "{REFERENCE}:{}: {}: `{n}` is in the schema but not in the table",
                t.line, t.key
            ));
        }
        for n in have.difference(&want) {
            problems.push(format!(
                "{REFERENCE}:{}: {}: `{n}` is in the table but not in the schema",
                t.line, t.key
            ));
        }
        match g.kind {
            Kind::Variants => {
                if t.header.first().map(String::as_str) != Some("variant") {
                    problems.push(format!(
                        "{REFERENCE}:{}: {}: a variant table starts with a `variant` column",
                        t.line, t.key
                    ));
                }
            }
            Kind::Fields => {
                let col = |c: &str| t.header.iter().position(|h| h == c);
                for c in ["field", "type", "unit", "default", "valid range"] {
                    if col(c).is_none() {
                        problems.push(format!(
                            "{REFERENCE}:{}: {}: the field table lacks a `{c}` column",
                            t.line, t.key
                        ));
                    }
                }
                let Some(d) = col("default") else { continue };
                for (name, c) in &t.rows {
                    let Some(n) = g.names.iter().find(|n| &n.name == name) else {
                        continue;
                    };
                    let says_required = c.get(d).is_some_and(|x| {
                        x.trim_matches('*').trim().eq_ignore_ascii_case("required")
                    });
                    if says_required != n.required {
                        problems.push(format!(
                            "{REFERENCE}:{}: {}.{name}: serde {} it, the default column says {:?}",
                            t.line,
                            t.key,
                            if n.required {
                                "requires"
                            } else {
                                "does not require"
                            },
                            c.get(d).map_or("", String::as_str)
                        ));
                    }
                }
            }
        }
    }
    for (key, g) in &schema {
        if !g.names.is_empty() && !documented.contains(key) {
            problems.push(format!(
                "{REFERENCE}: no table for {key} ({:?}): add one after <!-- schema: {key} -->",
                g.names.iter().map(|n| n.name.as_str()).collect::<Vec<_>>()
            ));
        }
    }
    assert!(problems.is_empty(), "{}", problems.join("\n"));
}

// ---------------------------------------------------------------------------------------
// The RON blocks of both documents
// ---------------------------------------------------------------------------------------

/// A fenced ```ron block: its info string after `ron`, its text and its first line.
struct Block {
    info: String,
    text: String,
    line: usize,
}

fn ron_blocks(md: &str) -> Vec<Block> {
    let mut out = Vec::new();
    let mut cur: Option<Block> = None;
    for (i, l) in md.lines().enumerate() {
        if let Some(b) = cur.as_mut() {
            if l.trim_end() == "```" {
                out.push(cur.take().unwrap());
            } else {
                b.text.push_str(l);
                b.text.push('\n');
            }
        } else if let Some(info) = l.strip_prefix("```ron") {
            cur = Some(Block {
                info: info.trim().to_string(),
                text: String::new(),
                line: i + 2,
            });
        }
    }
    assert!(cur.is_none(), "an unclosed ```ron block");
    out
}

/// Deserialise `text` as the schema type `ty` (`[T]` for a list of T).
fn fragment(ty: &str, text: &str) -> Result<(), String> {
    use dmbd::cost::Term;
    use dmbd::dynamics::Dynamics;
    use dmbd::geometry::{Footprint, Obstacle, Zone};
    use dmbd::settings::DmbdFile;
    use dmbd::world::disturbance::Disturbances;
    use dmbd::world::moving::MovingObstacle;
    use dmbd::world::schema::{
        Arrive, Centralised, DiffusionParams, Randomize, RobotFile, SuccessCriteria, WorldFile,
    };
    fn de<T: serde::de::DeserializeOwned>(text: &str) -> Result<(), String> {
        ron::Options::default()
            .with_default_extension(ron::extensions::Extensions::IMPLICIT_SOME)
            .from_str::<T>(text)
            .map(|_| ())
            .map_err(|e| e.to_string())
    }
    let (list, name) = match ty.strip_prefix('[').and_then(|x| x.strip_suffix(']')) {
        Some(n) => (true, n),
        None => (false, ty),
    };
    macro_rules! pick {
        ($($n:ident),*) => {
            match name {
                $(stringify!($n) => if list { de::<Vec<$n>>(text) } else { de::<$n>(text) },)*
                other => panic!("```ron {other}: not a type the docs test knows"),
            }
        };
    }
    pick!(
        WorldFile,
        DiffusionParams,
        SuccessCriteria,
        Obstacle,
        Zone,
        RobotFile,
        Dynamics,
        Footprint,
        Term,
        DmbdFile,
        Disturbances,
        Randomize,
        Centralised,
        Arrive,
        MovingObstacle
    )
}

/// Parse and validate a whole world given as text.
fn world_from_text(text: &str, name: &str) -> Result<dmbd::world::Scenario, WorldError> {
    build(parse(text, name)?, Path::new(name), 0)
}

fn check_blocks(doc: &str) -> usize {
    let md = read(doc);
    let blocks = ron_blocks(&md);
    let mut problems = Vec::new();
    for b in &blocks {
        let at = format!("{doc}:{}", b.line);
        let (wrong, ty) = match b.info.strip_prefix("wrong") {
            Some(rest) => (true, rest.trim()),
            None => (false, b.info.as_str()),
        };
        let result = if ty.is_empty() {
            world_from_text(&b.text, &at)
                .map(|_| ())
                .map_err(|e| e.to_string())
        } else {
            fragment(ty, &b.text)
        };
        match (wrong, result) {
            (false, Err(e)) => problems.push(format!("{at}: ```ron {}: {e}", b.info)),
            (true, Ok(())) => {
                problems.push(format!("{at}: ```ron {} is marked wrong but loads", b.info))
            }
            _ => {}
        }
    }
    assert!(problems.is_empty(), "{}", problems.join("\n"));
    blocks.len()
}

#[test]
fn every_ron_block_of_the_reference_parses() {
    let n = check_blocks(REFERENCE);
    assert!(n >= 10, "{REFERENCE} has only {n} ```ron blocks");
}

#[test]
fn every_ron_block_of_the_walkthrough_parses() {
    let n = check_blocks(WALKTHROUGH);
    assert!(n >= 3, "{WALKTHROUGH} has only {n} ```ron blocks");
}

// ---------------------------------------------------------------------------------------
// Quoted error messages
// ---------------------------------------------------------------------------------------

/// The fixture with `from` replaced by `to` (which must occur in it).
fn mutated(from: &str, to: &str) -> String {
    let w = read(FIXTURE);
    assert!(w.contains(from), "{FIXTURE} has no {from:?}");
    w.replacen(from, to, 1)
}

/// What the loader says about a world text, without the file and position prefix.
fn error_of(text: &str) -> String {
    match world_from_text(text, "w.ron") {
        Ok(_) => panic!("loads:\n{text}"),
        Err(WorldError::Parse { message, .. }) => message,
        Err(WorldError::Invalid { field, message, .. })
        | Err(WorldError::InvalidAt { field, message, .. }) => format!("{field}: {message}"),
        Err(e) => e.to_string(),
    }
}

#[test]
fn the_error_messages_the_docs_quote_are_the_loaders() {
    let docs = format!("{}\n{}", read(REFERENCE), read(WALKTHROUGH));
    let cases = [
        ("blank world", "World(name: \"first_world\")\n".to_string()),
        (
            "no robots",
            "World(\n  name: \"first_world\",\n  dt: 0.25,\n  horizon: 100,\n  diffusion: (steps: 100, beta0: 1e-5, beta_t: 0.01),\n  robots: [],\n  success: (goal_tolerance: 1.5),\n)\n"
                .to_string(),
        ),
        (
            "positional obstacle",
            mutated("(x: -7.0, y: 7.0, radius: 2.5)", "(-7.0, 7.0, 0.0, 2.5)"),
        ),
        (
            "misspelt field",
            mutated("(x: -7.0, y: 7.0, radius: 2.5)", "(x: -7.0, y: 7.0, r: 2.5)"),
        ),
        ("wrong struct name", mutated("    Robot(", "    Robots(")),
        (
            "unknown variant",
            mutated("RobotCollision(weight: 500.0)", "Collision(weight: 500.0)"),
        ),
        ("tuple for a list", mutated("goal: [20.0, -2.0]", "goal: (20.0, -2.0)")),
        (
            "list for a tuple",
            mutated("  attempts: 3,", "  attempts: 3,\n  dmbd: (collision_ramp: [1.0, 5.0]),"),
        ),
        ("real for an integer", mutated("horizon: 100", "horizon: 100.0")),
        ("unquoted name", mutated("name: \"red\"", "name: red")),
        (
            "short start",
            mutated("start: [-20.0, -2.0, 0.0, 0.0]", "start: [-20.0, -2.0, 0.0]"),
        ),
        ("rear in percent", mutated("rear: 0.2", "rear: 80.0")),
        ("window past the horizon", mutated("last: 25", "last: 200")),
        ("goal term without goal", mutated("      goal: [20.0, -2.0],\n", "")),
        ("zero temperature", mutated("temperature: 0.01", "temperature: 0.0")),
        (
            "negative noise",
            mutated(
                "  attempts: 3,",
                "  attempts: 3,\n  disturbances: Disturbances(actuation_noise: -1.0),",
            ),
        ),
        (
            "repair growth below 1",
            mutated(
                "  attempts: 3,",
                "  attempts: 3,\n  dmbd: (repair: (rounds: 10, steps: 30, growth: 0.5)),",
            ),
        ),
        (
            "empty elevator zone",
            mutated(
                "  obstacles: [",
                "  elevators: [(x_min: 2.0, x_max: 1.0, y_min: 0.0, y_max: 1.0)],\n  obstacles: [",
            ),
        ),
        ("zero acceleration limit", mutated("max_accel: 2.0", "max_accel: 0.0")),
        ("duplicate name", mutated("name: \"green\"", "name: \"red\"")),
    ];
    let mut missing = Vec::new();
    for (what, text) in &cases {
        let e = error_of(text);
        if !docs.contains(&e) {
            missing.push(format!("{what}: the docs do not quote {e:?}"));
        }
    }
    assert!(missing.is_empty(), "{}", missing.join("\n"));
}

// ---------------------------------------------------------------------------------------
// The walkthrough's world
// ---------------------------------------------------------------------------------------

#[test]
fn the_walkthrough_ends_with_the_fixture_world() {
    let md = read(WALKTHROUGH);
    let last = ron_blocks(&md)
        .into_iter()
        .rfind(|b| b.info.is_empty())
        .expect("a complete world in the walkthrough");
    assert_eq!(
        last.text,
        read(FIXTURE),
        "the last ```ron world of {WALKTHROUGH} (line {}) must equal {FIXTURE}",
        last.line
    );
    // nothing but prose after it: it is the complete world the walkthrough ends with
    let after = &md[md.rfind(&last.text).unwrap() + last.text.len()..];
    assert!(
        !after.contains("```ron"),
        "{WALKTHROUGH}: a ```ron block after the complete world"
    );
}

#[test]
fn the_fixture_is_a_three_car_intersection_that_plans_and_validates() {
    let path = root().join(FIXTURE);
    let sc = load(&path, 0, &Default::default()).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(sc.robots.len(), 3, "three cars");
    assert_eq!(sc.obstacles.len(), 2, "two obstacles");
    for r in &sc.robots {
        assert!(
            matches!(r.dynamics, dmbd::dynamics::Dynamics::Bicycle { .. }),
            "{} is a car",
            r.name
        );
        assert!(r.goal.is_some(), "{} has a goal", r.name);
    }
    let backend = Arc::new(CpuBackend::new(2).unwrap());
    let t = std::time::Instant::now();
    let o = dmbd::experiment::plan_world(&sc, PlannerKind::Dmbd, backend).unwrap();
    let wall = t.elapsed().as_secs_f64();
    eprintln!(
        "{FIXTURE}: planned in {:.3} s ({:.3} s with validation), {} attempt(s), success {}",
        o.report.planning_time_s, wall, o.report.attempts, o.validation.success
    );
    assert!(
        o.validation.success,
        "{FIXTURE} fails validation: goals {:?}, collisions {:?}",
        o.report.goal_distance, o.report.collisions
    );
}

#[test]
fn dmbd_check_accepts_the_fixture() {
    let o = common::dmbd(&["check", FIXTURE]);
    let out = String::from_utf8_lossy(&o.stdout);
    assert_eq!(
        o.status.code(),
        Some(0),
        "{out}\n{}",
        String::from_utf8_lossy(&o.stderr)
    );
    assert!(
        out.contains("3 robots") && out.contains("2 obstacles"),
        "{out}"
    );
}

#[test]
fn the_walkthrough_commands_plan_the_fixture_and_reject_an_overlapping_start() {
    let dir = std::env::temp_dir().join(format!("dmbd-world_docs-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let o = common::dmbd(&["world", FIXTURE, "--out", dir.to_str().unwrap()]);
    let out = String::from_utf8_lossy(&o.stdout);
    assert_eq!(
        o.status.code(),
        Some(0),
        "{out}\n{}",
        String::from_utf8_lossy(&o.stderr)
    );
    assert!(out.contains("SUCCESS"), "{out}");
    for f in ["report.json", "plan.svg", "index.html"] {
        assert!(dir.join(f).exists(), "world --out wrote no {f}");
    }
    // the walkthrough's overlapping-start example: green moved onto red's start
    let bad = dir.join("overlap.ron");
    std::fs::write(
        &bad,
        mutated(
            "start: [2.0, -20.0, 1.5707964, 0.0]",
            "start: [-18.0, -2.0, 0.0, 0.0]",
        ),
    )
    .unwrap();
    let o = common::dmbd(&["check", bad.to_str().unwrap()]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    let msg = err
        .trim()
        .split_once(": ")
        .and_then(|(_, m)| m.split_once(": "))
        .map(|(_, m)| m.to_string())
        .unwrap_or_else(|| panic!("unexpected message {err:?}"));
    assert!(
        read(WALKTHROUGH).contains(&msg),
        "{WALKTHROUGH} does not quote {msg:?}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}
