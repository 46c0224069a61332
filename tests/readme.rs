//! What README shows must stay true: its world example a valid world, its quick-start output what the command prints.

use std::path::Path;

/// The body of the first fenced block of language `lang` in `text`.
fn fenced<'a>(text: &'a str, lang: &str) -> &'a str {
    let open = format!("```{lang}\n");
    let start = text
        .find(&open)
        .unwrap_or_else(|| panic!("README has a {lang} block"))
        + open.len();
    let end = start + text[start..].find("```").expect("the block is closed");
    &text[start..end]
}

#[test]
fn readme_world_example_loads() {
    let readme =
        std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("README.md")).unwrap();
    let world = dmbd::world::parse(fenced(&readme, "ron"), "README.md").unwrap();
    let sc = dmbd::world::build(world, Path::new("README.md"), 0).unwrap();
    assert_eq!(sc.robots.len(), 2);
    assert_eq!(sc.obstacles.len(), 1);
}

/// The output README's quick start shows for `cargo run -- world multi_floor.ron` is what
/// that command prints now: every line but `planned` (its time, backend and thread count
/// are the machine's) must match, so a change of plan, verdict or summary layout cannot
/// leave the README describing an older build.
#[test]
fn readme_quick_start_output_is_what_the_command_prints() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let readme = std::fs::read_to_string(root.join("README.md")).unwrap();
    let start = readme
        .find("The first command prints")
        .expect("README has the quick start's output");
    let shown: Vec<&str> = fenced(&readme[start..], "text").lines().collect();

    let out = std::process::Command::new(env!("CARGO_BIN_EXE_dmbd"))
        .args(["world", "multi_floor.ron"])
        .current_dir(root)
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(0), "{out:?}");
    let printed = String::from_utf8(out.stdout).unwrap();
    let printed: Vec<&str> = printed.lines().collect();
    let planned = printed
        .iter()
        .find(|l| l.starts_with("planned"))
        .expect("a planned line");
    if !planned.contains("backend cpu") {
        // `auto` picked a GPU adapter on this machine: another backend plans other bits.
        eprintln!("skipped: the default backend here is not the CPU ({planned})");
        return;
    }
    assert_eq!(
        shown.len(),
        printed.len(),
        "README:\n{shown:#?}\nnow:\n{printed:#?}"
    );
    for (s, p) in shown.iter().zip(&printed) {
        if s.starts_with("planned") {
            assert!(p.starts_with("planned    in "), "{p}");
            continue;
        }
        assert_eq!(
            s.trim_end(),
            p.trim_end(),
            "README line differs from the output"
        );
    }
}
