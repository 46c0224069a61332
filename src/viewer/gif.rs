//! The animation as an animated GIF (`world --gif FILE`): the executed poses when an
//! execution ran, else the planned ones.
//!
//! Each frame has a header with the floor names and the time stamp, the floors side by
//! side (as on the page), a time bar and a legend of the robots' names; small teams also
//! carry each robot's name next to it. tiny-skia rasterises the frames, text comes from a
//! built-in 5 × 7 pixel font, and every frame is mapped onto one fixed palette (the picture's
//! own colours, the robots' colours over the floor at a few opacities, a grey ramp and a
//! colour cube) so a colour keeps its palette entry from frame to frame; the `gif` crate
//! encodes each frame as the part that changed.

use std::collections::HashMap;

use tiny_skia::{
    Color, FillRule, LineCap, LineJoin, Paint, PathBuilder, Pixmap, Stroke, StrokeDash, Transform,
};

use super::ViewerError;
use super::input::ViewerInput;
use super::scene::{SceneFootprint, floors_at, nearest_floor};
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

// ---- the picture's own colours (each has its own palette entry) ----------------------
const WHITE: [u8; 3] = [255, 255, 255];
const FLOOR: [u8; 3] = [251, 251, 248];
const FRAME: [u8; 3] = [204, 204, 204];
const OBSTACLE: [u8; 3] = [154, 154, 154];
const OBSTACLE_EDGE: [u8; 3] = [85, 85, 85];
const ZONE: [u8; 3] = [246, 231, 168];
const ZONE_EDGE: [u8; 3] = [201, 162, 39];
const EDGE: [u8; 3] = [40, 40, 40];
const INK: [u8; 3] = [34, 34, 34];
const MUTED: [u8; 3] = [96, 96, 96];
const CONTACT: [u8; 3] = [224, 0, 0];
/// The time bar's filled part.
pub const BAR: [u8; 3] = [60, 90, 160];
/// The time bar's track.
pub const TRACK: [u8; 3] = [222, 226, 236];
const FIXED: [[u8; 3]; 13] = [
    WHITE,
    FLOOR,
    FRAME,
    OBSTACLE,
    OBSTACLE_EDGE,
    ZONE,
    ZONE_EDGE,
    EDGE,
    INK,
    MUTED,
    CONTACT,
    BAR,
    TRACK,
];

/// Header above the panels (px): floor names and the time stamp.
const HEADER: u32 = 14;
/// Between two floors' panels (px).
const GAP: u32 = 6;
/// Time bar below the panels: offset and height (px).
const BAR_TOP: u32 = 3;
const BAR_H: u32 = 4;
/// One legend row (px).
const ROW: u32 = 11;
/// Legend rows at most.
const MAX_ROWS: u32 = 6;
/// Teams up to this size carry names next to the robots.
const NAMED_TEAM: usize = 12;
/// The tallest GIF the memory estimate allows (px).
const MAX_HEIGHT: u32 = 4104;
/// The palette index left transparent (unchanged pixels of a frame).
const TRANSPARENT: u8 = 255;

// ---- text: a 5 × 7 pixel font ----------------------------------------------------------

