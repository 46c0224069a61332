//! The animation as an animated GIF (`world --gif FILE`): the executed poses when an
//! execution ran, else the planned ones. tiny-skia rasterises each frame (floors side by
//! side, as on the page) and the `gif` crate quantises and encodes it.

use tiny_skia::{
    Color, FillRule, LineCap, LineJoin, Paint, PathBuilder, Pixmap, Stroke, StrokeDash, Transform,
};

use super::ViewerError;
use super::input::ViewerInput;
use super::scene::{FLOOR_EPS, SceneFootprint};
use crate::math::Real;

/// Size and pace of the GIF.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GifOptions {
    /// Width of the image (px); the height follows the world's aspect ratio.
    pub width: u32,
    /// At most this many frames (steps are skipped evenly beyond it).
    pub max_frames: usize,
    /// Playback speed as a multiple of real time.
    pub speedup: f32,
}

impl Default for GifOptions {
    fn default() -> Self {
        GifOptions {
            width: 800,
            max_frames: 150,
            speedup: 4.0,
        }
    }
}

/// `hsl(h, s%, l%)` or `#rrggbb` → RGB; grey for anything else.
pub fn parse_colour(css: &str) -> [u8; 3] {
    let s = css.trim();
    if let Some(hex) = s.strip_prefix('#')
        && hex.len() == 6
        && let Ok(v) = u32::from_str_radix(hex, 16)
    {
        return [(v >> 16) as u8, (v >> 8) as u8, v as u8];
    }
    let Some(body) = s.strip_prefix("hsl(").and_then(|r| r.strip_suffix(')')) else {
        return [128, 128, 128];
    };
    let v: Vec<f32> = body
        .split(',')
        .map(|p| p.trim().trim_end_matches('%').parse().unwrap_or(0.0))
        .collect();
    if v.len() != 3 {
        return [128, 128, 128];
    }
    let (h, sat, l) = (v[0].rem_euclid(360.0), v[1] / 100.0, v[2] / 100.0);
    let c = (1.0 - (2.0 * l - 1.0).abs()) * sat;
    let x = c * (1.0 - ((h / 60.0) % 2.0 - 1.0).abs());
    let m = l - c / 2.0;
    let (r, g, b) = match (h / 60.0) as u32 {
        0 => (c, x, 0.0),
        1 => (x, c, 0.0),
        2 => (0.0, c, x),
        3 => (0.0, x, c),
        4 => (x, 0.0, c),
        _ => (c, 0.0, x),
    };
    let to = |v: f32| ((v + m) * 255.0).round().clamp(0.0, 255.0) as u8;
    [to(r), to(g), to(b)]
}

struct Layout {
    x0: Real,
    y1: Real,
    scale: f32,
    panel_w: f32,
    panel_h: f32,
    floors: Vec<Real>,
}

impl Layout {
    fn px(&self, panel: usize, x: Real, y: Real) -> (f32, f32) {
        (
            panel as f32 * self.panel_w + (x - self.x0) * self.scale,
            (self.y1 - y) * self.scale,
        )
    }

    /// Panels a body at height `z` is drawn on, with its opacity there.
    fn panels_of(&self, z: Real) -> Vec<(usize, f32)> {
        let f = &self.floors;
        if let Some(i) = f.iter().position(|h| (h - z).abs() < FLOOR_EPS) {
            return vec![(i, 1.0)];
        }
        match f.iter().position(|h| *h > z) {
            Some(0) | None => vec![(nearest(f, z), 1.0)],
            Some(i) => vec![(i - 1, 0.5), (i, 0.5)],
        }
    }
}

fn nearest(f: &[Real], z: Real) -> usize {
    let mut best = 0;
    for (i, h) in f.iter().enumerate() {
        if (h - z).abs() < (f[best] - z).abs() {
            best = i;
        }
    }
    best
}

fn paint(rgb: [u8; 3], a: f32) -> Paint<'static> {
    let mut p = Paint::default();
    p.set_color_rgba8(rgb[0], rgb[1], rgb[2], (a.clamp(0.0, 1.0) * 255.0) as u8);
    p.anti_alias = true;
    p
}

