//! Chart parts for the release figures: value scales (linear and
//! logarithmic) with readable ticks, axes with labels and units, category
//! axes, box plots (either orientation), stacked bars, legends and a colour
//! bar. Everything draws onto a [`Canvas`].

use super::canvas::{Canvas, FontSize, HAlign, Rgb, VAlign, BLACK, DIM, GRID, WHITE};
use crate::stats::BoxStats;

/// A pixel rectangle: the plot area of a chart.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Rect {
    /// Left edge.
    pub x0: i32,
    /// Top edge.
    pub y0: i32,
    /// Right edge.
    pub x1: i32,
    /// Bottom edge.
    pub y1: i32,
}

impl Rect {
    /// Width in pixels.
    pub fn width(&self) -> i32 {
        self.x1 - self.x0
    }

    /// Height in pixels.
    pub fn height(&self) -> i32 {
        self.y1 - self.y0
    }
}

/// A value axis: its range and whether it is logarithmic.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Scale {
    /// The low end (a power of ten on a log scale).
    pub lo: f64,
    /// The high end.
    pub hi: f64,
    /// Base-10 logarithmic.
    pub log: bool,
}

fn nice_step(span: f64, target: f64) -> f64 {
    let raw = (span / target).max(f64::MIN_POSITIVE);
    let mag = 10f64.powf(raw.log10().floor());
    let m = raw / mag;
    let f = if m <= 1.0 {
        1.0
    } else if m <= 2.0 {
        2.0
    } else if m <= 2.5 {
        2.5
    } else if m <= 5.0 {
        5.0
    } else {
        10.0
    };
    f * mag
}

impl Scale {
    /// A linear scale covering `[lo, hi]`, widened to round ends. A
    /// degenerate or empty range becomes a small one around the value.
    pub fn linear(lo: f64, hi: f64) -> Scale {
        let (mut lo, mut hi) = if lo.is_finite() && hi.is_finite() {
            (lo.min(hi), lo.max(hi))
        } else {
            (0.0, 1.0)
        };
        if hi - lo < 1e-12 {
            let d = if hi.abs() > 1e-12 {
                hi.abs() * 0.1
            } else {
                1.0
            };
            lo -= d;
            hi += d;
        }
        let step = nice_step(hi - lo, 5.0);
        Scale {
            lo: (lo / step).floor() * step,
            hi: (hi / step).ceil() * step,
            log: false,
        }
    }

    /// A linear scale from 0 to at least `hi`.
    pub fn from_zero(hi: f64) -> Scale {
        Scale::linear(0.0, if hi > 0.0 { hi } else { 1.0 })
    }

    /// A logarithmic scale covering the positive `[lo, hi]`, widened to
    /// whole decades.
    pub fn log(lo: f64, hi: f64) -> Scale {
        let lo = if lo > 0.0 && lo.is_finite() { lo } else { 1e-3 };
        let hi = if hi > 0.0 && hi.is_finite() { hi } else { 1.0 };
        let (lo, hi) = (lo.min(hi), lo.max(hi));
        let a = lo.log10().floor();
        let mut b = hi.log10().ceil();
        if b <= a {
            b = a + 1.0;
        }
        Scale {
            lo: 10f64.powf(a),
            hi: 10f64.powf(b),
            log: true,
        }
    }

    /// Where `v` lies between the ends, 0 at `lo` and 1 at `hi` (clamped).
    pub fn frac(&self, v: f64) -> f64 {
        let t = if self.log {
            let v = v.max(self.lo * 1e-3);
            (v.log10() - self.lo.log10()) / (self.hi.log10() - self.lo.log10())
        } else {
            (v - self.lo) / (self.hi - self.lo)
        };
        if t.is_finite() {
            t.clamp(0.0, 1.0)
        } else {
            0.0
        }
    }