/// Glyphs of printable ASCII (`' '` … `'~'`): seven rows, bit 4 the leftmost column.
#[rustfmt::skip]
const GLYPHS: [[u8; 7]; 95] = [
    [0b00000, 0b00000, 0b00000, 0b00000, 0b00000, 0b00000, 0b00000], // space
    [0b00100, 0b00100, 0b00100, 0b00100, 0b00100, 0b00000, 0b00100], // !
    [0b01010, 0b01010, 0b01010, 0b00000, 0b00000, 0b00000, 0b00000], // "
    [0b01010, 0b01010, 0b11111, 0b01010, 0b11111, 0b01010, 0b01010], // #
    [0b00100, 0b01111, 0b10100, 0b01110, 0b00101, 0b11110, 0b00100], // $
    [0b11000, 0b11001, 0b00010, 0b00100, 0b01000, 0b10011, 0b00011], // %
    [0b01100, 0b10010, 0b10100, 0b01000, 0b10101, 0b10010, 0b01101], // &
    [0b00100, 0b00100, 0b01000, 0b00000, 0b00000, 0b00000, 0b00000], // '
    [0b00010, 0b00100, 0b01000, 0b01000, 0b01000, 0b00100, 0b00010], // (
    [0b01000, 0b00100, 0b00010, 0b00010, 0b00010, 0b00100, 0b01000], // )
    [0b00000, 0b00100, 0b10101, 0b01110, 0b10101, 0b00100, 0b00000], // *
    [0b00000, 0b00100, 0b00100, 0b11111, 0b00100, 0b00100, 0b00000], // +
    [0b00000, 0b00000, 0b00000, 0b00000, 0b01100, 0b00100, 0b01000], // ,
    [0b00000, 0b00000, 0b00000, 0b11111, 0b00000, 0b00000, 0b00000], // -
    [0b00000, 0b00000, 0b00000, 0b00000, 0b00000, 0b01100, 0b01100], // .
    [0b00000, 0b00001, 0b00010, 0b00100, 0b01000, 0b10000, 0b00000], // /
    [0b01110, 0b10001, 0b10011, 0b10101, 0b11001, 0b10001, 0b01110], // 0
    [0b00100, 0b01100, 0b00100, 0b00100, 0b00100, 0b00100, 0b01110], // 1
    [0b01110, 0b10001, 0b00001, 0b00010, 0b00100, 0b01000, 0b11111], // 2
    [0b11111, 0b00010, 0b00100, 0b00010, 0b00001, 0b10001, 0b01110], // 3
    [0b00010, 0b00110, 0b01010, 0b10010, 0b11111, 0b00010, 0b00010], // 4
    [0b11111, 0b10000, 0b11110, 0b00001, 0b00001, 0b10001, 0b01110], // 5
    [0b00110, 0b01000, 0b10000, 0b11110, 0b10001, 0b10001, 0b01110], // 6
    [0b11111, 0b00001, 0b00010, 0b00100, 0b01000, 0b01000, 0b01000], // 7
    [0b01110, 0b10001, 0b10001, 0b01110, 0b10001, 0b10001, 0b01110], // 8
    [0b01110, 0b10001, 0b10001, 0b01111, 0b00001, 0b00010, 0b01100], // 9
    [0b00000, 0b01100, 0b01100, 0b00000, 0b01100, 0b01100, 0b00000], // :
    [0b00000, 0b01100, 0b01100, 0b00000, 0b01100, 0b00100, 0b01000], // ;
    [0b00010, 0b00100, 0b01000, 0b10000, 0b01000, 0b00100, 0b00010], // <
    [0b00000, 0b00000, 0b11111, 0b00000, 0b11111, 0b00000, 0b00000], // =
    [0b01000, 0b00100, 0b00010, 0b00001, 0b00010, 0b00100, 0b01000], // >
    [0b01110, 0b10001, 0b00001, 0b00010, 0b00100, 0b00000, 0b00100], // ?
    [0b01110, 0b10001, 0b00001, 0b01101, 0b10101, 0b10101, 0b01110], // @
    [0b01110, 0b10001, 0b10001, 0b10001, 0b11111, 0b10001, 0b10001], // A
    [0b11110, 0b10001, 0b10001, 0b11110, 0b10001, 0b10001, 0b11110], // B
    [0b01110, 0b10001, 0b10000, 0b10000, 0b10000, 0b10001, 0b01110], // C
    [0b11100, 0b10010, 0b10001, 0b10001, 0b10001, 0b10010, 0b11100], // D
    [0b11111, 0b10000, 0b10000, 0b11110, 0b10000, 0b10000, 0b11111], // E
    [0b11111, 0b10000, 0b10000, 0b11110, 0b10000, 0b10000, 0b10000], // F
    [0b01110, 0b10001, 0b10000, 0b10111, 0b10001, 0b10001, 0b01111], // G
    [0b10001, 0b10001, 0b10001, 0b11111, 0b10001, 0b10001, 0b10001], // H
    [0b01110, 0b00100, 0b00100, 0b00100, 0b00100, 0b00100, 0b01110], // I
    [0b00111, 0b00010, 0b00010, 0b00010, 0b00010, 0b10010, 0b01100], // J
    [0b10001, 0b10010, 0b10100, 0b11000, 0b10100, 0b10010, 0b10001], // K
    [0b10000, 0b10000, 0b10000, 0b10000, 0b10000, 0b10000, 0b11111], // L
    [0b10001, 0b11011, 0b10101, 0b10101, 0b10001, 0b10001, 0b10001], // M
    [0b10001, 0b10001, 0b11001, 0b10101, 0b10011, 0b10001, 0b10001], // N
    [0b01110, 0b10001, 0b10001, 0b10001, 0b10001, 0b10001, 0b01110], // O
    [0b11110, 0b10001, 0b10001, 0b11110, 0b10000, 0b10000, 0b10000], // P
    [0b01110, 0b10001, 0b10001, 0b10001, 0b10101, 0b10010, 0b01101], // Q
    [0b11110, 0b10001, 0b10001, 0b11110, 0b10100, 0b10010, 0b10001], // R
    [0b01111, 0b10000, 0b10000, 0b01110, 0b00001, 0b00001, 0b11110], // S
    [0b11111, 0b00100, 0b00100, 0b00100, 0b00100, 0b00100, 0b00100], // T
    [0b10001, 0b10001, 0b10001, 0b10001, 0b10001, 0b10001, 0b01110], // U
    [0b10001, 0b10001, 0b10001, 0b10001, 0b10001, 0b01010, 0b00100], // V
    [0b10001, 0b10001, 0b10001, 0b10101, 0b10101, 0b10101, 0b01010], // W
    [0b10001, 0b10001, 0b01010, 0b00100, 0b01010, 0b10001, 0b10001], // X
    [0b10001, 0b10001, 0b10001, 0b01010, 0b00100, 0b00100, 0b00100], // Y
    [0b11111, 0b00001, 0b00010, 0b00100, 0b01000, 0b10000, 0b11111], // Z
    [0b01110, 0b01000, 0b01000, 0b01000, 0b01000, 0b01000, 0b01110], // [
    [0b00000, 0b10000, 0b01000, 0b00100, 0b00010, 0b00001, 0b00000], // \
    [0b01110, 0b00010, 0b00010, 0b00010, 0b00010, 0b00010, 0b01110], // ]
    [0b00100, 0b01010, 0b10001, 0b00000, 0b00000, 0b00000, 0b00000], // ^
    [0b00000, 0b00000, 0b00000, 0b00000, 0b00000, 0b00000, 0b11111], // _
    [0b01000, 0b00100, 0b00010, 0b00000, 0b00000, 0b00000, 0b00000], // `
    [0b00000, 0b00000, 0b01110, 0b00001, 0b01111, 0b10001, 0b01111], // a
    [0b10000, 0b10000, 0b10110, 0b11001, 0b10001, 0b10001, 0b11110], // b
    [0b00000, 0b00000, 0b01110, 0b10000, 0b10000, 0b10001, 0b01110], // c
    [0b00001, 0b00001, 0b01101, 0b10011, 0b10001, 0b10001, 0b01111], // d
    [0b00000, 0b00000, 0b01110, 0b10001, 0b11111, 0b10000, 0b01110], // e
    [0b00110, 0b01001, 0b01000, 0b11100, 0b01000, 0b01000, 0b01000], // f
    [0b00000, 0b01111, 0b10001, 0b10001, 0b01111, 0b00001, 0b01110], // g
    [0b10000, 0b10000, 0b10110, 0b11001, 0b10001, 0b10001, 0b10001], // h
    [0b00100, 0b00000, 0b01100, 0b00100, 0b00100, 0b00100, 0b01110], // i
    [0b00010, 0b00000, 0b00110, 0b00010, 0b00010, 0b10010, 0b01100], // j
    [0b10000, 0b10000, 0b10010, 0b10100, 0b11000, 0b10100, 0b10010], // k
    [0b01100, 0b00100, 0b00100, 0b00100, 0b00100, 0b00100, 0b01110], // l
    [0b00000, 0b00000, 0b11010, 0b10101, 0b10101, 0b10001, 0b10001], // m
    [0b00000, 0b00000, 0b10110, 0b11001, 0b10001, 0b10001, 0b10001], // n
    [0b00000, 0b00000, 0b01110, 0b10001, 0b10001, 0b10001, 0b01110], // o
    [0b00000, 0b00000, 0b11110, 0b10001, 0b11110, 0b10000, 0b10000], // p
    [0b00000, 0b00000, 0b01101, 0b10011, 0b01111, 0b00001, 0b00001], // q
    [0b00000, 0b00000, 0b10110, 0b11001, 0b10000, 0b10000, 0b10000], // r
    [0b00000, 0b00000, 0b01110, 0b10000, 0b01110, 0b00001, 0b11110], // s
    [0b01000, 0b01000, 0b11100, 0b01000, 0b01000, 0b01001, 0b00110], // t
    [0b00000, 0b00000, 0b10001, 0b10001, 0b10001, 0b10011, 0b01101], // u
    [0b00000, 0b00000, 0b10001, 0b10001, 0b10001, 0b01010, 0b00100], // v
    [0b00000, 0b00000, 0b10001, 0b10001, 0b10101, 0b10101, 0b01010], // w
    [0b00000, 0b00000, 0b10001, 0b01010, 0b00100, 0b01010, 0b10001], // x
    [0b00000, 0b00000, 0b10001, 0b10001, 0b01111, 0b00001, 0b01110], // y
    [0b00000, 0b00000, 0b11111, 0b00010, 0b00100, 0b01000, 0b11111], // z
    [0b00010, 0b00100, 0b00100, 0b01000, 0b00100, 0b00100, 0b00010], // {
    [0b00100, 0b00100, 0b00100, 0b00100, 0b00100, 0b00100, 0b00100], // |
    [0b01000, 0b00100, 0b00100, 0b00010, 0b00100, 0b00100, 0b01000], // }
    [0b00000, 0b00000, 0b01000, 0b10101, 0b00010, 0b00000, 0b00000], // ~
];
#[rustfmt::skip]
const TIMES: [u8; 7] = [0b00000, 0b10001, 0b01010, 0b00100, 0b01010, 0b10001, 0b00000];
#[rustfmt::skip]
const MIDDOT: [u8; 7] = [0b00000, 0b00000, 0b00000, 0b01100, 0b01100, 0b00000, 0b00000];
/// Advance of one character (px).
const ADVANCE: i32 = 6;
/// Height of a line of text (px).
const GLYPH_H: i32 = 7;

