//! Pictures of a run: occupancy grid, map segments, trajectories, covariance ellipses and true
//! walls, laid out once as a list of pixel primitives and rendered both to SVG (for the results
//! page) and PNG (for a quick look), so the two always agree.
//!
//! Layout, top to bottom: a title band, the plot, and a footer with a scale bar in metres and
//! the legend. The plot is framed on the shapes marked [`Role::Framed`] (map, estimated path,
//! grid, true world) with a small margin; shapes marked [`Role::Context`] (the wheel odometry,
//! which can wander tens of metres off) are drawn clipped to the plot and never move the frame.
//! The PNG's text uses the embedded [`crate::bitmap_font`], so no system font is read and the
//! same run gives the same bytes.

use anyhow::Context;
use std::fmt::Write as _;
use std::path::Path;

use crate::bitmap_font;

/// An RGB colour.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Rgb(pub u8, pub u8, pub u8);

/// Colours used across the pictures.
pub mod colour {
    use super::Rgb;
    /// Occupied cells of the occupancy grid, a light background under the segments.
    pub const GRID: Rgb = Rgb(175, 175, 175);
    /// True walls of a simulated world.
    pub const TRUTH: Rgb = Rgb(190, 190, 190);
    /// Estimated map segments.
    pub const MAP: Rgb = Rgb(20, 60, 200);
    /// Estimated trajectory (the paper's Fig. 6: green).
    pub const ESTIMATE: Rgb = Rgb(0, 150, 60);
    /// Wheel odometry (the paper's Fig. 6: red).
    pub const ODOMETRY: Rgb = Rgb(210, 40, 40);
    /// Ground-truth trajectory.
    pub const TRUE_PATH: Rgb = Rgb(60, 60, 60);
    /// Segments from dynamic objects.
    pub const SPURIOUS: Rgb = Rgb(240, 140, 0);
    /// Covariance ellipses.
    pub const ELLIPSE: Rgb = Rgb(120, 0, 160);
    /// Text, scale bar.
    pub const INK: Rgb = Rgb(20, 20, 20);
    /// Border of the plot.
    pub const BORDER: Rgb = Rgb(150, 150, 150);
}

/// Image width (px). Every length below in px is chosen for this width.
pub const WIDTH_PX: f64 = 1200.0;

/// Line widths (px at [`WIDTH_PX`]): the map stands out, the paths stay thin enough not to
/// hide it.
pub mod stroke {
    /// Map segments.
    pub const MAP: f32 = 2.5;
    /// True walls, wide so that the map segments show on top of them.
    pub const TRUTH: f32 = 5.0;
    /// Estimated path.
    pub const ESTIMATE: f32 = 1.6;
    /// Wheel odometry and the true path.
    pub const PATH: f32 = 1.2;
    /// Covariance ellipses.
    pub const ELLIPSE: f32 = 1.0;
}

/// Tallest plot (px): a square plot at most, so a narrow map does not make a very tall image.
const MAX_PLOT_HEIGHT_PX: f64 = 1200.0;
/// Left and right margin of the image (px).
const SIDE_PX: f64 = 24.0;
/// Height of the title band above the plot (px).
const TITLE_BAND_PX: f64 = 48.0;
/// Top of the title's glyphs (px).
const TITLE_TOP_PX: f64 = 14.0;
/// Image pixels per font pixel: title and the rest of the text (capitals 7 font px tall).
const TITLE_TEXT_SCALE: u32 = 3;
const TEXT_SCALE: u32 = 2;
/// Margin around the framed shapes, as a share of the larger world span, and at least (m).
const FRAME_MARGIN_SHARE: f64 = 0.03;
const MIN_FRAME_MARGIN_M: f64 = 0.2;
/// The scale bar's length is the round length closest to this share of the plot width.
const SCALE_BAR_SHARE: f64 = 0.2;
/// Footer: gap below the plot, height of a row, gap after the last row (px).
const FOOTER_GAP_PX: f64 = 14.0;
const FOOTER_ROW_PX: f64 = 28.0;
const FOOTER_END_PX: f64 = 6.0;
/// Length of a legend entry's sample mark, gap to its label, gap to the next entry (px).
const MARK_PX: f64 = 30.0;
const LABEL_GAP_PX: f64 = 8.0;
const ENTRY_GAP_PX: f64 = 28.0;
/// Height of the scale bar's end ticks (px).
const TICK_PX: f64 = 10.0;
/// Vertices of an ellipse drawn as a closed polyline.
const ELLIPSE_VERTICES: usize = 48;