    /// Tick positions and their labels.
    pub fn ticks(&self) -> Vec<(f64, String)> {
        if self.log {
            let a = self.lo.log10().round() as i32;
            let b = self.hi.log10().round() as i32;
            let mut t = Vec::new();
            for e in a..=b {
                let base = 10f64.powi(e);
                t.push((base, fmt_tick(base, base)));
                // With few decades, label 2 and 5 too.
                if b - a <= 2 && e < b {
                    for m in [2.0, 5.0] {
                        t.push((m * base, fmt_tick(m * base, base)));
                    }
                }
            }
            t
        } else {
            let step = nice_step(self.hi - self.lo, 5.0);
            let n = ((self.hi - self.lo) / step).round() as i64;
            (0..=n)
                .map(|k| {
                    let v = self.lo + k as f64 * step;
                    let v = if v.abs() < step * 1e-9 { 0.0 } else { v };
                    (v, fmt_tick(v, step))
                })
                .collect()
        }
    }
}

/// Formats a tick value with as many decimals as its step needs (the
/// fewest that write the step exactly: 0.25 gets two, 2.5 one, 20 none).
pub fn fmt_tick(v: f64, step: f64) -> String {
    let mut decimals = 0usize;
    while decimals < 10 {
        let scaled = step * 10f64.powi(decimals as i32);
        if (scaled - scaled.round()).abs() < 1e-6 * scaled.abs().max(1.0) {
            break;
        }
        decimals += 1;
    }
    format!("{v:.decimals$}")
}

/// Formats a value with about three significant digits.
pub fn fmt_sig(v: f64) -> String {
    if !v.is_finite() {
        return "-".into();
    }
    let a = v.abs();
    if a == 0.0 {
        "0".into()
    } else if a >= 100.0 {
        format!("{v:.0}")
    } else if a >= 10.0 {
        format!("{v:.1}")
    } else if a >= 1.0 {
        format!("{v:.2}")
    } else {
        let d = (-a.log10().floor()) as usize + 2;
        format!("{v:.d$}")
    }
}

/// Pixel row of value `v` on a vertical axis over `r`.
pub fn y_of(r: &Rect, s: &Scale, v: f64) -> i32 {
    (r.y1 as f64 - s.frac(v) * r.height() as f64).round() as i32
}

/// Pixel column of value `v` on a horizontal axis over `r`.
pub fn x_of(r: &Rect, s: &Scale, v: f64) -> i32 {
    (r.x0 as f64 + s.frac(v) * r.width() as f64).round() as i32
}

/// A title centred above the plot area.
pub fn title(c: &mut Canvas, x: i32, y: i32, text: &str) {
    c.text(
        x,
        y,
        text,
        FontSize::Title,
        (HAlign::Center, VAlign::Top),
        BLACK,
    );
}

/// The frame of the plot area.
pub fn frame(c: &mut Canvas, r: &Rect) {
    c.stroke_rect(r.x0, r.y0, r.x1, r.y1, BLACK);
}

/// A vertical value axis on the left of `r`: grid lines, ticks, tick
/// labels and the rotated axis label.
pub fn y_axis(c: &mut Canvas, r: &Rect, s: &Scale, label: &str) {
    let mut widest = 0;
    for (v, t) in s.ticks() {
        let y = y_of(r, s, v);
        c.line(r.x0 + 1, y, r.x1 - 1, y, 1, GRID);
        c.line(r.x0 - 5, y, r.x0, y, 1, BLACK);
        c.text(
            r.x0 - 8,
            y,
            &t,
            FontSize::Small,
            (HAlign::Right, VAlign::Middle),
            BLACK,
        );
        widest = widest.max(FontSize::Small.width(&t));
    }
    let x = r.x0 - 16 - widest - FontSize::Normal.height() / 2;
    c.text_vertical(x, (r.y0 + r.y1) / 2, label, FontSize::Normal, BLACK);
}

/// A horizontal value axis under `r`: grid lines, ticks, tick labels and
/// the axis label.
pub fn x_axis(c: &mut Canvas, r: &Rect, s: &Scale, label: &str) {
    for (v, t) in s.ticks() {
        let x = x_of(r, s, v);
        c.line(x, r.y0 + 1, x, r.y1 - 1, 1, GRID);
        c.line(x, r.y1, x, r.y1 + 5, 1, BLACK);
        c.text(
            x,
            r.y1 + 8,
            &t,
            FontSize::Small,
            (HAlign::Center, VAlign::Top),
            BLACK,
        );
    }
    c.text(
        (r.x0 + r.x1) / 2,
        r.y1 + 14 + FontSize::Small.height(),
        label,
        FontSize::Normal,
        (HAlign::Center, VAlign::Top),
        BLACK,
    );
}