fn glyph(c: char) -> &'static [u8; 7] {
    match c {
        ' '..='~' => &GLYPHS[c as usize - 32],
        '×' => &TIMES,
        '·' => &MIDDOT,
        _ => &GLYPHS['?' as usize - 32],
    }
}

/// Width of `s` in the pixel font (px).
fn text_width(s: &str) -> i32 {
    (s.chars().count() as i32 * ADVANCE - 1).max(0)
}

fn put(pm: &mut Pixmap, x: i32, y: i32, rgb: [u8; 3]) {
    let (w, h) = (pm.width() as i32, pm.height() as i32);
    if (0..w).contains(&x) && (0..h).contains(&y) {
        let i = 4 * (y * w + x) as usize;
        pm.data_mut()[i..i + 4].copy_from_slice(&[rgb[0], rgb[1], rgb[2], 255]);
    }
}

/// Write `s` with its top-left corner at `(x, y)`; with a `halo`, every lit pixel gets a
/// ring of that colour first so the text reads over anything.
fn draw_text(pm: &mut Pixmap, x: i32, y: i32, s: &str, rgb: [u8; 3], halo: Option<[u8; 3]>) {
    let lit = |f: &mut dyn FnMut(i32, i32)| {
        for (i, c) in s.chars().enumerate() {
            let g = glyph(c);
            for (row, bits) in g.iter().enumerate() {
                for col in 0..5 {
                    if bits & (0b10000 >> col) != 0 {
                        f(x + i as i32 * ADVANCE + col, y + row as i32);
                    }
                }
            }
        }
    };
    if let Some(h) = halo {
        lit(&mut |px, py| {
            for (dx, dy) in [
                (-1, -1),
                (0, -1),
                (1, -1),
                (-1, 0),
                (1, 0),
                (-1, 1),
                (0, 1),
                (1, 1),
            ] {
                put(pm, px + dx, py + dy, h);
            }
        });
    }
    lit(&mut |px, py| put(pm, px, py, rgb));
}

