//! The README's world example must stay a valid world.

use std::path::Path;

#[test]
fn readme_world_example_loads() {
    let readme =
        std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("README.md")).unwrap();
    let start = readme.find("```ron\n").expect("README has a ron example") + 7;
    let end = start + readme[start..].find("```").unwrap();
    let world = dmbd::world::parse(&readme[start..end], "README.md").unwrap();
    let sc = dmbd::world::build(world, Path::new("README.md"), 0).unwrap();
    assert_eq!(sc.robots.len(), 2);
    assert_eq!(sc.obstacles.len(), 1);
}
