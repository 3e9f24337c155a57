//! A small RGB canvas for the release figures: pixels, rectangles, thick
//! lines, bitmap text (horizontal and rotated a quarter turn), a z-buffered
//! triangle rasteriser with per-pixel shading, and deterministic PNG
//! encoding.
//!
//! Everything here is drawn in integer pixel coordinates with the origin at
//! the top left. Text uses the fixed-width X11 bitmap fonts that
//! `embedded-graphics` ships (ISO 8859-1, so `°`, `±` and `µ` print), so
//! figures need no system fonts and their bytes depend only on the data.

use crate::error::{Error, Result};
use embedded_graphics::mono_font::{iso_8859_1, MonoFont, MonoTextStyle};
use embedded_graphics::pixelcolor::Rgb888;
use embedded_graphics::prelude::{DrawTarget, OriginDimensions, Point, RgbColor, Size};
use embedded_graphics::text::{Baseline, Text};
use embedded_graphics::{Drawable, Pixel};
use std::path::Path;

/// An RGB colour.
pub type Rgb = [u8; 3];

/// White.
pub const WHITE: Rgb = [255, 255, 255];
/// Black.
pub const BLACK: Rgb = [0, 0, 0];
/// The grey of grid lines.
pub const GRID: Rgb = [225, 225, 225];
/// The grey of secondary text.
pub const DIM: Rgb = [90, 90, 90];

/// The text sizes the figures use.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FontSize {
    /// Tick labels and notes (8 x 13 pixels).
    Small,
    /// Axis labels and legends (9 x 15 pixels).
    Normal,
    /// Titles (10 x 20 pixels).
    Title,
}

impl FontSize {
    fn font(self) -> &'static MonoFont<'static> {
        match self {
            FontSize::Small => &iso_8859_1::FONT_8X13,
            FontSize::Normal => &iso_8859_1::FONT_9X15,
            FontSize::Title => &iso_8859_1::FONT_10X20,
        }
    }

    /// Width of `text` in pixels.
    pub fn width(self, text: &str) -> i32 {
        let f = self.font();
        let n = text.chars().count() as i32;
        n * (f.character_size.width + f.character_spacing) as i32
    }

    /// Height of a line in pixels.
    pub fn height(self) -> i32 {
        self.font().character_size.height as i32
    }
}

/// Where a text's anchor point is, horizontally.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum HAlign {
    /// The anchor is the text's left edge.
    Left,
    /// The anchor is the text's centre.
    Center,
    /// The anchor is the text's right edge.
    Right,
}

/// Where a text's anchor point is, vertically.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum VAlign {
    /// The anchor is the text's top.
    Top,
    /// The anchor is the text's middle.
    Middle,
    /// The anchor is the text's bottom.
    Bottom,
}

/// An RGB image under construction.
#[derive(Debug, Clone)]
pub struct Canvas {
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    px: Vec<Rgb>,
}

impl Canvas {
    /// A canvas filled with `bg`.
    pub fn new(width: u32, height: u32, bg: Rgb) -> Self {
        Canvas {
            width,
            height,
            px: vec![bg; width as usize * height as usize],
        }
    }

    /// Sets one pixel (ignored outside the canvas).
    pub fn set(&mut self, x: i32, y: i32, c: Rgb) {
        if x >= 0 && y >= 0 && (x as u32) < self.width && (y as u32) < self.height {
            self.px[y as usize * self.width as usize + x as usize] = c;
        }
    }

    /// The pixel at `(x, y)` (white outside the canvas).
    pub fn get(&self, x: i32, y: i32) -> Rgb {
        if x >= 0 && y >= 0 && (x as u32) < self.width && (y as u32) < self.height {
            self.px[y as usize * self.width as usize + x as usize]
        } else {
            WHITE
        }
    }

    /// Fills the rectangle with corners `(x0, y0)` and `(x1, y1)`, both included.
    pub fn fill_rect(&mut self, x0: i32, y0: i32, x1: i32, y1: i32, c: Rgb) {
        let (xa, xb) = (x0.min(x1), x0.max(x1));
        let (ya, yb) = (y0.min(y1), y0.max(y1));
        for y in ya..=yb {
            for x in xa..=xb {
                self.set(x, y, c);
            }
        }
    }