// ---- the fixed palette ---------------------------------------------------------------------

/// One palette for every frame, and the nearest entry of each colour met so far.
struct Palette {
    rgb: Vec<[u8; 3]>,
    nearest: HashMap<[u8; 3], u8>,
}

impl Palette {
    /// The picture's colours, each robot colour over the floor at a few opacities, a grey
    /// ramp, and a colour cube in what is left of the 255 entries (the last one is the
    /// transparent index).
    fn new(robots: &[[u8; 3]]) -> Palette {
        let mut rgb: Vec<[u8; 3]> = FIXED.to_vec();
        let push = |rgb: &mut Vec<[u8; 3]>, c: [u8; 3]| {
            if rgb.len() < TRANSPARENT as usize && !rgb.contains(&c) {
                rgb.push(c);
            }
        };
        for i in 1..=10 {
            let v = (20 + 23 * i) as u8;
            push(&mut rgb, [v, v, v]);
        }
        let free = TRANSPARENT as usize - rgb.len() - 27;
        let levels = (free / robots.len().max(1)).clamp(1, 6);
        for &c in robots {
            for &a in [1.0, 0.75, 0.9, 0.25, 0.5, 0.12].iter().take(levels) {
                push(&mut rgb, blend(c, FLOOR, a));
            }
        }
        let mut cube = 2;
        while (cube + 1usize).pow(3) <= TRANSPARENT as usize - rgb.len() && cube < 6 {
            cube += 1;
        }
        for r in 0..cube {
            for g in 0..cube {
                for b in 0..cube {
                    let v = |i: usize| (i * 255 / (cube - 1)) as u8;
                    push(&mut rgb, [v(r), v(g), v(b)]);
                }
            }
        }
        Palette {
            rgb,
            nearest: HashMap::new(),
        }
    }