fn stroke(width: f32) -> Stroke {
    Stroke {
        width,
        line_cap: LineCap::Round,
        line_join: LineJoin::Round,
        ..Stroke::default()
    }
}

fn circle(
    pm: &mut Pixmap,
    c: (f32, f32),
    r: f32,
    fill: Option<&Paint>,
    line: Option<(&Paint, &Stroke)>,
) {
    if let Some(path) = PathBuilder::from_circle(c.0, c.1, r.max(0.5)) {
        if let Some(f) = fill {
            pm.fill_path(&path, f, FillRule::Winding, Transform::identity(), None);
        }
        if let Some((p, s)) = line {
            pm.stroke_path(&path, p, s, Transform::identity(), None);
        }
    }
}

/// The GIF of `input`'s animation.
pub fn render_gif(input: &ViewerInput, opts: &GifOptions) -> Result<Vec<u8>, ViewerError> {
    input.check().map_err(ViewerError::Gif)?;
    let sc = &input.scene;
    let poses = input.execution.as_ref().map_or(&sc.poses, |x| &x.poses);
    let steps = poses.iter().map(|p| p.len()).max().unwrap_or(0);
    if steps == 0 {
        return Err(ViewerError::Gif("no poses to animate".into()));
    }
    let floors = if sc.floors.is_empty() {
        vec![0.0]
    } else {
        sc.floors.clone()
    };
    let nf = floors.len() as u32;
    let [bx0, by0, bx1, by1] = sc.bounds;
    let (w_m, h_m) = ((bx1 - bx0).max(1e-3), (by1 - by0).max(1e-3));
    let width = opts.width.clamp(64, 4096);
    let panel_w = (width / nf) as f32;
    let scale = panel_w / w_m;
    let height = ((h_m * scale).ceil() as u32).clamp(16, 4096) + 8;
    let lay = Layout {
        x0: bx0,
        y1: by1,
        scale,
        panel_w,
        panel_h: height as f32 - 8.0,
        floors,
    };
    let mut base = Pixmap::new(panel_w as u32 * nf, height)
        .ok_or_else(|| ViewerError::Gif("image size out of range".into()))?;
    let (width, height) = (base.width(), base.height());
    base.fill(Color::from_rgba8(255, 255, 255, 255));
    let colours: Vec<[u8; 3]> = sc.robots.iter().map(|r| parse_colour(&r.colour)).collect();
    for f in 0..lay.floors.len() {
        let (l, t) = lay.px(f, bx0, by1);
        if let Some(rect) =
            tiny_skia::Rect::from_xywh(l + 1.0, t + 1.0, panel_w - 2.0, lay.panel_h - 2.0)
        {
            base.fill_rect(
                rect,
                &paint([251, 251, 248], 1.0),
                Transform::identity(),
                None,
            );
        }
        for z in &sc.elevators {
            let (a, b) = lay.px(f, z.x_min, z.y_max);
            let (c, d) = lay.px(f, z.x_max, z.y_min);
            if let Some(rect) = tiny_skia::Rect::from_ltrb(a, b, c, d) {
                base.fill_rect(
                    rect,
                    &paint([246, 231, 168], 1.0),
                    Transform::identity(),
                    None,
                );
                let path = PathBuilder::from_rect(rect);
                base.stroke_path(
                    &path,
                    &paint([201, 162, 39], 1.0),
                    &stroke(1.0),
                    Transform::identity(),
                    None,
                );
            }
        }
        for o in &sc.obstacles {
            if nearest(&lay.floors, o.z) != f {
                continue;
            }
            circle(
                &mut base,
                lay.px(f, o.x, o.y),
                o.radius * scale,
                Some(&paint([154, 154, 154], 1.0)),
                Some((&paint([85, 85, 85], 1.0), &stroke(1.0))),
            );
        }
    }
    // goals and the faint planned paths
    for (k, r) in sc.robots.iter().enumerate() {
        let last_z = sc.poses[k].last().map_or(0.0, |p| p[3]);
        if let Some(g) = r.goal {
            let f = nearest(&lay.floors, if r.goal_has_floor { g[2] } else { last_z });
            let mut s = stroke(1.5);
            s.dash = StrokeDash::new(vec![4.0, 3.0], 0.0);
            circle(
                &mut base,
                lay.px(f, g[0], g[1]),
                sc.goal_tolerance * scale,
                None,
                Some((&paint(colours[k], 1.0), &s)),
            );
        }
        polyline(
            &mut base,
            &lay,
            &sc.poses[k],
            sc.poses[k].len(),
            &paint(colours[k], 0.25),
            1.0,
        );
    }
    let stride = steps.div_ceil(opts.max_frames.max(1)).max(1);
    let delay = ((stride as f32 * sc.dt * 100.0 / opts.speedup.max(0.01)).round() as u16).max(2);
    let mut out = Vec::new();
    {
        let mut enc = ::gif::Encoder::new(&mut out, width as u16, height as u16, &[])
            .map_err(|e| ViewerError::Gif(e.to_string()))?;
        enc.set_repeat(::gif::Repeat::Infinite)
            .map_err(|e| ViewerError::Gif(e.to_string()))?;
        let mut frames: Vec<usize> = (0..steps).step_by(stride).collect();
        if frames.last() != Some(&(steps - 1)) {
            frames.push(steps - 1);
        }
        let mut prev: Option<Vec<u8>> = None;
        for (i, &t) in frames.iter().enumerate() {
            let mut pm = base.clone();
            draw_frame(&mut pm, &lay, input, poses, &colours, t, steps);
            let rgba = pm.take();
            let mut frame = match &prev {
                None => {
                    let mut full = rgba.clone();
                    ::gif::Frame::from_rgba_speed(width as u16, height as u16, &mut full, 10)
                }
                Some(before) => changed_part(before, &rgba, width, height),
            };
            frame.dispose = ::gif::DisposalMethod::Keep;
            frame.delay = if i + 1 == frames.len() {
                delay.max(150)
            } else {
                delay
            };
            enc.write_frame(&frame)
                .map_err(|e| ViewerError::Gif(e.to_string()))?;
            prev = Some(rgba);
        }
    }
    Ok(out)
}