/// A run of occupied cells along one grid row: cells `col .. col + len` of row `row`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct CellRun {
    /// Row (row 0 at the lowest y).
    pub row: u32,
    /// First column (column 0 at the lowest x).
    pub col: u32,
    /// Number of cells.
    pub len: u32,
}

/// One shape in world coordinates (m).
#[derive(Debug, Clone)]
pub enum Shape {
    /// A straight line from `a` to `b`.
    Line {
        /// Start (m).
        a: [f64; 2],
        /// End (m).
        b: [f64; 2],
        /// Colour.
        colour: Rgb,
        /// Width (px).
        width: f32,
    },
    /// An open polyline.
    Polyline {
        /// Vertices (m).
        points: Vec<[f64; 2]>,
        /// Colour.
        colour: Rgb,
        /// Width (px).
        width: f32,
    },
    /// An ellipse given by its centre and the 2×2 covariance it represents at `sigmas` σ.
    Ellipse {
        /// Centre (m).
        centre: [f64; 2],
        /// Covariance [[xx, xy], [xy, yy]] (m²).
        covariance: [[f64; 2]; 2],
        /// Scale in standard deviations.
        sigmas: f64,
        /// Colour.
        colour: Rgb,
    },
    /// Filled cells of a grid.
    Cells {
        /// Outer (lower-left) corner of cell (0, 0) (m).
        origin: [f64; 2],
        /// Cell size (m).
        resolution: f64,
        /// The cells, as runs along the rows.
        runs: Vec<CellRun>,
        /// Colour.
        colour: Rgb,
    },
}

/// How a shape takes part in the frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Role {
    /// The frame holds the whole shape (an ellipse: its centre).
    Framed,
    /// Drawn where it falls in the frame, clipped at the plot's edge.
    Context,
}

/// The sample drawn before a legend label.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Mark {
    /// A line of this width (px).
    Line(f32),
    /// A filled square.
    Swatch,
    /// A small ellipse.
    Ring,
}

/// One legend entry.
#[derive(Debug, Clone, PartialEq)]
pub struct LegendEntry {
    /// Label.
    pub label: String,
    /// Colour of the mark.
    pub colour: Rgb,
    /// Mark.
    pub mark: Mark,
}

impl LegendEntry {
    /// An entry.
    pub fn new(label: impl Into<String>, colour: Rgb, mark: Mark) -> Self {
        Self {
            label: label.into(),
            colour,
            mark,
        }
    }
}

/// A picture: shapes, a title and a legend.
#[derive(Debug, Clone, Default)]
pub struct Picture {
    /// Title at the top.
    pub title: String,
    /// Shapes, drawn in order, each with its part in the frame.
    pub shapes: Vec<(Shape, Role)>,
    /// Legend entries, in order.
    pub legend: Vec<LegendEntry>,
}

/// The world rectangle a picture shows (m).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct View {
    /// Lower-left corner (m).
    pub min: [f64; 2],
    /// Upper-right corner (m).
    pub max: [f64; 2],
}

impl View {
    /// Distance (m) from `p` to the view, 0 inside.
    pub fn distance(&self, p: [f64; 2]) -> f64 {
        let d = |k: usize| (self.min[k] - p[k]).max(p[k] - self.max[k]).max(0.0);
        d(0).hypot(d(1))
    }

    fn span(&self) -> [f64; 2] {
        [self.max[0] - self.min[0], self.max[1] - self.min[1]]
    }
}