    /// The outline of a rectangle, one pixel wide.
    pub fn stroke_rect(&mut self, x0: i32, y0: i32, x1: i32, y1: i32, c: Rgb) {
        self.line(x0, y0, x1, y0, 1, c);
        self.line(x0, y1, x1, y1, 1, c);
        self.line(x0, y0, x0, y1, 1, c);
        self.line(x1, y0, x1, y1, 1, c);
    }

    /// A straight line `width` pixels thick (Bresenham with a square brush).
    pub fn line(&mut self, x0: i32, y0: i32, x1: i32, y1: i32, width: i32, c: Rgb) {
        let (dx, dy) = ((x1 - x0).abs(), -(y1 - y0).abs());
        let (sx, sy) = (if x0 < x1 { 1 } else { -1 }, if y0 < y1 { 1 } else { -1 });
        let (mut x, mut y, mut err) = (x0, y0, dx + dy);
        let w = width.max(1);
        let lo = -(w - 1) / 2;
        let hi = w / 2;
        loop {
            for oy in lo..=hi {
                for ox in lo..=hi {
                    self.set(x + ox, y + oy, c);
                }
            }
            if x == x1 && y == y1 {
                break;
            }
            let e2 = 2 * err;
            if e2 >= dy {
                err += dy;
                x += sx;
            }
            if e2 <= dx {
                err += dx;
                y += sy;
            }
        }
    }

    /// A dashed horizontal line.
    pub fn dashed_hline(&mut self, x0: i32, x1: i32, y: i32, c: Rgb) {
        for x in x0.min(x1)..=x0.max(x1) {
            if (x / 4) % 2 == 0 {
                self.set(x, y, c);
            }
        }
    }

    /// A filled disc of radius `r` centred at `(cx, cy)`.
    pub fn disc(&mut self, cx: i32, cy: i32, r: i32, c: Rgb) {
        for y in -r..=r {
            for x in -r..=r {
                if x * x + y * y <= r * r {
                    self.set(cx + x, cy + y, c);
                }
            }
        }
    }

    /// Writes `text` with its anchor at `(x, y)`.
    pub fn text(
        &mut self,
        x: i32,
        y: i32,
        text: &str,
        size: FontSize,
        align: (HAlign, VAlign),
        c: Rgb,
    ) {
        let (h, v) = align;
        let w = size.width(text);
        let ht = size.height();
        let left = match h {
            HAlign::Left => x,
            HAlign::Center => x - w / 2,
            HAlign::Right => x - w,
        };
        let top = match v {
            VAlign::Top => y,
            VAlign::Middle => y - ht / 2,
            VAlign::Bottom => y - ht,
        };
        let style = MonoTextStyle::new(size.font(), Rgb888::new(c[0], c[1], c[2]));
        let mut t = Target {
            canvas: self,
            rotate: None,
        };
        // Drawing into memory cannot fail (the error type is Infallible).
        let _ = Text::with_baseline(text, Point::new(left, top), style, Baseline::Top).draw(&mut t);
    }

    /// Writes `text` turned a quarter turn counter-clockwise (reading bottom
    /// to top), centred on `(x, y)`.
    pub fn text_vertical(&mut self, x: i32, y: i32, text: &str, size: FontSize, c: Rgb) {
        let w = size.width(text);
        let ht = size.height();
        // In the text's own frame (before rotation) its box is [0, w) x [0, ht);
        // a point (u, v) there lands at (x - ht/2 + v, y + w/2 - u).
        let style = MonoTextStyle::new(size.font(), Rgb888::new(c[0], c[1], c[2]));
        let mut t = Target {
            canvas: self,
            rotate: Some((x - ht / 2, y + w / 2)),
        };
        let _ = Text::with_baseline(text, Point::new(0, 0), style, Baseline::Top).draw(&mut t);
    }

