//! The static world: wall segments, with builders for notched polygons (rooms, corridors with
//! door recesses), boxes and polygonal pillars, and ray casting against them.

use nalgebra::Vector2;

/// A wall segment of the world (m). `id` is its index in [`World::walls`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Wall {
    /// First endpoint (m, world frame).
    pub a: Vector2<f64>,
    /// Second endpoint (m, world frame).
    pub b: Vector2<f64>,
    /// Index of the wall in [`World::walls`].
    pub id: u32,
}

impl Wall {
    /// Length (m).
    pub fn length(&self) -> f64 {
        (self.b - self.a).norm()
    }
}

/// A notch in one edge of a polygon built by [`World::add_notched_polygon`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Notch {
    /// Index of the edge (from corner `edge` to corner `edge + 1`).
    pub edge: usize,
    /// Distance of the notch's start from the edge's first corner (m).
    pub along: f64,
    /// Width of the notch along the edge (m).
    pub width: f64,
    /// Depth (m): positive to the right of the edge direction, negative to the left.
    pub depth: f64,
}

/// The world: wall segments only. Boxes and pillars are stored as their wall segments.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct World {
    /// The wall segments; `walls[i].id == i`.
    pub walls: Vec<Wall>,
}

#[inline]
fn cross(p: &Vector2<f64>, q: &Vector2<f64>) -> f64 {
    p.x * q.y - p.y * q.x
}

/// Distance along the ray `o + t d` (`d` a unit vector) to the segment from `a` with direction
/// `e = b − a`, if the ray hits it at `t > 1e-9`.
#[inline]
pub fn ray_segment(
    o: &Vector2<f64>,
    d: &Vector2<f64>,
    a: &Vector2<f64>,
    e: &Vector2<f64>,
) -> Option<f64> {
    let denom = cross(d, e);
    if denom.abs() < 1e-15 {
        return None; // parallel: a grazing ray sees no surface
    }
    let w = a - o;
    let t = cross(&w, e) / denom;
    let u = cross(&w, d) / denom;
    if t > 1e-9 && (0.0..=1.0).contains(&u) {
        Some(t)
    } else {
        None
    }
}

impl World {
    /// An empty world.
    pub fn new() -> Self {
        World::default()
    }

    /// Adds a wall from `a` to `b` (m) and returns its id.
    pub fn add_wall(&mut self, a: [f64; 2], b: [f64; 2]) -> u32 {
        let id = self.walls.len() as u32;
        self.walls.push(Wall {
            a: Vector2::new(a[0], a[1]),
            b: Vector2::new(b[0], b[1]),
            id,
        });
        id
    }

    /// Adds the walls of an open polyline through `points` (m).
    pub fn add_polyline(&mut self, points: &[[f64; 2]]) {
        for w in points.windows(2) {
            self.add_wall(w[0], w[1]);
        }
    }

    /// Adds a closed polygon through `corners` (m) whose edges carry rectangular `notches`
    /// (door recesses, alcoves, or, with the other sign, bumps such as pilasters).
    pub fn add_notched_polygon(&mut self, corners: &[[f64; 2]], notches: &[Notch]) {
        let n = corners.len();
        let mut pts: Vec<[f64; 2]> = Vec::with_capacity(n * 4 + 1);
        for i in 0..n {
            let a = Vector2::new(corners[i][0], corners[i][1]);
            let b = Vector2::new(corners[(i + 1) % n][0], corners[(i + 1) % n][1]);
            let len = (b - a).norm();
            let u = (b - a) / len;
            let right = Vector2::new(u.y, -u.x);
            pts.push(corners[i]);
            let mut edge: Vec<&Notch> = notches.iter().filter(|k| k.edge == i).collect();
            edge.sort_by(|p, q| p.along.total_cmp(&q.along));
            for k in edge {
                let p0 = a + u * k.along;
                let p1 = a + u * (k.along + k.width);
                let off = right * k.depth;
                for p in [p0, p0 + off, p1 + off, p1] {
                    pts.push([p.x, p.y]);
                }
            }
        }
        pts.push(corners[0]);
        self.add_polyline(&pts);
    }

    /// Adds a rectangular box of half-sizes `half` (m) centred at `center` (m), rotated by
    /// `angle` (rad).
    pub fn add_box(&mut self, center: [f64; 2], half: [f64; 2], angle: f64) {
        let (s, c) = angle.sin_cos();
        let corner = |x: f64, y: f64| [center[0] + c * x - s * y, center[1] + s * x + c * y];
        let (hx, hy) = (half[0], half[1]);
        let pts = [
            corner(-hx, -hy),
            corner(hx, -hy),
            corner(hx, hy),
            corner(-hx, hy),
            corner(-hx, -hy),
        ];
        self.add_polyline(&pts);
    }