/// The pixel centre of category `i` of `n` along `[a, b]`.
pub fn slot(a: i32, b: i32, i: usize, n: usize) -> i32 {
    let w = (b - a) as f64 / n.max(1) as f64;
    (a as f64 + w * (i as f64 + 0.5)).round() as i32
}

/// Category labels under `r` (every `every`-th one when crowded) and the
/// axis label.
pub fn x_categories(c: &mut Canvas, r: &Rect, labels: &[String], label: &str) {
    let n = labels.len();
    let room = r.width() / n.max(1) as i32;
    let widest = labels
        .iter()
        .map(|l| FontSize::Small.width(l))
        .max()
        .unwrap_or(0);
    let every = ((widest + 6) / room.max(1) + 1).max(1) as usize;
    for (i, l) in labels.iter().enumerate() {
        let x = slot(r.x0, r.x1, i, n);
        c.line(x, r.y1, x, r.y1 + 4, 1, BLACK);
        if i % every == 0 {
            c.text(
                x,
                r.y1 + 8,
                l,
                FontSize::Small,
                (HAlign::Center, VAlign::Top),
                BLACK,
            );
        }
    }
    c.text(
        (r.x0 + r.x1) / 2,
        r.y1 + 14 + FontSize::Small.height(),
        label,
        FontSize::Normal,
        (HAlign::Center, VAlign::Top),
        BLACK,
    );
}

/// Category labels left of `r`, top to bottom.
pub fn y_categories(c: &mut Canvas, r: &Rect, labels: &[String]) {
    let n = labels.len();
    for (i, l) in labels.iter().enumerate() {
        let y = slot(r.y0, r.y1, i, n);
        c.line(r.x0 - 4, y, r.x0, y, 1, BLACK);
        c.text(
            r.x0 - 8,
            y,
            l,
            FontSize::Normal,
            (HAlign::Right, VAlign::Middle),
            BLACK,
        );
    }
}

/// Which way a box plot's values run.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Orient {
    /// Categories along x, values up.
    Vertical,
    /// Categories down y, values to the right.
    Horizontal,
}

/// One box (quartiles), its median, whiskers and outliers, for category
/// `i` of `n` in `r`, values on `s`. `half` is half the box's breadth.
#[allow(clippy::too_many_arguments)]
pub fn box_plot(
    c: &mut Canvas,
    r: &Rect,
    s: &Scale,
    o: Orient,
    i: usize,
    n: usize,
    half: i32,
    b: &BoxStats,
    fill: Rgb,
) {
    let at = |v: f64| match o {
        Orient::Vertical => y_of(r, s, v),
        Orient::Horizontal => x_of(r, s, v),
    };
    let mid = match o {
        Orient::Vertical => slot(r.x0, r.x1, i, n),
        Orient::Horizontal => slot(r.y0, r.y1, i, n),
    };
    // Draw in (along-category, along-value) coordinates, then map.
    let put_line = |c: &mut Canvas, a0: i32, v0: i32, a1: i32, v1: i32, w: i32, col: Rgb| match o {
        Orient::Vertical => c.line(a0, v0, a1, v1, w, col),
        Orient::Horizontal => c.line(v0, a0, v1, a1, w, col),
    };
    let put_rect = |c: &mut Canvas, a0: i32, v0: i32, a1: i32, v1: i32, col: Rgb| match o {
        Orient::Vertical => c.fill_rect(a0, v0, a1, v1, col),
        Orient::Horizontal => c.fill_rect(v0, a0, v1, a1, col),
    };
    let (lo, q1, med, q3, hi) = (at(b.lo), at(b.q1), at(b.median), at(b.q3), at(b.hi));
    put_line(c, mid, lo, mid, q1, 1, BLACK);
    put_line(c, mid, q3, mid, hi, 1, BLACK);
    put_line(c, mid - half / 2, lo, mid + half / 2, lo, 1, BLACK);
    put_line(c, mid - half / 2, hi, mid + half / 2, hi, 1, BLACK);
    put_rect(c, mid - half, q1, mid + half, q3, fill);
    put_line(c, mid - half, q1, mid + half, q1, 1, BLACK);
    put_line(c, mid - half, q3, mid + half, q3, 1, BLACK);
    put_line(c, mid - half, q1, mid - half, q3, 1, BLACK);
    put_line(c, mid + half, q1, mid + half, q3, 1, BLACK);
    put_line(c, mid - half, med, mid + half, med, 3, BLACK);
    for &v in &b.outliers {
        let p = at(v);
        match o {
            Orient::Vertical => c.disc(mid, p, 2, DIM),
            Orient::Horizontal => c.disc(p, mid, 2, DIM),
        }
    }
}