    /// Palette index of the entry nearest to `c`.
    fn index(&mut self, c: [u8; 3]) -> u8 {
        if let Some(&i) = self.nearest.get(&c) {
            return i;
        }
        let d = |p: &[u8; 3]| {
            let e = |k: usize| i32::from(p[k]) - i32::from(c[k]);
            2 * e(0) * e(0) + 4 * e(1) * e(1) + 3 * e(2) * e(2)
        };
        let i = (0..self.rgb.len())
            .min_by_key(|&i| d(&self.rgb[i]))
            .unwrap_or(0) as u8;
        self.nearest.insert(c, i);
        i
    }

    /// The palette as the encoder wants it: 256 RGB triples.
    fn bytes(&self) -> Vec<u8> {
        let mut out: Vec<u8> = self.rgb.iter().flatten().copied().collect();
        out.resize(256 * 3, 0);
        out
    }
}

fn blend(c: [u8; 3], under: [u8; 3], a: f32) -> [u8; 3] {
    let m = |k: usize| (a * f32::from(c[k]) + (1.0 - a) * f32::from(under[k])).round() as u8;
    [m(0), m(1), m(2)]
}

// ---- layout and drawing ------------------------------------------------------------------

struct Layout {
    x0: Real,
    y1: Real,
    scale: f32,
    panel_w: f32,
    panel_h: f32,
    floors: Vec<Real>,
}

impl Layout {
    /// Left edge of panel `panel` (px).
    fn left(&self, panel: usize) -> f32 {
        panel as f32 * (self.panel_w + GAP as f32)
    }

    fn px(&self, panel: usize, x: Real, y: Real) -> (f32, f32) {
        (
            self.left(panel) + (x - self.x0) * self.scale,
            HEADER as f32 + (self.y1 - y) * self.scale,
        )
    }