/// The part of `now` that differs from `before` (both `w × h` RGBA) as a frame over the
/// previous one: the bounding box of the change, unchanged pixels transparent, so most of
/// each frame compresses to runs of one index.
fn changed_part(before: &[u8], now: &[u8], w: u32, h: u32) -> ::gif::Frame<'static> {
    let (w, h) = (w as usize, h as usize);
    let (mut x0, mut y0, mut x1, mut y1) = (w, h, 0, 0);
    for y in 0..h {
        for x in 0..w {
            let i = 4 * (y * w + x);
            if before[i..i + 4] != now[i..i + 4] {
                x0 = x0.min(x);
                x1 = x1.max(x + 1);
                y0 = y0.min(y);
                y1 = y1.max(y + 1);
            }
        }
    }
    if x1 <= x0 || y1 <= y0 {
        (x0, y0, x1, y1) = (0, 0, 1, 1);
    }
    let (sw, sh) = (x1 - x0, y1 - y0);
    let mut part = Vec::with_capacity(4 * sw * sh);
    for y in y0..y1 {
        for x in x0..x1 {
            let i = 4 * (y * w + x);
            if before[i..i + 4] == now[i..i + 4] {
                part.extend_from_slice(&[0, 0, 0, 0]);
            } else {
                part.extend_from_slice(&[now[i], now[i + 1], now[i + 2], 255]);
            }
        }
    }
    let mut f = ::gif::Frame::from_rgba_speed(sw as u16, sh as u16, &mut part, 10);
    f.left = x0 as u16;
    f.top = y0 as u16;
    f
}

/// Stroke `poses[..upto]` on the panels of their floors.
fn polyline(
    pm: &mut Pixmap,
    lay: &Layout,
    poses: &[[Real; 4]],
    upto: usize,
    p: &Paint,
    width: f32,
) {
    for f in 0..lay.floors.len() {
        let mut pb = PathBuilder::new();
        let mut pen = false;
        for q in poses.iter().take(upto) {
            if nearest(&lay.floors, q[3]) != f {
                pen = false;
                continue;
            }
            let (x, y) = lay.px(f, q[0], q[1]);
            if pen {
                pb.line_to(x, y);
            } else {
                pb.move_to(x, y);
                pen = true;
            }
        }
        if let Some(path) = pb.finish() {
            pm.stroke_path(&path, p, &stroke(width), Transform::identity(), None);
        }
    }
}

