//! The primitives rendered to SVG text and to a PNG (tiny-skia, the text in the bitmap font).

use anyhow::Context;
use std::fmt::Write as _;
use std::path::Path;

use crate::bitmap_font;

use super::*;

impl Picture {
    /// The picture as an SVG document.
    pub fn to_svg(&self) -> String {
        let l = self.layout();
        let (plot, overlay) = self.prims(&l);
        let [w, h] = l.size;
        let [x0, y0, x1, y1] = l.plot;
        let mut s = String::new();
        let _ = writeln!(
            s,
            r#"<svg xmlns="http://www.w3.org/2000/svg" width="{w}" height="{h}" viewBox="0 0 {w} {h}">"#
        );
        let _ = writeln!(s, r#"<rect width="100%" height="100%" fill="white"/>"#);
        let _ = writeln!(
            s,
            r#"<clipPath id="plot"><rect x="{x0:.2}" y="{y0:.2}" width="{:.2}" height="{:.2}"/></clipPath>"#,
            x1 - x0,
            y1 - y0
        );
        s.push_str("<g clip-path=\"url(#plot)\">\n");
        plot.iter().for_each(|p| svg_prim(&mut s, p));
        s.push_str("</g>\n");
        overlay.iter().for_each(|p| svg_prim(&mut s, p));
        s.push_str("</svg>\n");
        s
    }

    /// Renders the picture into PNG bytes.
    pub fn to_png(&self) -> anyhow::Result<Vec<u8>> {
        use tiny_skia::{Color, FillRule, Mask, PathBuilder, Pixmap, Rect, Transform};
        let l = self.layout();
        let (plot, overlay) = self.prims(&l);
        let (w, h) = (l.size[0] as u32, l.size[1] as u32);
        let mut pm = Pixmap::new(w, h).context("picture too large")?;
        pm.fill(Color::WHITE);
        let mut clip = Mask::new(w, h).context("picture too large")?;
        let [x0, y0, x1, y1] = l.plot.map(|v| v as f32);
        if let Some(r) = Rect::from_ltrb(x0, y0, x1, y1) {
            clip.fill_path(
                &PathBuilder::from_rect(r),
                FillRule::Winding,
                false,
                Transform::identity(),
            );
        }
        plot.iter().for_each(|p| png_prim(&mut pm, p, Some(&clip)));
        overlay.iter().for_each(|p| png_prim(&mut pm, p, None));
        Ok(pm.encode_png()?)
    }

    /// Writes the picture as a PNG file.
    pub fn save_png(&self, path: &Path) -> anyhow::Result<()> {
        let bytes = self.to_png()?;
        std::fs::write(path, bytes).with_context(|| path.display().to_string())
    }
}

pub(super) fn svg_colour(c: Rgb) -> String {
    format!("rgb({},{},{})", c.0, c.1, c.2)
}

/// Appends one primitive as SVG.
pub(super) fn svg_prim(s: &mut String, p: &Prim) {
    match p {
        Prim::Path {
            points,
            closed,
            colour,
            width,
        } => {
            let mut d = String::new();
            for (x, y) in points {
                let _ = write!(d, "{x:.2},{y:.2} ");
            }
            let element = if *closed { "polygon" } else { "polyline" };
            let _ = writeln!(
                s,
                r#"<{element} points="{}" fill="none" stroke="{}" stroke-width="{width}" stroke-linecap="round" stroke-linejoin="round"/>"#,
                d.trim_end(),
                svg_colour(*colour)
            );
        }
        Prim::Rects { rects, colour } => {
            let mut d = String::new();
            for [x, y, w, h] in rects {
                let _ = write!(d, "M{x:.2} {y:.2}h{w:.2}v{h:.2}h{:.2}z", -w);
            }
            let _ = writeln!(s, r#"<path d="{d}" fill="{}"/>"#, svg_colour(*colour));
        }
        Prim::Text {
            at,
            text,
            scale,
            colour,
        } => {
            // A monospace font whose advance (0.6 em) equals the bitmap font's, stretched to
            // the same width, so the SVG's text takes the room the layout gave it.
            let size = f64::from(bitmap_font::ADVANCE * scale) / 0.6;
            let _ = writeln!(
                s,
                r#"<text x="{:.2}" y="{:.2}" font-family="monospace" font-size="{size:.1}" textLength="{:.1}" lengthAdjust="spacingAndGlyphs" fill="{}">{}</text>"#,
                at.0,
                at.1 + cap_height(*scale),
                text_width(text, *scale),
                svg_colour(*colour),
                xml_escape(text)
            );
        }
    }
}

/// Draws one primitive into the pixmap, inside `clip` when given.
pub(super) fn png_prim(pm: &mut tiny_skia::Pixmap, p: &Prim, clip: Option<&tiny_skia::Mask>) {
    use tiny_skia::{LineCap, LineJoin, Paint, PathBuilder, Rect, Stroke, Transform};
    let paint = |c: Rgb, anti_alias: bool| {
        let mut p = Paint::default();
        p.set_color_rgba8(c.0, c.1, c.2, 255);
        p.anti_alias = anti_alias;
        p
    };
    match p {
        Prim::Path {
            points,
            closed,
            colour,
            width,
        } => {
            let mut pb = PathBuilder::new();
            for (i, (x, y)) in points.iter().enumerate() {
                if i == 0 {
                    pb.move_to(*x as f32, *y as f32);
                } else {
                    pb.line_to(*x as f32, *y as f32);
                }
            }
            if *closed {
                pb.close();
            }
            let stroke = Stroke {
                width: *width,
                line_cap: LineCap::Round,
                line_join: LineJoin::Round,
                ..Stroke::default()
            };
            if let Some(path) = pb.finish() {
                pm.stroke_path(
                    &path,
                    &paint(*colour, true),
                    &stroke,
                    Transform::identity(),
                    clip,
                );
            }
        }
        Prim::Rects { rects, colour } => {
            // Snapped to whole pixels, without smoothing: a grid of pixel-sized cells stays
            // even, and tiny-skia's smoothed rectangle fill is not exercised at sub-pixel sizes.
            let paint = paint(*colour, false);
            for r in rects.iter().filter_map(pixel_rect) {
                pm.fill_rect(r, &paint, Transform::identity(), clip);
            }
        }
        Prim::Text {
            at,
            text,
            scale,
            colour,
        } => {
            // Whole image pixels, without smoothing: crisp glyphs.
            let paint = paint(*colour, false);
            let (x0, y0) = (at.0.round() as f32, at.1.round() as f32);
            let s = *scale as f32;
            for (col, row) in bitmap_font::pixels(text) {
                let (x, y) = (x0 + col as f32 * s, y0 + row as f32 * s);
                if let Some(r) = Rect::from_xywh(x, y, s, s) {
                    pm.fill_rect(r, &paint, Transform::identity(), clip);
                }
            }
        }
    }
}

/// The whole-pixel rectangle covering `[left, top, width, height]` (px), at least a pixel.
pub(super) fn pixel_rect(r: &[f64; 4]) -> Option<tiny_skia::Rect> {
    let (x0, y0) = (r[0].floor(), r[1].floor());
    let x1 = (r[0] + r[2]).round().max(x0 + 1.0);
    let y1 = (r[1] + r[3]).round().max(y0 + 1.0);
    tiny_skia::Rect::from_ltrb(x0 as f32, y0 as f32, x1 as f32, y1 as f32)
}

pub(super) fn xml_escape(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
}
