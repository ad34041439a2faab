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

mod prims;
mod render;
#[cfg(test)]
mod tests;

use crate::bitmap_font;

use prims::{frame_points, Prim};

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
}