/// The scale bar: a round length (m) and its length on the image (px).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ScaleBar {
    /// Length (m): 1, 2 or 5 times a power of ten.
    pub metres: f64,
    /// Length on the image (px).
    pub px: f64,
}

impl ScaleBar {
    /// The label, e.g. `10 m`, `0.5 m`.
    pub fn label(&self) -> String {
        let decimals = (-self.metres.log10().floor()).max(0.0) as usize;
        format!("{:.*} m", decimals, self.metres)
    }
}

/// The round length (1, 2 or 5 times a power of ten, m) closest to `target` (m) by ratio.
pub fn round_length(target: f64) -> f64 {
    let target = if target.is_finite() && target > 0.0 {
        target
    } else {
        1.0
    };
    let decade = target.log10().floor() as i32;
    [1.0, 2.0, 5.0, 10.0]
        .map(|m| m * power_of_ten(decade))
        .into_iter()
        .min_by(|a, b| {
            let off = |c: f64| (c / target).ln().abs();
            off(*a).total_cmp(&off(*b))
        })
        .unwrap_or(1.0)
}

/// 10^k, exact for the decimal lengths of a scale bar (division keeps 0.1, 0.01 … rounded once).
fn power_of_ten(k: i32) -> f64 {
    if k >= 0 {
        10f64.powi(k)
    } else {
        1.0 / 10f64.powi(-k)
    }
}

/// Where everything goes on the image (px, y down).
#[derive(Debug, Clone)]
pub struct Layout {
    /// The world rectangle shown in the plot.
    pub view: View,
    /// Image pixels per metre.
    pub scale: f64,
    /// The plot: left, top, right, bottom (px).
    pub plot: [f64; 4],
    /// Image width and height (px).
    pub size: [f64; 2],
    /// The scale bar.
    pub scale_bar: ScaleBar,
    /// Top-left corner of the scale bar's footer slot (px).
    pub scale_bar_at: [f64; 2],
    /// Top-left corner of each legend entry's footer slot (px).
    pub legend_at: Vec<[f64; 2]>,
}

impl Layout {
    /// Image coordinates (px) of a world point (m).
    pub fn px(&self, p: [f64; 2]) -> (f64, f64) {
        (
            self.plot[0] + (p[0] - self.view.min[0]) * self.scale,
            self.plot[3] - (p[1] - self.view.min[1]) * self.scale,
        )
    }
}

/// Height (px) of capitals above the baseline at `scale` image pixels per font pixel.
fn cap_height(scale: u32) -> f64 {
    f64::from(bitmap_font::CAP_H * scale)
}

/// Width (px) of `text` at `scale` image pixels per font pixel.
fn text_width(text: &str, scale: u32) -> f64 {
    f64::from(bitmap_font::text_width(text) * scale)
}

/// Width (px) of a footer slot holding a mark of `mark_px` and `label`.
fn slot_width(mark_px: f64, label: &str) -> f64 {
    mark_px + LABEL_GAP_PX + text_width(label, TEXT_SCALE)
}

/// Places footer slots of the given widths left to right from `top`, wrapping at the image's
/// right margin; returns their top-left corners and the footer's bottom (px).
fn flow(widths: &[f64], top: f64) -> (Vec<[f64; 2]>, f64) {
    let mut at = Vec::with_capacity(widths.len());
    let (mut x, mut y) = (SIDE_PX, top);
    for &w in widths {
        if x > SIDE_PX && x + w > WIDTH_PX - SIDE_PX {
            x = SIDE_PX;
            y += FOOTER_ROW_PX;
        }
        at.push([x, y]);
        x += w + ENTRY_GAP_PX;
    }
    (at, y + FOOTER_ROW_PX)
}

