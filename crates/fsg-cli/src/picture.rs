//! Pictures of a run: map segments, trajectories, covariance ellipses and true walls, drawn
//! once as a list of shapes and rendered both to SVG (for the results page) and PNG (for a
//! quick look), so the two always agree.

use std::fmt::Write as _;
use std::path::Path;

/// An RGB colour.
#[derive(Debug, Clone, Copy)]
pub struct Rgb(pub u8, pub u8, pub u8);

/// Colours used across the pictures.
pub mod colour {
    use super::Rgb;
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
}

/// A picture: shapes, a title and a legend.
#[derive(Debug, Clone, Default)]
pub struct Picture {
    /// Title at the top.
    pub title: String,
    /// Shapes, drawn in order.
    pub shapes: Vec<Shape>,
    /// Legend entries.
    pub legend: Vec<(String, Rgb)>,
}

const WIDTH_PX: f64 = 1000.0;
const MARGIN_PX: f64 = 30.0;

struct Frame {
    min: [f64; 2],
    scale: f64,
    height: f64,
}

impl Frame {
    fn px(&self, p: [f64; 2]) -> (f64, f64) {
        (
            MARGIN_PX + (p[0] - self.min[0]) * self.scale,
            self.height - MARGIN_PX - (p[1] - self.min[1]) * self.scale,
        )
    }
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

impl Picture {
    fn frame(&self) -> Frame {
        let mut min = [f64::INFINITY; 2];
        let mut max = [f64::NEG_INFINITY; 2];
        let mut add = |p: [f64; 2]| {
            if p[0].is_finite() && p[1].is_finite() {
                for k in 0..2 {
                    min[k] = min[k].min(p[k]);
                    max[k] = max[k].max(p[k]);
                }
            }
        };
        for s in &self.shapes {
            match s {
                Shape::Line { a, b, .. } => {
                    add(*a);
                    add(*b);
                }
                Shape::Polyline { points, .. } => points.iter().for_each(|p| add(*p)),
                Shape::Ellipse { centre, .. } => add(*centre),
            }
        }
        if !min[0].is_finite() {
            min = [0.0, 0.0];
            max = [1.0, 1.0];
        }
        let span = (max[0] - min[0]).max(max[1] - min[1]).max(1e-3);
        let scale = (WIDTH_PX - 2.0 * MARGIN_PX) / span;
        let height = (max[1] - min[1]) * scale + 2.0 * MARGIN_PX + 40.0;
        Frame { min, scale, height }
    }