    /// Shrinks the canvas by an integer `factor`, averaging each block
    /// (anti-aliasing for images rendered at a higher resolution).
    pub fn downsample(&self, factor: u32) -> Canvas {
        let f = factor.max(1);
        let (w, h) = (self.width / f, self.height / f);
        let mut out = Canvas::new(w, h, WHITE);
        for y in 0..h {
            for x in 0..w {
                let mut s = [0u32; 3];
                for dy in 0..f {
                    for dx in 0..f {
                        let p = self.get((x * f + dx) as i32, (y * f + dy) as i32);
                        for k in 0..3 {
                            s[k] += p[k] as u32;
                        }
                    }
                }
                let n = f * f;
                out.set(x as i32, y as i32, s.map(|v| ((v + n / 2) / n) as u8));
            }
        }
        out
    }

    /// Copies `src` with its top left corner at `(x, y)`.
    pub fn blit(&mut self, src: &Canvas, x: i32, y: i32) {
        for sy in 0..src.height as i32 {
            for sx in 0..src.width as i32 {
                self.set(x + sx, y + sy, src.get(sx, sy));
            }
        }
    }

    /// The raw RGB bytes, row by row.
    pub fn rgb_bytes(&self) -> Vec<u8> {
        self.px.iter().flatten().copied().collect()
    }

    /// PNG-encoded bytes (no timestamps or other metadata).
    pub fn png(&self) -> Result<Vec<u8>> {
        let mut out = Vec::new();
        let enc = image::codecs::png::PngEncoder::new(&mut out);
        image::ImageEncoder::write_image(
            enc,
            &self.rgb_bytes(),
            self.width,
            self.height,
            image::ExtendedColorType::Rgb8,
        )
        .map_err(|e| Error::output("png", e.to_string()))?;
        Ok(out)
    }

    /// Writes the PNG to `path` atomically.
    pub fn save(&self, path: &Path) -> Result<()> {
        crate::io::write_atomic(path, &self.png()?)
    }
}

/// The `embedded-graphics` draw target over a canvas, optionally rotating
/// what is drawn a quarter turn counter-clockwise about an origin.
struct Target<'a> {
    canvas: &'a mut Canvas,
    rotate: Option<(i32, i32)>,
}

impl OriginDimensions for Target<'_> {
    fn size(&self) -> Size {
        // Rotated text may start outside the canvas in its own frame, so the
        // target claims to be large; `Canvas::set` clips.
        Size::new(1 << 15, 1 << 15)
    }
}

impl DrawTarget for Target<'_> {
    type Color = Rgb888;
    type Error = std::convert::Infallible;

    fn draw_iter<I>(&mut self, pixels: I) -> std::result::Result<(), Self::Error>
    where
        I: IntoIterator<Item = Pixel<Self::Color>>,
    {
        for Pixel(p, c) in pixels {
            let rgb = [c.r(), c.g(), c.b()];
            match self.rotate {
                None => self.canvas.set(p.x, p.y, rgb),
                Some((ox, oy)) => self.canvas.set(ox + p.y, oy - p.x, rgb),
            }
        }
        Ok(())
    }
}

/// Linear interpolation between two colours, `t` in [0, 1].
pub fn mix(a: Rgb, b: Rgb, t: f64) -> Rgb {
    let t = t.clamp(0.0, 1.0);
    [0, 1, 2].map(|k| (a[k] as f64 + (b[k] as f64 - a[k] as f64) * t).round() as u8)
}

/// Scales a colour's brightness by `s` (clamped to [0, 1]).
pub fn shade(c: Rgb, s: f64) -> Rgb {
    let s = s.clamp(0.0, 1.0);
    c.map(|v| (v as f64 * s).round() as u8)
}