/// Semi-axes (m) and orientation (rad) of the σ-ellipse of a 2×2 covariance.
fn ellipse_axes(c: &[[f64; 2]; 2], sigmas: f64) -> (f64, f64, f64) {
    let (a, b, d) = (c[0][0], c[0][1], c[1][1]);
    let tr = 0.5 * (a + d);
    let disc = (0.25 * (a - d) * (a - d) + b * b).sqrt();
    let l1 = (tr + disc).max(0.0);
    let l2 = (tr - disc).max(0.0);
    let angle = 0.5 * (2.0 * b).atan2(a - d);
    (sigmas * l1.sqrt(), sigmas * l2.sqrt(), angle)
}

/// The world points (m) that a shape puts into the frame.
fn frame_points(shape: &Shape) -> Vec<[f64; 2]> {
    match shape {
        Shape::Line { a, b, .. } => vec![*a, *b],
        Shape::Polyline { points, .. } => points.clone(),
        Shape::Ellipse { centre, .. } => vec![*centre],
        Shape::Cells {
            origin,
            resolution,
            runs,
            ..
        } => runs
            .iter()
            .flat_map(|r| {
                let corner = |col: u32, row: u32| {
                    [
                        origin[0] + f64::from(col) * resolution,
                        origin[1] + f64::from(row) * resolution,
                    ]
                };
                [corner(r.col, r.row), corner(r.col + r.len, r.row + 1)]
            })
            .collect(),
    }
}

/// A drawing primitive in image coordinates (px, y down).
#[derive(Debug, Clone)]
enum Prim {
    /// A stroked polyline, closed or open.
    Path {
        points: Vec<(f64, f64)>,
        closed: bool,
        colour: Rgb,
        width: f32,
    },
    /// Filled rectangles: left, top, width, height.
    Rects { rects: Vec<[f64; 4]>, colour: Rgb },
    /// Text whose glyphs' top-left corner is at `at`, `scale` image px per font px.
    Text {
        at: (f64, f64),
        text: String,
        scale: u32,
        colour: Rgb,
    },
}

/// The ellipse as a closed polyline (px).
fn ellipse_points(
    l: &Layout,
    centre: [f64; 2],
    cov: &[[f64; 2]; 2],
    sigmas: f64,
) -> Vec<(f64, f64)> {
    let (a, b, ang) = ellipse_axes(cov, sigmas);
    let (sa, ca) = ang.sin_cos();
    (0..ELLIPSE_VERTICES)
        .map(|k| {
            let t = k as f64 / ELLIPSE_VERTICES as f64 * std::f64::consts::TAU;
            let (ex, ey) = (a * t.cos(), b * t.sin());
            l.px([centre[0] + ca * ex - sa * ey, centre[1] + sa * ex + ca * ey])
        })
        .collect()
}

/// A shape's primitive (px).
fn shape_prim(l: &Layout, shape: &Shape) -> Prim {
    match shape {
        Shape::Line {
            a,
            b,
            colour,
            width,
        } => Prim::Path {
            points: vec![l.px(*a), l.px(*b)],
            closed: false,
            colour: *colour,
            width: *width,
        },
        Shape::Polyline {
            points,
            colour,
            width,
        } => Prim::Path {
            points: points.iter().map(|p| l.px(*p)).collect(),
            closed: false,
            colour: *colour,
            width: *width,
        },
        Shape::Ellipse {
            centre,
            covariance,
            sigmas,
            colour,
        } => Prim::Path {
            points: ellipse_points(l, *centre, covariance, *sigmas),
            closed: true,
            colour: *colour,
            width: stroke::ELLIPSE,
        },
        Shape::Cells {
            origin,
            resolution,
            runs,
            colour,
        } => {
            let cell_px = resolution * l.scale;
            let rects = runs
                .iter()
                .map(|r| {
                    let (x, y) = l.px([
                        origin[0] + f64::from(r.col) * resolution,
                        origin[1] + f64::from(r.row + 1) * resolution,
                    ]);
                    [x, y, f64::from(r.len) * cell_px, cell_px]
                })
                .collect();
            Prim::Rects {
                rects,
                colour: *colour,
            }
        }
    }
}