    /// The picture as an SVG document.
    pub fn to_svg(&self) -> String {
        let f = self.frame();
        let mut s = String::new();
        let _ = writeln!(
            s,
            r#"<svg xmlns="http://www.w3.org/2000/svg" width="{w}" height="{h:.0}" viewBox="0 0 {w} {h:.0}">"#,
            w = WIDTH_PX,
            h = f.height
        );
        let _ = writeln!(s, r#"<rect width="100%" height="100%" fill="white"/>"#);
        let col = |c: Rgb| format!("rgb({},{},{})", c.0, c.1, c.2);
        for shape in &self.shapes {
            match shape {
                Shape::Line {
                    a,
                    b,
                    colour,
                    width,
                } => {
                    let (x1, y1) = f.px(*a);
                    let (x2, y2) = f.px(*b);
                    let _ = writeln!(
                        s,
                        r#"<line x1="{x1:.2}" y1="{y1:.2}" x2="{x2:.2}" y2="{y2:.2}" stroke="{}" stroke-width="{width}" stroke-linecap="round"/>"#,
                        col(*colour)
                    );
                }
                Shape::Polyline {
                    points,
                    colour,
                    width,
                } => {
                    let mut d = String::new();
                    for p in points {
                        let (x, y) = f.px(*p);
                        let _ = write!(d, "{x:.2},{y:.2} ");
                    }
                    let _ = writeln!(
                        s,
                        r#"<polyline points="{d}" fill="none" stroke="{}" stroke-width="{width}"/>"#,
                        col(*colour)
                    );
                }
                Shape::Ellipse {
                    centre,
                    covariance,
                    sigmas,
                    colour,
                } => {
                    let (a, b, ang) = ellipse_axes(covariance, *sigmas);
                    let (x, y) = f.px(*centre);
                    let _ = writeln!(
                        s,
                        r#"<ellipse cx="{x:.2}" cy="{y:.2}" rx="{:.2}" ry="{:.2}" transform="rotate({:.2} {x:.2} {y:.2})" fill="none" stroke="{}" stroke-width="1"/>"#,
                        a * f.scale,
                        b * f.scale,
                        -ang.to_degrees(),
                        col(*colour)
                    );
                }
            }
        }
        let _ = writeln!(
            s,
            r#"<text x="{MARGIN_PX}" y="20" font-family="sans-serif" font-size="16">{}</text>"#,
            xml_escape(&self.title)
        );
        for (i, (label, c)) in self.legend.iter().enumerate() {
            let y = f.height - 12.0;
            let x = MARGIN_PX + 190.0 * i as f64;
            let _ = writeln!(
                s,
                r#"<line x1="{x}" y1="{y}" x2="{}" y2="{y}" stroke="{}" stroke-width="3"/><text x="{}" y="{}" font-family="sans-serif" font-size="12">{}</text>"#,
                x + 20.0,
                col(*c),
                x + 25.0,
                y + 4.0,
                xml_escape(label)
            );
        }
        // Scale bar: 1 m.
        let y = 32.0;
        let x0 = WIDTH_PX - MARGIN_PX - f.scale;
        let _ = writeln!(
            s,
            r#"<line x1="{x0:.1}" y1="{y}" x2="{:.1}" y2="{y}" stroke="black" stroke-width="2"/><text x="{x0:.1}" y="{}" font-family="sans-serif" font-size="11">1 m</text>"#,
            WIDTH_PX - MARGIN_PX,
            y - 4.0
        );
        s.push_str("</svg>\n");
        s
    }

    /// Renders the shapes (without text) into a PNG file.
    pub fn save_png(&self, path: &Path) -> Result<(), String> {
        use tiny_skia::{Color, Paint, PathBuilder, Pixmap, Stroke, Transform};
        let f = self.frame();
        let mut pm = Pixmap::new(WIDTH_PX as u32, f.height.ceil() as u32)
            .ok_or_else(|| "picture too large".to_string())?;
        pm.fill(Color::WHITE);
        let paint = |c: Rgb| {
            let mut p = Paint::default();
            p.set_color_rgba8(c.0, c.1, c.2, 255);
            p.anti_alias = true;
            p
        };
        let stroke = |w: f32| Stroke {
            width: w,
            ..Stroke::default()
        };
        for shape in &self.shapes {
            let mut pb = PathBuilder::new();
            let (c, w) = match shape {
                Shape::Line {
                    a,
                    b,
                    colour,
                    width,
                } => {
                    let (x1, y1) = f.px(*a);
                    let (x2, y2) = f.px(*b);
                    pb.move_to(x1 as f32, y1 as f32);
                    pb.line_to(x2 as f32, y2 as f32);
                    (*colour, *width)
                }
                Shape::Polyline {
                    points,
                    colour,
                    width,
                } => {
                    for (i, p) in points.iter().enumerate() {
                        let (x, y) = f.px(*p);
                        if i == 0 {
                            pb.move_to(x as f32, y as f32);
                        } else {
                            pb.line_to(x as f32, y as f32);
                        }
                    }
                    (*colour, *width)
                }
                Shape::Ellipse {
                    centre,
                    covariance,
                    sigmas,
                    colour,
                } => {
                    let (a, b, ang) = ellipse_axes(covariance, *sigmas);
                    let (sa, ca) = ang.sin_cos();
                    for k in 0..=48 {
                        let t = k as f64 / 48.0 * std::f64::consts::TAU;
                        let (ex, ey) = (a * t.cos(), b * t.sin());
                        let p = [centre[0] + ca * ex - sa * ey, centre[1] + sa * ex + ca * ey];
                        let (x, y) = f.px(p);
                        if k == 0 {
                            pb.move_to(x as f32, y as f32);
                        } else {
                            pb.line_to(x as f32, y as f32);
                        }
                    }
                    (*colour, 1.0)
                }
            };
            if let Some(path) = pb.finish() {
                pm.stroke_path(&path, &paint(c), &stroke(w), Transform::identity(), None);
            }
        }
        pm.save_png(path)
            .map_err(|e| format!("{}: {e}", path.display()))
    }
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
    fn svg_contains_every_shape() {
        let p = Picture {
            title: "a < b".into(),
            shapes: vec![
                Shape::Line {
                    a: [0.0, 0.0],
                    b: [1.0, 1.0],
                    colour: colour::MAP,
                    width: 2.0,
                },
                Shape::Polyline {
                    points: vec![[0.0, 0.0], [2.0, 0.5]],
                    colour: colour::ESTIMATE,
                    width: 1.0,
                },
                Shape::Ellipse {
                    centre: [1.0, 0.0],
                    covariance: [[0.01, 0.0], [0.0, 0.04]],
                    sigmas: 3.0,
                    colour: colour::ELLIPSE,
                },
            ],
            legend: vec![("map".into(), colour::MAP)],
        };
        let svg = p.to_svg();
        assert_eq!(svg.matches("<line").count(), 3); // shape + legend + scale bar
        assert!(svg.contains("<polyline") && svg.contains("<ellipse") && svg.contains("a &lt; b"));
        let dir = std::env::temp_dir().join(format!("fsg-picture-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let png = dir.join("p.png");
        p.save_png(&png).unwrap();
        let bytes = std::fs::read(&png).unwrap();
        assert_eq!(&bytes[1..4], b"PNG");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
