//! Robot colours, one rule for every picture (plan.svg, the viewer, the GIF).
//!
//! A robot whose name is a colour word — the whole name, or its first word before `_`, `-`,
//! `.` or a space, in any case (`red`, `Blue`, `green_car`, `orange-2`) — is drawn in that
//! colour (a shade that reads on a white background). Every other robot gets one of evenly
//! spaced hues by its index.

/// The colour words robots may be named after and the CSS colour each is drawn in.
pub const NAMED: &[(&str, &str)] = &[
    ("red", "#d62728"),
    ("blue", "#1f77b4"),
    ("green", "#2ca02c"),
    ("orange", "#ff7f0e"),
    ("purple", "#9467bd"),
    ("violet", "#8a4fd8"),
    ("brown", "#8c564b"),
    ("pink", "#e377c2"),
    ("magenta", "#c71fb4"),
    ("grey", "#7f7f7f"),
    ("gray", "#7f7f7f"),
    ("black", "#222222"),
    ("olive", "#8f9a1c"),
    ("cyan", "#17becf"),
    ("teal", "#008080"),
    ("navy", "#1f3a93"),
    ("yellow", "#d4a800"),
    ("gold", "#c9a100"),
    ("lime", "#6cc417"),
    ("maroon", "#800000"),
];

/// The colour word `name` is named after, if any (see the module documentation).
pub fn named_colour(name: &str) -> Option<&'static str> {
    let first = name
        .split(['_', '-', '.', ' '])
        .next()
        .unwrap_or(name)
        .to_ascii_lowercase();
    NAMED.iter().find(|(w, _)| *w == first).map(|(_, c)| *c)
}

/// Colour of robot `k` of `n`, named `name`: its named colour, else evenly spaced hues.
pub fn robot_colour(name: &str, k: usize, n: usize) -> String {
    if let Some(c) = named_colour(name) {
        return c.to_string();
    }
    let hue = (k as f32 * 360.0 / n.max(1) as f32 + 210.0) % 360.0;
    format!("hsl({hue:.0}, 70%, 42%)")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_robot_named_after_a_colour_gets_that_colour() {
        assert_eq!(robot_colour("red", 1, 2), "#d62728");
        assert_eq!(robot_colour("Blue", 0, 2), "#1f77b4");
        assert_eq!(robot_colour("green_car", 0, 3), "#2ca02c");
        assert_eq!(robot_colour("orange-2", 0, 3), "#ff7f0e");
        // not a colour word: the hue of its index
        assert_eq!(robot_colour("r0", 0, 2), "hsl(210, 70%, 42%)");
        assert_eq!(robot_colour("redwood", 1, 2), "hsl(30, 70%, 42%)");
    }

    #[test]
    fn named_colours_parse_for_the_gif() {
        for (_, c) in NAMED {
            assert_ne!(crate::viewer::gif::parse_colour(c), [128, 128, 128], "{c}");
        }
    }
}