/// A legend mark in a slot whose top-left corner is `at` (px).
fn mark_prim(at: [f64; 2], e: &LegendEntry) -> Prim {
    let mid = at[1] + 0.5 * cap_height(TEXT_SCALE);
    match e.mark {
        Mark::Line(width) => Prim::Path {
            points: vec![(at[0], mid), (at[0] + MARK_PX, mid)],
            closed: false,
            colour: e.colour,
            width,
        },
        Mark::Swatch => Prim::Rects {
            rects: vec![[at[0] + 0.25 * MARK_PX, mid - 7.0, 14.0, 14.0]],
            colour: e.colour,
        },
        Mark::Ring => Prim::Path {
            points: (0..ELLIPSE_VERTICES)
                .map(|k| {
                    let t = k as f64 / ELLIPSE_VERTICES as f64 * std::f64::consts::TAU;
                    (
                        at[0] + 0.5 * MARK_PX + 0.45 * MARK_PX * t.cos(),
                        mid + 7.0 * t.sin(),
                    )
                })
                .collect(),
            closed: true,
            colour: e.colour,
            width: stroke::ELLIPSE,
        },
    }
}

/// The scale bar with its end ticks and label, in a slot whose top-left corner is `at` (px).
fn scale_bar_prims(at: [f64; 2], bar: &ScaleBar) -> Vec<Prim> {
    let mid = at[1] + 0.5 * cap_height(TEXT_SCALE);
    let (x0, x1) = (at[0], at[0] + bar.px);
    let line = |points: Vec<(f64, f64)>| Prim::Path {
        points,
        closed: false,
        colour: colour::INK,
        width: 2.0,
    };
    vec![
        line(vec![(x0, mid), (x1, mid)]),
        line(vec![(x0, mid - 0.5 * TICK_PX), (x0, mid + 0.5 * TICK_PX)]),
        line(vec![(x1, mid - 0.5 * TICK_PX), (x1, mid + 0.5 * TICK_PX)]),
        Prim::Text {
            at: (x1 + LABEL_GAP_PX, at[1]),
            text: bar.label(),
            scale: TEXT_SCALE,
            colour: colour::INK,
        },
    ]
}

/// The title, shortened from the left (`...` first) to fit the image's width.
fn fitted_title(title: &str) -> String {
    let advance = f64::from(bitmap_font::ADVANCE * TITLE_TEXT_SCALE);
    let max_chars = ((WIDTH_PX - 2.0 * SIDE_PX) / advance) as usize;
    let n = title.chars().count();
    if n <= max_chars {
        return title.to_owned();
    }
    let tail: String = title.chars().skip(n + 3 - max_chars).collect();
    format!("...{tail}")
}

impl Picture {
    /// Adds a shape.
    pub fn push(&mut self, shape: Shape, role: Role) {
        self.shapes.push((shape, role));
    }

    /// The world rectangle the plot shows: the bounding box of the framed shapes with a small
    /// margin; 1 m × 1 m at the origin when nothing is framed.
    pub fn view(&self) -> View {
        let mut min = [f64::INFINITY; 2];
        let mut max = [f64::NEG_INFINITY; 2];
        let framed = self.shapes.iter().filter(|(_, r)| *r == Role::Framed);
        for p in framed.flat_map(|(s, _)| frame_points(s)) {
            if p[0].is_finite() && p[1].is_finite() {
                for k in 0..2 {
                    min[k] = min[k].min(p[k]);
                    max[k] = max[k].max(p[k]);
                }
            }
        }
        if !min[0].is_finite() {
            return View {
                min: [0.0, 0.0],
                max: [1.0, 1.0],
            };
        }
        let span = (max[0] - min[0]).max(max[1] - min[1]);
        let margin = (FRAME_MARGIN_SHARE * span).max(MIN_FRAME_MARGIN_M);
        View {
            min: [min[0] - margin, min[1] - margin],
            max: [max[0] + margin, max[1] + margin],
        }
    }