/// Sequential colour map for distances: dark blue through green to yellow
/// (a perceptually ordered ramp in the manner of viridis), `t` in [0, 1].
pub fn ramp(t: f64) -> Rgb {
    const STOPS: [Rgb; 9] = [
        [68, 1, 84],
        [71, 44, 122],
        [59, 81, 139],
        [44, 113, 142],
        [33, 144, 141],
        [39, 173, 129],
        [92, 200, 99],
        [170, 220, 50],
        [253, 231, 37],
    ];
    let t = if t.is_nan() { 0.0 } else { t.clamp(0.0, 1.0) };
    let x = t * (STOPS.len() - 1) as f64;
    let i = (x.floor() as usize).min(STOPS.len() - 2);
    mix(STOPS[i], STOPS[i + 1], x - i as f64)
}

/// Eight distinguishable colours for categories (stages, series).
pub const PALETTE: [Rgb; 8] = [
    [31, 119, 180],
    [255, 127, 14],
    [44, 160, 44],
    [214, 39, 40],
    [148, 103, 189],
    [140, 86, 75],
    [227, 119, 194],
    [127, 127, 127],
];

/// One vertex of a triangle for [`Raster::triangle`]: screen position
/// (pixels, sub-pixel), depth (larger is nearer), unit normal in view
/// space (x right, y up, z toward the viewer) and base colour.
#[derive(Debug, Clone, Copy)]
pub struct RasterVertex {
    /// Screen x, pixels.
    pub x: f64,
    /// Screen y, pixels (down).
    pub y: f64,
    /// Depth; larger is nearer the viewer.
    pub depth: f64,
    /// Normal in view space.
    pub normal: [f64; 3],
    /// Base colour before shading.
    pub color: [f64; 3],
}

/// A z-buffered triangle rasteriser with per-pixel Lambert shading.
pub struct Raster {
    /// The image.
    pub canvas: Canvas,
    depth: Vec<f64>,
    light: [f64; 3],
    ambient: f64,
}

impl Raster {
    /// A `width` x `height` raster on `bg`, lit from `light` (view space,
    /// normalised here) with the given ambient share.
    pub fn new(width: u32, height: u32, bg: Rgb, light: [f64; 3], ambient: f64) -> Self {
        let n = (light[0] * light[0] + light[1] * light[1] + light[2] * light[2]).sqrt();
        let light = if n > 0.0 {
            light.map(|v| v / n)
        } else {
            [0.0, 0.0, 1.0]
        };
        Raster {
            canvas: Canvas::new(width, height, bg),
            depth: vec![f64::NEG_INFINITY; width as usize * height as usize],
            light,
            ambient,
        }
    }