/// A legend box of coloured squares and names with its top right corner at
/// `(x, y)`.
pub fn legend(c: &mut Canvas, x: i32, y: i32, items: &[(String, Rgb)]) {
    let h = FontSize::Normal.height() + 4;
    let w = items
        .iter()
        .map(|(n, _)| FontSize::Normal.width(n))
        .max()
        .unwrap_or(0)
        + 34;
    let x0 = x - w;
    c.fill_rect(x0, y, x, y + h * items.len() as i32 + 8, WHITE);
    c.stroke_rect(x0, y, x, y + h * items.len() as i32 + 8, DIM);
    for (k, (name, col)) in items.iter().enumerate() {
        let yy = y + 6 + k as i32 * h;
        c.fill_rect(x0 + 8, yy + 2, x0 + 20, yy + h - 4, *col);
        c.text(
            x0 + 26,
            yy + h / 2 - 1,
            name,
            FontSize::Normal,
            (HAlign::Left, VAlign::Middle),
            BLACK,
        );
    }
}

/// A vertical colour bar in `r` mapping `s` through `ramp`, with ticks and
/// a label on its right; `over` marks the top as "and above".
pub fn colour_bar(
    c: &mut Canvas,
    r: &Rect,
    s: &Scale,
    ramp: fn(f64) -> Rgb,
    label: &str,
    over: bool,
) {
    for y in r.y0..=r.y1 {
        let t = (r.y1 - y) as f64 / r.height().max(1) as f64;
        c.line(r.x0, y, r.x1, y, 1, ramp(t));
    }
    c.stroke_rect(r.x0, r.y0, r.x1, r.y1, BLACK);
    let ticks = s.ticks();
    let last = ticks.len().saturating_sub(1);
    let mut widest = 0;
    for (k, (v, t)) in ticks.into_iter().enumerate() {
        let y = y_of(r, s, v);
        c.line(r.x1, y, r.x1 + 5, y, 1, BLACK);
        let t = if over && k == last {
            format!(">= {t}")
        } else {
            t
        };
        widest = widest.max(FontSize::Small.width(&t));
        c.text(
            r.x1 + 8,
            y,
            &t,
            FontSize::Small,
            (HAlign::Left, VAlign::Middle),
            BLACK,
        );
    }
    c.text_vertical(
        r.x1 + 18 + widest + FontSize::Normal.height() / 2,
        (r.y0 + r.y1) / 2,
        label,
        FontSize::Normal,
        BLACK,
    );
}

/// A note in small grey text, left-aligned at `(x, y)`.
pub fn note(c: &mut Canvas, x: i32, y: i32, text: &str) {
    c.text(
        x,
        y,
        text,
        FontSize::Small,
        (HAlign::Left, VAlign::Top),
        DIM,
    );
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn linear_ticks_are_round_and_cover_the_range() {
        let s = Scale::linear(0.013, 0.41);
        assert!(s.lo <= 0.013 && s.hi >= 0.41);
        let t = s.ticks();
        assert!(t.len() >= 4 && t.len() <= 11, "{t:?}");
        assert_eq!(t[0].1, "0.0");
        let s = Scale::from_zero(7.3);
        let labels: Vec<String> = s.ticks().into_iter().map(|t| t.1).collect();
        assert_eq!(labels, ["0", "2", "4", "6", "8"]);
    }

    #[test]
    fn log_scales_span_whole_decades() {
        let s = Scale::log(0.018, 0.52);
        assert!((s.lo - 0.01).abs() < 1e-12 && (s.hi - 1.0).abs() < 1e-12);
        let labels: Vec<String> = s.ticks().into_iter().map(|t| t.1).collect();
        assert_eq!(labels, ["0.01", "0.02", "0.05", "0.1", "0.2", "0.5", "1"]);
        assert!((s.frac(0.1) - 0.5).abs() < 1e-12);
    }
}