    /// Adds a pillar: a regular polygon with `sides` sides inscribed in a circle of `radius`
    /// (m) around `center` (m).
    pub fn add_pillar(&mut self, center: [f64; 2], radius: f64, sides: usize) {
        let pts: Vec<[f64; 2]> = (0..=sides)
            .map(|k| {
                let a = std::f64::consts::TAU * (k % sides) as f64 / sides as f64;
                [center[0] + radius * a.cos(), center[1] + radius * a.sin()]
            })
            .collect();
        self.add_polyline(&pts);
    }

    /// The nearest wall hit by the ray from `origin` along the unit vector `dir`: its distance
    /// (m) and id. O(walls).
    pub fn cast(&self, origin: &Vector2<f64>, dir: &Vector2<f64>) -> Option<(f64, u32)> {
        let mut best: Option<(f64, u32)> = None;
        for w in &self.walls {
            if let Some(t) = ray_segment(origin, dir, &w.a, &(w.b - w.a)) {
                if best.is_none_or(|(bt, _)| t < bt) {
                    best = Some((t, w.id));
                }
            }
        }
        best
    }

    /// Distance along the ray from `origin` along unit `dir` to one given wall (m), if it hits.
    pub fn cast_wall(&self, origin: &Vector2<f64>, dir: &Vector2<f64>, wall: u32) -> Option<f64> {
        let w = self.walls.get(wall as usize)?;
        ray_segment(origin, dir, &w.a, &(w.b - w.a))
    }

    /// Axis-aligned bounds of the walls (m): (min, max).
    pub fn bounds(&self) -> (Vector2<f64>, Vector2<f64>) {
        let mut lo = Vector2::repeat(f64::INFINITY);
        let mut hi = Vector2::repeat(f64::NEG_INFINITY);
        for w in &self.walls {
            lo = lo.inf(&w.a).inf(&w.b);
            hi = hi.sup(&w.a).sup(&w.b);
        }
        (lo, hi)
    }

    /// Total length of the walls (m).
    pub fn total_length(&self) -> f64 {
        self.walls.iter().map(Wall::length).sum()
    }
}

/// Distance from point `p` to the segment `a`–`b` (m).
pub fn point_segment_distance(p: &Vector2<f64>, a: &Vector2<f64>, b: &Vector2<f64>) -> f64 {
    let e = b - a;
    let l2 = e.norm_squared();
    let t = if l2 > 0.0 {
        ((p - a).dot(&e) / l2).clamp(0.0, 1.0)
    } else {
        0.0
    };
    (a + e * t - p).norm()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rays_hit_the_nearest_wall() {
        let mut w = World::new();
        w.add_wall([2.0, -1.0], [2.0, 1.0]);
        w.add_wall([3.0, -1.0], [3.0, 1.0]);
        let o = Vector2::new(0.0, 0.0);
        let (t, id) = w.cast(&o, &Vector2::new(1.0, 0.0)).unwrap();
        assert!((t - 2.0).abs() < 1e-12 && id == 0);
        let d = Vector2::new(1.0, 1.0).normalize();
        assert!(w.cast(&o, &d).is_none());
        assert!(w.cast(&o, &Vector2::new(-1.0, 0.0)).is_none());
        assert!((w.cast_wall(&o, &Vector2::new(1.0, 0.0), 1).unwrap() - 3.0).abs() < 1e-12);
    }

    #[test]
    fn notched_polygon_is_closed() {
        let mut w = World::new();
        w.add_notched_polygon(
            &[[0.0, 0.0], [10.0, 0.0], [10.0, 5.0], [0.0, 5.0]],
            &[Notch {
                edge: 0,
                along: 2.0,
                width: 1.0,
                depth: 0.3,
            }],
        );
        assert_eq!(w.walls.len(), 8);
        for k in 0..w.walls.len() {
            let next = &w.walls[(k + 1) % w.walls.len()];
            assert!((w.walls[k].b - next.a).norm() < 1e-12);
        }
        // The notch of edge 0 (going +x) goes to the right, i.e. to −y: out of the room.
        let (lo, _) = w.bounds();
        assert!((lo.y + 0.3).abs() < 1e-12);
    }
}