    /// Draws one triangle; pixels whose centre lies inside it and nearer
    /// than what is there are shaded. Normals facing away from the viewer
    /// are flipped (two-sided lighting).
    pub fn triangle(&mut self, v: [RasterVertex; 3]) {
        let (w, h) = (self.canvas.width as i32, self.canvas.height as i32);
        let area = (v[1].x - v[0].x) * (v[2].y - v[0].y) - (v[2].x - v[0].x) * (v[1].y - v[0].y);
        if area.abs() < 1e-12 || !area.is_finite() {
            return;
        }
        let minx = v
            .iter()
            .map(|p| p.x)
            .fold(f64::INFINITY, f64::min)
            .floor()
            .max(0.0) as i32;
        let maxx = v
            .iter()
            .map(|p| p.x)
            .fold(f64::NEG_INFINITY, f64::max)
            .ceil()
            .min((w - 1) as f64) as i32;
        let miny = v
            .iter()
            .map(|p| p.y)
            .fold(f64::INFINITY, f64::min)
            .floor()
            .max(0.0) as i32;
        let maxy = v
            .iter()
            .map(|p| p.y)
            .fold(f64::NEG_INFINITY, f64::max)
            .ceil()
            .min((h - 1) as f64) as i32;
        for py in miny..=maxy {
            for px in minx..=maxx {
                let (cx, cy) = (px as f64 + 0.5, py as f64 + 0.5);
                let e = |a: &RasterVertex, b: &RasterVertex| {
                    (b.x - a.x) * (cy - a.y) - (cx - a.x) * (b.y - a.y)
                };
                let w0 = e(&v[1], &v[2]) / area;
                let w1 = e(&v[2], &v[0]) / area;
                let w2 = e(&v[0], &v[1]) / area;
                if w0 < -1e-9 || w1 < -1e-9 || w2 < -1e-9 {
                    continue;
                }
                let d = w0 * v[0].depth + w1 * v[1].depth + w2 * v[2].depth;
                let idx = py as usize * w as usize + px as usize;
                if d <= self.depth[idx] {
                    continue;
                }
                self.depth[idx] = d;
                let mut n = [0.0; 3];
                let mut col = [0.0; 3];
                for k in 0..3 {
                    n[k] = w0 * v[0].normal[k] + w1 * v[1].normal[k] + w2 * v[2].normal[k];
                    col[k] = w0 * v[0].color[k] + w1 * v[1].color[k] + w2 * v[2].color[k];
                }
                let len = (n[0] * n[0] + n[1] * n[1] + n[2] * n[2]).sqrt();
                let mut lambert = if len > 0.0 {
                    (n[0] * self.light[0] + n[1] * self.light[1] + n[2] * self.light[2]) / len
                } else {
                    0.0
                };
                if len > 0.0 && n[2] < 0.0 {
                    lambert = -lambert;
                }
                let s = self.ambient + (1.0 - self.ambient) * lambert.max(0.0);
                self.canvas
                    .set(px, py, col.map(|c| (c * s).clamp(0.0, 255.0).round() as u8));
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn text_draws_dark_pixels_inside_its_box_only() {
        let mut c = Canvas::new(200, 100, WHITE);
        c.text(
            100,
            50,
            "mm 0.5",
            FontSize::Normal,
            (HAlign::Center, VAlign::Middle),
            BLACK,
        );
        let w = FontSize::Normal.width("mm 0.5");
        let h = FontSize::Normal.height();
        let mut inside = 0;
        for y in 0..100 {
            for x in 0..200 {
                if c.get(x, y) != WHITE {
                    assert!(
                        (x - (100 - w / 2)).abs() <= w && (y - 50).abs() <= h,
                        "pixel at {x},{y}"
                    );
                    inside += 1;
                }
            }
        }
        assert!(inside > 30);
        // Rotated text is taller than wide.
        let mut c = Canvas::new(100, 200, WHITE);
        c.text_vertical(50, 100, "distance", FontSize::Normal, BLACK);
        let (mut xs, mut ys) = (vec![], vec![]);
        for y in 0..200 {
            for x in 0..100 {
                if c.get(x, y) != WHITE {
                    xs.push(x);
                    ys.push(y);
                }
            }
        }
        let span = |v: &[i32]| v.iter().max().unwrap() - v.iter().min().unwrap();
        assert!(span(&ys) > 3 * span(&xs), "{} {}", span(&ys), span(&xs));
    }

    #[test]
    fn nearer_triangle_wins_the_depth_test() {
        let mut r = Raster::new(20, 20, WHITE, [0.0, 0.0, 1.0], 0.0);
        let tri = |d: f64, c: f64| {
            [(0.0, 0.0), (20.0, 0.0), (0.0, 20.0)].map(|(x, y)| RasterVertex {
                x,
                y,
                depth: d,
                normal: [0.0, 0.0, 1.0],
                color: [c; 3],
            })
        };
        r.triangle(tri(1.0, 200.0));
        r.triangle(tri(0.0, 50.0));
        assert_eq!(r.canvas.get(3, 3), [200; 3]);
        r.triangle(tri(2.0, 50.0));
        assert_eq!(r.canvas.get(3, 3), [50; 3]);
        assert_eq!(r.canvas.get(18, 18), WHITE);
    }

    #[test]
    fn png_is_deterministic_and_decodes_to_the_same_pixels() {
        let mut c = Canvas::new(30, 10, WHITE);
        c.line(0, 0, 29, 9, 2, [10, 20, 30]);
        let a = c.png().unwrap();
        assert_eq!(a, c.png().unwrap());
        let img = image::load_from_memory(&a).unwrap().to_rgb8();
        assert_eq!(img.dimensions(), (30, 10));
        assert_eq!(img.into_raw(), c.rgb_bytes());
    }
}