fn draw_frame(
    pm: &mut Pixmap,
    lay: &Layout,
    input: &ViewerInput,
    poses: &[Vec<[Real; 4]>],
    colours: &[[u8; 3]],
    t: usize,
    steps: usize,
) {
    let sc = &input.scene;
    for (k, traj) in poses.iter().enumerate() {
        polyline(pm, lay, traj, t + 1, &paint(colours[k], 0.9), 2.0);
    }
    for (k, traj) in poses.iter().enumerate() {
        let Some(q) = traj.get(t.min(traj.len().saturating_sub(1))) else {
            continue;
        };
        for (f, alpha) in lay.panels_of(q[3]) {
            let fill = paint(colours[k], 0.75 * alpha);
            let edge = paint([40, 40, 40], alpha);
            match sc.robots[k].footprint {
                SceneFootprint::Circle { radius } => circle(
                    pm,
                    lay.px(f, q[0], q[1]),
                    radius * lay.scale,
                    Some(&fill),
                    Some((&edge, &stroke(1.0))),
                ),
                SceneFootprint::Rect {
                    length,
                    width,
                    rear,
                } => {
                    let (s, c) = q[2].sin_cos();
                    let (a, b) = (-rear * length, (1.0 - rear) * length);
                    let hw = 0.5 * width;
                    let mut pb = PathBuilder::new();
                    for (i, (u, v)) in [(a, -hw), (b, -hw), (b, hw), (a, hw)].iter().enumerate() {
                        let (x, y) = lay.px(f, q[0] + u * c - v * s, q[1] + u * s + v * c);
                        if i == 0 {
                            pb.move_to(x, y);
                        } else {
                            pb.line_to(x, y);
                        }
                    }
                    pb.close();
                    if let Some(path) = pb.finish() {
                        pm.fill_path(&path, &fill, FillRule::Winding, Transform::identity(), None);
                        pm.stroke_path(&path, &edge, &stroke(1.0), Transform::identity(), None);
                    }
                }
            }
        }
    }
    // contacts seen so far (execution contacts when executed, else the plan's)
    let red = paint([224, 0, 0], 1.0);
    let ring = stroke(2.5);
    let mark = |pm: &mut Pixmap, f: usize, x: Real, y: Real| {
        circle(pm, lay.px(f, x, y), 7.0, None, Some((&red, &ring)));
    };
    match &input.execution {
        Some(x) => {
            for c in x.contacts.iter().filter(|c| c.first_step <= t) {
                let z = sc
                    .robots
                    .iter()
                    .position(|r| r.name == c.a)
                    .and_then(|k| x.poses[k].get(c.first_step))
                    .map_or(0.0, |p| p[3]);
                mark(pm, nearest(&lay.floors, z), c.position[0], c.position[1]);
            }
        }
        None => {
            for c in input.contacts.iter().filter(|c| c.first_step <= t) {
                if let Some(k) = sc.robots.iter().position(|r| r.name == c.a)
                    && let Some(p) = sc.poses[k].get(c.first_step)
                {
                    mark(pm, nearest(&lay.floors, p[3]), p[0], p[1]);
                }
            }
        }
    }
    // progress bar along the bottom
    let frac = if steps > 1 {
        t as f32 / (steps - 1) as f32
    } else {
        1.0
    };
    if let Some(rect) = tiny_skia::Rect::from_xywh(
        0.0,
        lay.panel_h + 2.0,
        (pm.width() as f32 * frac).max(1.0),
        5.0,
    ) {
        pm.fill_rect(
            rect,
            &paint([60, 90, 160], 1.0),
            Transform::identity(),
            None,
        );
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hsl_and_hex_colours_parse() {
        assert_eq!(parse_colour("#ff8000"), [255, 128, 0]);
        assert_eq!(parse_colour("hsl(0, 100%, 50%)"), [255, 0, 0]);
        assert_eq!(parse_colour("hsl(120, 100%, 50%)"), [0, 255, 0]);
        assert_eq!(parse_colour("hsl(240, 100%, 50%)"), [0, 0, 255]);
        assert_eq!(parse_colour("nonsense"), [128, 128, 128]);
    }
}
