//! A bump as MuJoCo's height field (issue 10): SPEC's Gaussian sampled on a square grid of
//! stated resolution, as the inner offset surface at the tip sphere's radius so that the
//! sphere's penetration is the tip point's. MuJoCo collides a sphere with the field's
//! triangular prisms (each the convex hull of one triangle and its foot), one contact per
//! prism the sphere reaches: where the sphere straddles a cell edge it has two or more
//! contacts, each a spring of SPEC's stiffness (`mujoco_agreement` measures what that does).

use std::fmt::Write;

use nalgebra::Vector3;

use crate::surface::{Bump, Surface};

/// Grid spacing of a bump's height field, m.
pub const HFIELD_RESOLUTION_M: f64 = 2e-3;

/// Depth of the height field's solid below its lowest point, m.
const BASE_DEPTH_M: f64 = 0.05;

/// Heights on an `n × n` grid over a square of half-size `half` centred at `center`; row `i`
/// at `y = center.y − half + i·h`, column `j` at `x = center.x − half + j·h`.
#[derive(Debug, Clone, PartialEq)]
pub struct HeightField {
    pub center: [f64; 2],
    pub half: f64,
    pub n: usize,
    pub heights: Vec<f64>,
}

impl HeightField {
    /// `bump`'s inner offset surface at distance `tip_radius`, sampled every `resolution` m
    /// over the square of half-size `half` around its centre.
    pub fn of_bump(bump: &Bump, tip_radius: f64, half: f64, resolution: f64) -> Self {
        let n = (2.0 * half / resolution).ceil() as usize + 1;
        let h = 2.0 * half / (n - 1) as f64;
        let [cx, cy] = bump.center_xy;
        let mut heights = Vec::with_capacity(n * n);
        for i in 0..n {
            for j in 0..n {
                let (x, y) = (cx - half + j as f64 * h, cy - half + i as f64 * h);
                heights.push(offset_height(bump, tip_radius, x, y));
            }
        }
        Self {
            center: bump.center_xy,
            half,
            n,
            heights,
        }
    }

    fn range(&self) -> (f64, f64) {
        self.heights
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), &z| {
                (lo.min(z), hi.max(z))
            })
    }

    /// Where the geom goes: MuJoCo puts the field's lowest sample at the geom's height.
    pub fn geom_pos(&self) -> Vector3<f64> {
        Vector3::new(self.center[0], self.center[1], self.range().0)
    }

    /// The `<hfield>` asset named `name`. MuJoCo scales the samples to `[0, 1]` of its
    /// elevation size, and its `elevation` rows run from `+y` down.
    pub fn asset(&self, name: &str) -> String {
        let (lo, hi) = self.range();
        let span = hi - lo;
        let mut xml = format!(
            "<hfield name=\"{name}\" nrow=\"{n}\" ncol=\"{n}\" size=\"{h} {h} {} {BASE_DEPTH_M}\" elevation=\"",
            span.max(1e-9),
            n = self.n,
            h = self.half
        );
        for i in (0..self.n).rev() {
            for j in 0..self.n {
                let z = self.heights[i * self.n + j] - lo;
                let _ = write!(xml, "{} ", if span > 0.0 { z / span } else { 0.0 });
            }
        }
        xml.pop();
        xml.push_str("\"/>");
        xml
    }
}

/// The height over `(x, y)` of the surface `tip_radius` inside `bump` along its normal: the
/// point `p − r n(p)` of the bump's graph that lies over `(x, y)`, found by fixed-point
/// iteration on its foot (it contracts: `r κ ≪ 1`).
fn offset_height(bump: &Bump, r: f64, x: f64, y: f64) -> f64 {
    let on_graph = |u: f64, v: f64| {
        let z = bump.height_at(u, v).unwrap_or(bump.base);
        let p = Vector3::new(u, v, z);
        (p, bump.normal(&p))
    };
    let (mut u, mut v) = (x, y);
    for _ in 0..20 {
        let (_, n) = on_graph(u, v);
        (u, v) = (x + r * n.x, y + r * n.y);
    }
    let (p, n) = on_graph(u, v);
    p.z - r * n.z
}

#[cfg(test)]
mod tests {
    use super::*;

    fn bump() -> Bump {
        Bump {
            center_xy: [0.6, 0.02],
            base: 0.2,
            height: 0.02,
            width: 0.05,
        }
    }

    /// The distance from `p` to the bump's graph, by a grid search refined ten times over.
    fn distance_to_graph(b: &Bump, p: &Vector3<f64>) -> f64 {
        let (mut u0, mut v0, mut span) = (p.x, p.y, 4e-3);
        let mut best = f64::INFINITY;
        for _ in 0..6 {
            let (mut bu, mut bv) = (u0, v0);
            for a in -10..=10 {
                for c in -10..=10 {
                    let (u, v) = (u0 + span * a as f64 / 10.0, v0 + span * c as f64 / 10.0);
                    let d = (Vector3::new(u, v, b.height_at(u, v).unwrap()) - p).norm();
                    if d < best {
                        (best, bu, bv) = (d, u, v);
                    }
                }
            }
            (u0, v0, span) = (bu, bv, span / 5.0);
        }
        best
    }

    #[test]
    fn samples_lie_one_tip_radius_inside_the_bump() {
        let b = bump();
        let r = 1e-3;
        let field = HeightField::of_bump(&b, r, 0.1, 0.01);
        assert_eq!(field.n, 21);
        for i in 0..field.n {
            for j in 0..field.n {
                let (x, y) = (0.5 + 0.01 * j as f64, -0.08 + 0.01 * i as f64);
                let p = Vector3::new(x, y, field.heights[i * field.n + j]);
                let d = distance_to_graph(&b, &p);
                assert!((d - r).abs() < 1e-8, "({x}, {y}): {d}");
                assert!(b.signed_distance(&p) < 0.0);
            }
        }
        // Far from the bump the offset is a plain shift down by r.
        assert!((offset_height(&b, r, 2.0, 2.0) - (0.2 - r)).abs() < 1e-12);
    }

    #[test]
    fn the_asset_lists_rows_from_plus_y_scaled_to_the_unit_range() {
        let field = HeightField {
            center: [0.0, 0.0],
            half: 1.0,
            n: 2,
            heights: vec![1.0, 1.25, 1.5, 2.0],
        };
        let xml = field.asset("f");
        assert!(xml.contains("size=\"1 1 1 0.05\""), "{xml}");
        assert!(xml.ends_with("elevation=\"0.5 1 0 0.25\"/>"), "{xml}");
        assert_eq!(field.geom_pos(), Vector3::new(0.0, 0.0, 1.0));
    }
}