    /// Top of the time bar (px).
    fn bar_top(&self) -> u32 {
        HEADER + self.panel_h as u32 + BAR_TOP
    }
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

/// A solid rectangle of whole pixels (no anti-aliasing, so its colour stays exact).
fn block(pm: &mut Pixmap, x: u32, y: u32, w: u32, h: u32, rgb: [u8; 3]) {
    for yy in y..(y + h).min(pm.height()) {
        for xx in x..(x + w).min(pm.width()) {
            put(pm, xx as i32, yy as i32, rgb);
        }
    }
}

/// The legend's rows: `(x, row, robot)` for each entry that fits in [`MAX_ROWS`] rows,
/// and how many robots were left out.
fn legend_rows(names: &[&str], width: u32) -> (Vec<(i32, u32, usize)>, usize) {
    let mut out = Vec::new();
    let (mut x, mut row) = (4, 0);
    for (k, name) in names.iter().enumerate() {
        let w = 11 + text_width(name) + 12;
        if x > 4 && x + w > width as i32 {
            x = 4;
            row += 1;
        }
        if row >= MAX_ROWS {
            return (out, names.len() - k);
        }
        out.push((x, row, k));
        x += w;
    }
    (out, 0)
}

/// The floor titles, the panels with what does not move, the time bar's track and the
/// legend.
fn draw_base(base: &mut Pixmap, lay: &Layout, input: &ViewerInput, colours: &[[u8; 3]]) {
    let sc = &input.scene;
    let [bx0, _, _, by1] = sc.bounds;
    base.fill(Color::from_rgba8(255, 255, 255, 255));
    let multi = lay.floors.len() > 1;
    for f in 0..lay.floors.len() {
        let (l, t) = lay.px(f, bx0, by1);
        let title = if multi {
            format!("floor z = {} m", lay.floors[f])
        } else {
            input.meta.world.clone()
        };
        draw_text(base, l as i32 + 2, 4, &title, INK, None);
        if let Some(rect) = tiny_skia::Rect::from_xywh(l, t, lay.panel_w, lay.panel_h) {
            base.fill_rect(rect, &paint(FLOOR, 1.0), Transform::identity(), None);
            let edge =
                tiny_skia::Rect::from_xywh(l + 0.5, t + 0.5, lay.panel_w - 1.0, lay.panel_h - 1.0);
            if let Some(e) = edge {
                base.stroke_path(
                    &PathBuilder::from_rect(e),
                    &paint(FRAME, 1.0),
                    &stroke(1.0),
                    Transform::identity(),
                    None,
                );
            }
        }
        for z in &sc.elevators {
            let (a, b) = lay.px(f, z.x_min, z.y_max);
            let (c, d) = lay.px(f, z.x_max, z.y_min);
            if let Some(rect) = tiny_skia::Rect::from_ltrb(a, b, c, d) {
                base.fill_rect(rect, &paint(ZONE, 1.0), Transform::identity(), None);
                base.stroke_path(
                    &PathBuilder::from_rect(rect),
                    &paint(ZONE_EDGE, 1.0),
                    &stroke(1.0),
                    Transform::identity(),
                    None,
                );
            }
        }
        for o in &sc.obstacles {
            if nearest_floor(&lay.floors, o.z) != f {
                continue;
            }
            circle(
                base,
                lay.px(f, o.x, o.y),
                o.radius * lay.scale,
                Some(&paint(OBSTACLE, 1.0)),
                Some((&paint(OBSTACLE_EDGE, 1.0), &stroke(1.0))),
            );
        }
    }
    // goals and the faint planned paths
    for (k, r) in sc.robots.iter().enumerate() {
        let last_z = sc.poses[k].last().map_or(0.0, |p| p[3]);
        if let Some(g) = r.goal {
            let f = nearest_floor(&lay.floors, if r.goal_has_floor { g[2] } else { last_z });
            let mut s = stroke(1.5);
            s.dash = StrokeDash::new(vec![4.0, 3.0], 0.0);
            circle(
                base,
                lay.px(f, g[0], g[1]),
                sc.goal_tolerance * lay.scale,
                None,
                Some((&paint(colours[k], 1.0), &s)),
            );
        }
        polyline(
            base,
            lay,
            &sc.poses[k],
            sc.poses[k].len(),
            &paint(colours[k], 0.25),
            1.0,
        );
    }
    let bar = lay.bar_top();
    block(base, 0, bar, base.width(), BAR_H, TRACK);
    let names: Vec<&str> = sc.robots.iter().map(|r| r.name.as_str()).collect();
    let (rows, left_out) = legend_rows(&names, base.width());
    let top = (bar + BAR_H + 4) as i32;
    let mut end = (4, 0);
    for &(x, row, k) in &rows {
        let y = top + (row * ROW) as i32;
        block(base, x as u32, y as u32, 8, 7, colours[k]);
        draw_text(base, x + 11, y, names[k], INK, None);
        end = (x + 11 + text_width(names[k]) + 12, row);
    }
    if left_out > 0 {
        let y = top + (end.1 * ROW) as i32;
        draw_text(base, end.0, y, &format!("+{left_out} more"), MUTED, None);
    }
}

/// Height of the legend under the time bar (px).
fn legend_height(input: &ViewerInput, width: u32) -> u32 {
    let names: Vec<&str> = input.scene.robots.iter().map(|r| r.name.as_str()).collect();
    let (rows, _) = legend_rows(&names, width);
    let n = rows.last().map_or(0, |r| r.1 + 1);
    4 + n * ROW + 2
}

/// The GIF of `input`'s animation.
pub fn render_gif(input: &ViewerInput, opts: &GifOptions) -> Result<Vec<u8>, ViewerError> {
    render_gif_with_progress(input, opts, &|_, _| {})
}

/// [`render_gif`], calling `progress(done, total)` before the first frame and after each
/// encoded frame (for a progress bar).
pub fn render_gif_with_progress(
    input: &ViewerInput,
    opts: &GifOptions,
    progress: &dyn Fn(usize, usize),
) -> Result<Vec<u8>, ViewerError> {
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
    let panel_w = (width.saturating_sub(GAP * (nf - 1)) / nf).max(16) as f32;
    let width = panel_w as u32 * nf + GAP * (nf - 1);
    let below = BAR_TOP + BAR_H + legend_height(input, width);
    let panel_h = ((h_m * panel_w / w_m).ceil() as u32).clamp(16, MAX_HEIGHT - HEADER - below);
    // a world taller than the image allows is drawn smaller, centred in its panel
    let scale = (panel_w / w_m).min(panel_h as f32 / h_m);
    let lay = Layout {
        x0: bx0 - 0.5 * (panel_w / scale - w_m),
        y1: by1,
        scale,
        panel_w,
        panel_h: panel_h as f32,
        floors,
    };
    let height = HEADER + panel_h + below;
    let mut base = Pixmap::new(width, height)
        .ok_or_else(|| ViewerError::Gif("image size out of range".into()))?;
    let colours: Vec<[u8; 3]> = sc.robots.iter().map(|r| parse_colour(&r.colour)).collect();
    draw_base(&mut base, &lay, input, &colours);
    let mut palette = Palette::new(&colours);
    let stride = steps.div_ceil(opts.max_frames.max(1)).max(1);
    let delay = ((stride as f32 * sc.dt * 100.0 / opts.speedup.max(0.01)).round() as u16).max(2);
    let mut out = Vec::new();
    {
        let mut enc = ::gif::Encoder::new(&mut out, width as u16, height as u16, &palette.bytes())
            .map_err(|e| ViewerError::Gif(e.to_string()))?;
        enc.set_repeat(::gif::Repeat::Infinite)
            .map_err(|e| ViewerError::Gif(e.to_string()))?;
        let mut frames: Vec<usize> = (0..steps).step_by(stride).collect();
        if frames.last() != Some(&(steps - 1)) {
            frames.push(steps - 1);
        }
        let mut prev: Option<Vec<u8>> = None;
        progress(0, frames.len());
        for (i, &t) in frames.iter().enumerate() {
            let mut pm = base.clone();
            draw_frame(&mut pm, &lay, input, poses, &colours, t, steps);
            let rgba = pm.take();
            let mut frame = changed_part(prev.as_deref(), &rgba, width, height, &mut palette);
            frame.dispose = ::gif::DisposalMethod::Keep;
            frame.delay = if i + 1 == frames.len() {
                delay.max(150)
            } else {
                delay
            };
            enc.write_frame(&frame)
                .map_err(|e| ViewerError::Gif(e.to_string()))?;
            prev = Some(rgba);
            progress(i + 1, frames.len());
        }
    }
    Ok(out)
}

/// The part of `now` that differs from `before` (both `w × h` RGBA; all of it for the
/// first frame) as palette indices over the previous frame: the bounding box of the
/// change, unchanged pixels transparent, so most of each frame compresses to runs of one
/// index.
fn changed_part(
    before: Option<&[u8]>,
    now: &[u8],
    w: u32,
    h: u32,
    palette: &mut Palette,
) -> ::gif::Frame<'static> {
    let (w, h) = (w as usize, h as usize);
    let same = |i: usize| before.is_some_and(|b| b[i..i + 4] == now[i..i + 4]);
    let (mut x0, mut y0, mut x1, mut y1) = (w, h, 0, 0);
    for y in 0..h {
        for x in 0..w {
            if !same(4 * (y * w + x)) {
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
    let mut part = Vec::with_capacity(sw * sh);
    for y in y0..y1 {
        for x in x0..x1 {
            let i = 4 * (y * w + x);
            part.push(if same(i) {
                TRANSPARENT
            } else {
                palette.index([now[i], now[i + 1], now[i + 2]])
            });
        }
    }
    ::gif::Frame {
        left: x0 as u16,
        top: y0 as u16,
        width: sw as u16,
        height: sh as u16,
        buffer: part.into(),
        transparent: before.is_some().then_some(TRANSPARENT),
        ..::gif::Frame::default()
    }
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
            if nearest_floor(&lay.floors, q[3]) != f {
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
    let mut names = Vec::new();
    for (k, traj) in poses.iter().enumerate() {
        let Some(q) = traj.get(t.min(traj.len().saturating_sub(1))) else {
            continue;
        };
        let on = floors_at(&lay.floors, q[3]);
        let alpha = if on.between { 0.5 } else { 1.0 };
        for f in on.iter() {
            let fill = paint(colours[k], 0.75 * alpha);
            let edge = paint(EDGE, alpha);
            let mut line = stroke(1.0);
            if on.between {
                line.dash = StrokeDash::new(vec![3.0, 2.0], 0.0);
            }
            let r = &sc.robots[k];
            // where the name goes: centred above the body
            let (mut cx, mut top) = lay.px(f, q[0], q[1]);
            match r.footprint {
                SceneFootprint::Circle { radius } => {
                    circle(
                        pm,
                        (cx, top),
                        radius * lay.scale,
                        Some(&fill),
                        Some((&edge, &line)),
                    );
                    top -= radius * lay.scale;
                }
                SceneFootprint::Rect {
                    length,
                    width,
                    rear,
                } => {
                    let (s, c) = q[2].sin_cos();
                    let (a, b) = (-rear * length, (1.0 - rear) * length);
                    let hw = 0.5 * width;
                    let mut pb = PathBuilder::new();
                    cx = 0.0;
                    for (i, (u, v)) in [(a, -hw), (b, -hw), (b, hw), (a, hw)].iter().enumerate() {
                        let (x, y) = lay.px(f, q[0] + u * c - v * s, q[1] + u * s + v * c);
                        if i == 0 {
                            pb.move_to(x, y);
                        } else {
                            pb.line_to(x, y);
                        }
                        cx += 0.25 * x;
                        top = top.min(y);
                    }
                    pb.close();
                    if let Some(path) = pb.finish() {
                        pm.fill_path(&path, &fill, FillRule::Winding, Transform::identity(), None);
                        pm.stroke_path(&path, &edge, &line, Transform::identity(), None);
                    }
                }
            }
            if poses.len() <= NAMED_TEAM {
                let w = text_width(&r.name) as f32;
                names.push((cx - 0.5 * w, top - 3.0 - GLYPH_H as f32, k));
            }
        }
    }
    // names over every body, so no body hides one
    for (x, y, k) in names {
        draw_text(pm, x as i32, y as i32, &sc.robots[k].name, INK, Some(WHITE));
    }
    // contacts seen so far (execution contacts when executed, else the plan's)
    let red = paint(CONTACT, 1.0);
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
                mark(
                    pm,
                    nearest_floor(&lay.floors, z),
                    c.position[0],
                    c.position[1],
                );
            }
        }
        None => {
            for c in input.contacts.iter().filter(|c| c.first_step <= t) {
                if let Some(k) = sc.robots.iter().position(|r| r.name == c.a)
                    && let Some(p) = sc.poses[k].get(c.first_step)
                {
                    mark(pm, nearest_floor(&lay.floors, p[3]), p[0], p[1]);
                }
            }
        }
    }
    // the time stamp, right-aligned in the header, and the time bar
    let stamp = format!(
        "t = {:.2} s / {:.2} s",
        t as Real * sc.dt,
        (steps - 1) as Real * sc.dt
    );
    let x = pm.width() as i32 - 4 - text_width(&stamp);
    draw_text(pm, x, 4, &stamp, INK, None);
    let frac = if steps > 1 {
        t as f32 / (steps - 1) as f32
    } else {
        1.0
    };
    let filled = ((pm.width() as f32 * frac).round() as u32).max(1);
    block(pm, 0, lay.bar_top(), filled, BAR_H, BAR);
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