    /// Where the plot, scale bar and legend go.
    pub fn layout(&self) -> Layout {
        let view = self.view();
        let [sx, sy] = view.span();
        let plot_room = WIDTH_PX - 2.0 * SIDE_PX;
        let scale = (plot_room / sx).min(MAX_PLOT_HEIGHT_PX / sy);
        let left = SIDE_PX + 0.5 * (plot_room - sx * scale);
        let plot = [
            left,
            TITLE_BAND_PX,
            left + sx * scale,
            TITLE_BAND_PX + sy * scale,
        ];
        let metres = round_length(SCALE_BAR_SHARE * sx);
        let scale_bar = ScaleBar {
            metres,
            px: metres * scale,
        };
        let mut widths = vec![slot_width(scale_bar.px, &scale_bar.label())];
        widths.extend(self.legend.iter().map(|e| slot_width(MARK_PX, &e.label)));
        let (at, bottom) = flow(&widths, plot[3] + FOOTER_GAP_PX);
        Layout {
            view,
            scale,
            plot,
            size: [WIDTH_PX, (bottom + FOOTER_END_PX).ceil()],
            scale_bar,
            scale_bar_at: at[0],
            legend_at: at[1..].to_vec(),
        }
    }

    /// The shapes' primitives (drawn clipped to the plot) and the rest: border, title, scale
    /// bar, legend.
    fn prims(&self, l: &Layout) -> (Vec<Prim>, Vec<Prim>) {
        let plot: Vec<Prim> = self.shapes.iter().map(|(s, _)| shape_prim(l, s)).collect();
        let [x0, y0, x1, y1] = l.plot;
        let mut overlay = vec![
            Prim::Path {
                points: vec![(x0, y0), (x1, y0), (x1, y1), (x0, y1)],
                closed: true,
                colour: colour::BORDER,
                width: 1.0,
            },
            Prim::Text {
                at: (SIDE_PX, TITLE_TOP_PX),
                text: fitted_title(&self.title),
                scale: TITLE_TEXT_SCALE,
                colour: colour::INK,
            },
        ];
        overlay.extend(scale_bar_prims(l.scale_bar_at, &l.scale_bar));
        for (e, at) in self.legend.iter().zip(&l.legend_at) {
            overlay.push(mark_prim(*at, e));
            overlay.push(Prim::Text {
                at: (at[0] + MARK_PX + LABEL_GAP_PX, at[1]),
                text: e.label.clone(),
                scale: TEXT_SCALE,
                colour: colour::INK,
            });
        }
        (plot, overlay)
    }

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

fn svg_colour(c: Rgb) -> String {
    format!("rgb({},{},{})", c.0, c.1, c.2)
}

/// Appends one primitive as SVG.
fn svg_prim(s: &mut String, p: &Prim) {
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
fn png_prim(pm: &mut tiny_skia::Pixmap, p: &Prim, clip: Option<&tiny_skia::Mask>) {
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
fn pixel_rect(r: &[f64; 4]) -> Option<tiny_skia::Rect> {
    let (x0, y0) = (r[0].floor(), r[1].floor());
    let x1 = (r[0] + r[2]).round().max(x0 + 1.0);
    let y1 = (r[1] + r[3]).round().max(y0 + 1.0);
    tiny_skia::Rect::from_ltrb(x0 as f32, y0 as f32, x1 as f32, y1 as f32)
}

fn xml_escape(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ellipse_axes_of_a_rotated_covariance() {
        // σ = (2, 1) rotated by 30°.
        let t = 30f64.to_radians();
        let (s, c) = t.sin_cos();
        let (l1, l2) = (4.0, 1.0);
        let cov = [
            [l1 * c * c + l2 * s * s, (l1 - l2) * s * c],
            [(l1 - l2) * s * c, l1 * s * s + l2 * c * c],
        ];
        let (a, b, ang) = ellipse_axes(&cov, 1.0);
        assert!((a - 2.0).abs() < 1e-12 && (b - 1.0).abs() < 1e-12);
        assert!((ang - t).abs() < 1e-12);
    }

    #[test]
    fn round_lengths_are_one_two_or_five_times_a_power_of_ten() {
        assert_eq!(round_length(1.0), 1.0);
        assert_eq!(round_length(1.3), 1.0);
        assert_eq!(round_length(1.6), 2.0);
        // 2 and 5 meet at √10 ≈ 3.16.
        assert_eq!(round_length(3.1), 2.0);
        assert_eq!(round_length(3.4), 5.0);
        assert_eq!(round_length(8.0), 10.0);
        assert_eq!(round_length(9.0), 10.0);
        assert_eq!(round_length(42.0), 50.0);
        assert_eq!(round_length(0.3), 0.2);
        assert_eq!(round_length(0.04), 0.05);
        let label = |m: f64| ScaleBar { metres: m, px: 0.0 }.label();
        assert_eq!(label(10.0), "10 m");
        assert_eq!(label(0.5), "0.5 m");
        assert_eq!(label(0.05), "0.05 m");
    }

    /// A square room 10 m × 8 m with a path inside and odometry that drifts 100 m away.
    fn room_with_drifting_odometry() -> Picture {
        let mut p = Picture {
            title: "room <test> & more".into(),
            ..Picture::default()
        };
        p.push(
            Shape::Cells {
                origin: [-0.5, -0.5],
                resolution: 0.05,
                runs: vec![CellRun {
                    row: 0,
                    col: 0,
                    len: 20,
                }],
                colour: colour::GRID,
            },
            Role::Framed,
        );
        let corners = [[0.0, 0.0], [10.0, 0.0], [10.0, 8.0], [0.0, 8.0]];
        for k in 0..4 {
            p.push(
                Shape::Line {
                    a: corners[k],
                    b: corners[(k + 1) % 4],
                    colour: colour::MAP,
                    width: stroke::MAP,
                },
                Role::Framed,
            );
        }
        p.push(
            Shape::Polyline {
                points: vec![[1.0, 1.0], [9.0, 1.0], [9.0, 7.0]],
                colour: colour::ODOMETRY,
                width: stroke::PATH,
            },
            Role::Context,
        );
        p.push(
            Shape::Polyline {
                points: vec![[1.0, 1.0], [100.0, 60.0], [120.0, -40.0]],
                colour: colour::ODOMETRY,
                width: stroke::PATH,
            },
            Role::Context,
        );
        p.push(
            Shape::Polyline {
                points: vec![[1.0, 1.0], [9.0, 1.0], [9.0, 7.5]],
                colour: colour::ESTIMATE,
                width: stroke::ESTIMATE,
            },
            Role::Framed,
        );
        p.push(
            Shape::Ellipse {
                centre: [9.0, 7.5],
                covariance: [[400.0, 0.0], [0.0, 100.0]],
                sigmas: 3.0,
                colour: colour::ELLIPSE,
            },
            Role::Framed,
        );
        p.legend = vec![
            LegendEntry::new("occupied cells", colour::GRID, Mark::Swatch),
            LegendEntry::new("map segments", colour::MAP, Mark::Line(stroke::MAP)),
            LegendEntry::new("estimated path", colour::ESTIMATE, Mark::Line(1.6)),
            LegendEntry::new("wheel odometry", colour::ODOMETRY, Mark::Line(1.2)),
            LegendEntry::new("pose 3-sigma", colour::ELLIPSE, Mark::Ring),
        ];
        p
    }

    #[test]
    fn frame_holds_the_map_and_path_not_the_odometry_excursion() {
        let p = room_with_drifting_odometry();
        let v = p.view();
        for (shape, role) in &p.shapes {
            if *role == Role::Framed {
                assert!(
                    frame_points(shape).iter().all(|q| v.distance(*q) == 0.0),
                    "{shape:?}"
                );
            }
        }
        // The grid's first cell starts at (−0.5, −0.5); the margin is 3 % of 10.5 m.
        let margin = 0.03 * 10.5;
        assert!((v.min[0] - (-0.5 - margin)).abs() < 1e-9, "{v:?}");
        assert!((v.max[0] - (10.0 + margin)).abs() < 1e-9, "{v:?}");
        assert!((v.max[1] - (8.0 + margin)).abs() < 1e-9, "{v:?}");
        assert!(v.distance([100.0, 60.0]) > 80.0);
        // The plot spans the image's width on the room alone: ~110 px/m, not ~9.
        let l = p.layout();
        assert!(l.scale > 100.0, "{}", l.scale);
        assert!((l.plot[2] - l.plot[0] - (v.max[0] - v.min[0]) * l.scale).abs() < 1e-6);
    }

    #[test]
    fn scale_bar_is_round_and_as_long_as_its_metres() {
        let l = room_with_drifting_odometry().layout();
        // 1/5 of an 11.1 m wide plot: 2.2 m, rounded to 2 m.
        assert_eq!(l.scale_bar.metres, 2.0);
        assert_eq!(l.scale_bar.label(), "2 m");
        assert!((l.scale_bar.px - 2.0 * l.scale).abs() < 1e-9);
        let (a, _) = l.px([0.0, 0.0]);
        let (b, _) = l.px([2.0, 0.0]);
        assert!((b - a - l.scale_bar.px).abs() < 1e-9);
        let plot_w = l.plot[2] - l.plot[0];
        let share = l.scale_bar.px / plot_w;
        assert!((0.1..=0.35).contains(&share), "{share}");
    }

    #[test]
    fn svg_has_every_legend_entry_the_scale_and_a_clipped_plot() {
        let p = room_with_drifting_odometry();
        let svg = p.to_svg();
        let texts: Vec<&str> = svg
            .lines()
            .filter(|l| l.starts_with("<text"))
            .filter_map(|l| l.split('>').nth(1))
            .filter_map(|t| t.strip_suffix("</text"))
            .collect();
        for e in &p.legend {
            assert!(texts.contains(&e.label.as_str()), "{}: {texts:?}", e.label);
        }
        assert!(texts.contains(&"2 m"), "{texts:?}");
        assert!(texts.contains(&"room &lt;test&gt; &amp; more"), "{texts:?}");
        let (plot_part, _) = svg.split_once("</g>").unwrap();
        assert!(plot_part.contains("clip-path=\"url(#plot)\""));
        // The shapes, all inside the clipped group: 4 segments, 3 paths, the ellipse.
        assert_eq!(plot_part.matches("<polyline").count(), 7);
        assert_eq!(plot_part.matches("<polygon").count(), 1);
        assert_eq!(plot_part.matches("<path").count(), 1);
    }

    #[test]
    fn png_decodes_at_the_layout_size_and_is_the_same_twice() {
        let p = room_with_drifting_odometry();
        let a = p.to_png().unwrap();
        let b = p.to_png().unwrap();
        assert_eq!(a, b);
        let img = tiny_skia::Pixmap::decode_png(&a).unwrap();
        let l = p.layout();
        assert_eq!(img.width(), l.size[0] as u32);
        assert_eq!(img.height(), l.size[1] as u32);
        // Text was drawn: the title's first glyph ('r') has ink in the title band.
        let ink = |x: u32, y: u32| img.pixel(x, y).unwrap().red() < 128;
        let title = (0..40).any(|dx| (0..21).any(|dy| ink(SIDE_PX as u32 + dx, 14 + dy)));
        assert!(title);
        // Nothing outside the plot from the odometry: the image's right margin stays white.
        let right = l.plot[2] as u32 + 3;
        assert!((l.plot[1] as u32..l.plot[3] as u32).all(|y| !ink(right, y)));
        let dir = std::env::temp_dir().join(format!("fsg-picture-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let file = dir.join("p.png");
        p.save_png(&file).unwrap();
        assert_eq!(std::fs::read(&file).unwrap(), a);
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
