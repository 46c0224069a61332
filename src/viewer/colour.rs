//! Robot colours, one rule for every picture (plan.svg, the viewer, the GIF).

/// Colour of robot `k` of `n` (evenly spaced hues).
pub fn robot_colour(k: usize, n: usize) -> String {
    let hue = (k as f32 * 360.0 / n.max(1) as f32 + 210.0) % 360.0;
    format!("hsl({hue:.0}, 70%, 42%)")
}
