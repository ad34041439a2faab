//! The picture as pixel primitives: shapes, legend marks, the scale bar and the title placed
//! by the layout, the same list for both renderers.

use crate::bitmap_font;

use super::*;

/// Semi-axes (m) and orientation (rad) of the σ-ellipse of a 2×2 covariance.
pub(super) fn ellipse_axes(c: &[[f64; 2]; 2], sigmas: f64) -> (f64, f64, f64) {
    let (a, b, d) = (c[0][0], c[0][1], c[1][1]);
    let tr = 0.5 * (a + d);
    let disc = (0.25 * (a - d) * (a - d) + b * b).sqrt();
    let l1 = (tr + disc).max(0.0);
    let l2 = (tr - disc).max(0.0);
    let angle = 0.5 * (2.0 * b).atan2(a - d);
    (sigmas * l1.sqrt(), sigmas * l2.sqrt(), angle)
}

/// The world points (m) that a shape puts into the frame.
pub(super) fn frame_points(shape: &Shape) -> Vec<[f64; 2]> {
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
pub(super) enum Prim {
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
pub(super) fn ellipse_points(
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
pub(super) fn shape_prim(l: &Layout, shape: &Shape) -> Prim {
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
pub(super) fn mark_prim(at: [f64; 2], e: &LegendEntry) -> Prim {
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
pub(super) fn scale_bar_prims(at: [f64; 2], bar: &ScaleBar) -> Vec<Prim> {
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
pub(super) fn fitted_title(title: &str) -> String {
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
    /// The shapes' primitives (drawn clipped to the plot) and the rest: border, title, scale
    /// bar, legend.
    pub(super) fn prims(&self, l: &Layout) -> (Vec<Prim>, Vec<Prim>) {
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
}
