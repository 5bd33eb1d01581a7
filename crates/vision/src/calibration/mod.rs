//! Camera estimation from correspondences (SPEC §4 "Camera estimation"): base-frame positions of
//! the tool marker (from the kinematics) and their measured pixels give the camera pose
//! `p_c = R p_b + S` (4.30) with the intrinsics known.
//!
//! A linear estimate (the DLT for non-coplanar points, a plane homography for coplanar ones) seeds
//! a Levenberg–Marquardt refinement on the pixel reprojection error from several starts; the
//! estimate is rejected when two distinct minima explain the data about equally well.

mod linear;
mod minima;
mod refine;

use nalgebra::{Matrix2, Matrix3, Rotation3, SVector, Vector2, Vector3};
use thiserror::Error;

use super::camera::{CameraIntrinsics, CameraPose};
use minima::Minimum;

/// Fewest points for the 12-unknown DLT (non-coplanar points).
pub const MIN_POINTS_DLT: usize = 6;
/// Fewest points for the plane homography (coplanar points).
pub const MIN_POINTS_PLANAR: usize = 4;
/// Coplanar when the smallest singular value of the centred cloud is below this fraction of the
/// largest; collinear when the middle one is (in 3-D or in the image).
const FLAT_RATIO: f64 = 1e-3;
/// Smallest 3-D extent (largest distance between two points), m.
const MIN_EXTENT_M: f64 = 0.01;
/// Smallest image extent (largest distance between two pixels), px.
const MIN_IMAGE_EXTENT_PX: f64 = 3.0;
/// Multi-start rotations about each camera axis (deg), besides the linear estimate itself and
/// its depth-reversed twin.
const START_ANGLES_DEG: [f64; 7] = [30.0, -30.0, 60.0, -60.0, 90.0, -90.0, 180.0];

/// A base-frame point (the tool marker, from the kinematics) and its measured pixel.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Correspondence {
    /// `p_b`, base frame, m.
    pub point: Vector3<f64>,
    /// Measured image position `(u, v)`, px.
    pub pixel: Vector2<f64>,
}

/// The linear estimate that seeded the refinement (SPEC §4).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Method {
    /// Non-coplanar points: 12-unknown DLT on `x̃(r₃·p + s₃) = r₁·p + s₁`,
    /// `ỹ(r₃·p + s₃) = r₂·p + s₂`, `R = proj_SO3(A)`.
    Dlt,
    /// Coplanar points: plane homography `x̃ ≃ H (a₁, a₂, 1)`,
    /// `R = proj_SO3([λh₁, λh₂, λh₁×λh₂])·Eᵀ`, `S = λh₃ − R o`, both two-fold solutions tried.
    Planar,
}

/// An accepted camera estimate.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Estimate {
    /// `R̂, Ŝ` with `p_c = R̂ p_b + Ŝ`.
    pub pose: CameraPose,
    /// RMS reprojection error `√(mean ‖π(R̂ p + Ŝ) − pixel‖²)` over all points, px.
    pub reprojection_rms_px: f64,
    /// Which linear estimate the point set called for.
    pub method: Method,
    /// RMS of the best distinct second minimum the multi-start found (rotation > 1° from the
    /// best), px; `None` when every start converged to the best.
    pub runner_up_rms_px: Option<f64>,
    /// LM iterations of the start that reached the best minimum.
    pub iterations: usize,
}

/// Why no camera estimate was returned (SPEC §4: degenerate sets are rejected with a typed
/// error, and so is an estimate with a near-equal false minimum).
#[derive(Debug, Clone, Copy, PartialEq, Error)]
pub enum CalibrationError {
    /// Fewer points than the linear estimate needs: [`MIN_POINTS_PLANAR`] for coplanar
    /// points, [`MIN_POINTS_DLT`] for non-coplanar ones.
    #[error("too few points: got {got}, required {required}")]
    TooFewPoints {
        /// Points given.
        got: usize,
        /// Points the method needs.
        required: usize,
    },
    /// A point or pixel with a NaN or infinite coordinate.
    #[error("non-finite point or pixel at index {index}")]
    NonFinite {
        /// Index of the first such correspondence.
        index: usize,
    },
    /// The points cannot determine a camera: too small, collinear, coplanar where two layers
    /// were required, or a rank-deficient linear system; the measure says by how much.
    #[error("degenerate point set: {0}")]
    Degenerate(Degeneracy),
    /// A distinct second minimum within 2× of the best: the data cannot tell them apart.
    #[error("false minimum: a distinct minimum at {runner_up_px:.3} px is within 2x of the best at {best_px:.3} px")]
    FalseMinimum {
        /// RMS reprojection error of the best minimum, px.
        best_px: f64,
        /// RMS of the distinct runner-up, px.
        runner_up_px: f64,
    },
    /// No start reached a stationary point; `rms_px` is the lowest residual reached (∞ if none).
    #[error("refinement did not converge (lowest residual {rms_px:.3} px)")]
    NotConverged {
        /// The lowest RMS reprojection error reached, px.
        rms_px: f64,
    },
    /// The linear estimate puts points behind the camera: no camera sees them all.
    #[error("points lie behind the camera")]
    BehindCamera,
}

/// How a point set is degenerate, with the measure that decided it.
#[derive(Debug, Clone, Copy, PartialEq, Error)]
pub enum Degeneracy {
    /// The points span less than 1 cm (largest distance between two points).
    #[error("the points span {:.2} mm, required ≥ {:.0} mm", extent_m * 1e3, min_m * 1e3)]
    TooSmall {
        /// Largest distance between two points, m.
        extent_m: f64,
        /// The least extent accepted, m.
        min_m: f64,
    },
    /// The image points span less than 3 px.
    #[error("the image points span {extent_px:.2} px, required ≥ {min_px:.0} px")]
    ImageTooSmall {
        /// Largest distance between two pixels, px.
        extent_px: f64,
        /// The least extent accepted, px.
        min_px: f64,
    },
    /// The points lie on a line: `σ₂/σ₁` of the centred cloud below `limit`.
    #[error("the points are collinear: σ₂/σ₁ = {ratio:.2e} < {limit:.0e}")]
    Collinear {
        /// `σ₂/σ₁` of the centred 3-D cloud.
        ratio: f64,
        /// The ratio below which the set is collinear.
        limit: f64,
    },
    /// The image points lie on a line (a plane seen edge-on): `σ₂/σ₁` of the pixels below
    /// `limit`.
    #[error("the image points are collinear: σ₂/σ₁ = {ratio:.2e} < {limit:.0e}")]
    ImageCollinear {
        /// `σ₂/σ₁` of the centred pixels.
        ratio: f64,
        /// The ratio below which the image is collinear.
        limit: f64,
    },
    /// The points are coplanar (`σ₃/σ₁` below `limit`) where a non-coplanar set (two layers)
    /// was required ([`estimate_camera_from_layers`]).
    #[error(
        "the points are coplanar where two layers were required: σ₃/σ₁ = {ratio:.2e} < {limit:.0e}"
    )]
    Coplanar {
        /// `σ₃/σ₁` of the centred 3-D cloud.
        ratio: f64,
        /// The ratio below which the set is coplanar.
        limit: f64,
    },
    /// The stacked linear system has a null space of more than one dimension: its
    /// second-smallest singular value is `ratio` of the largest.
    #[error("the {method} system is rank-deficient: σ_(n−1)/σ₁ = {ratio:.2e}")]
    RankDeficient {
        /// The linear estimate whose system it is.
        method: Method,
        /// Second-smallest over largest singular value (NaN when not finite).
        ratio: f64,
    },
    /// The DLT's 3×3 block (`R` up to scale) is singular.
    #[error("the DLT's 3×3 block is singular (det = {determinant:.2e})")]
    SingularRotationBlock {
        /// Its determinant.
        determinant: f64,
    },
}

impl std::fmt::Display for Method {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Method::Dlt => "DLT",
            Method::Planar => "plane homography",
        })
    }
}

/// Estimates the camera pose from ≥ 6 non-coplanar (or ≥ 4 coplanar) correspondences
/// (SPEC §4 "Camera estimation").
///
/// 1. Validation: finite inputs; not too few; 3-D extent ≥ 1 cm and image extent ≥ 3 px; not
///    collinear (in 3-D or in the image). Coplanar when `σ₃/σ₁ < 1e-3` of the centred cloud.
/// 2. Linear estimate on `x̃ = x_im/f`: the DLT ([`Method::Dlt`]) or the plane homography
///    ([`Method::Planar`]).
/// 3. Levenberg–Marquardt on the pixel reprojection error over (rotation vector, S) from 23
///    starts about the points' centroid: the linear estimate, its depth-reversed twin (the
///    second solution of the planar two-fold ambiguity) and the linear estimate turned by ±30°,
///    ±60°, ±90°, 180° about each camera axis.
/// 4. The converged minima: best = lowest RMS; rejected with [`CalibrationError::FalseMinimum`]
///    when a minimum > 1° away has `rms < 2 · max(best, 0.05 px)` (the floor keeps the test
///    meaningful for exact data).
pub fn estimate_camera(
    intrinsics: &CameraIntrinsics,
    points: &[Correspondence],
) -> Result<Estimate, CalibrationError> {
    estimate(intrinsics, points, false, 1)
}

/// [`estimate_camera`] for a set collected in two or more layers (SPEC §4 pass (1): the
/// pattern at the start height and 50 mm higher): coplanar points are rejected with
/// [`Degeneracy::Coplanar`] instead of falling back on the plane homography, whose two-fold
/// ambiguity such a pass exists to avoid.
pub fn estimate_camera_from_layers(
    intrinsics: &CameraIntrinsics,
    points: &[Correspondence],
) -> Result<Estimate, CalibrationError> {
    estimate(intrinsics, points, true, 1)
}

/// [`estimate_camera`] (`layered`: [`estimate_camera_from_layers`]) with the multi-start
/// refinements shared among `threads` threads (scoped, joined before it returns; 1: this
/// thread alone). Each start is refined alone and the minima are compared in start order, so
/// the estimate is the same to the bit whatever `threads` is.
pub fn estimate_camera_on(
    intrinsics: &CameraIntrinsics,
    points: &[Correspondence],
    layered: bool,
    threads: usize,
) -> Result<Estimate, CalibrationError> {
    estimate(intrinsics, points, layered, threads)
}

fn estimate(
    intrinsics: &CameraIntrinsics,
    points: &[Correspondence],
    layered: bool,
    threads: usize,
) -> Result<Estimate, CalibrationError> {
    let base: Vec<Vector3<f64>> = points.iter().map(|c| c.point).collect();
    let (method, plane) = classify(points, &base, layered)?;
    let normalised: Vec<Vector2<f64>> = points
        .iter()
        .map(|c| intrinsics.pixel_to_normalised(&c.pixel))
        .collect();
    let linear = match method {
        Method::Dlt => linear::dlt(&normalised, &base)?,
        Method::Planar => linear::planar(&normalised, &base, &plane)?,
    };
    if base.iter().any(|p| !in_front(&linear, p)) {
        return Err(CalibrationError::BehindCamera);
    }

    let centre = linear.to_camera(&plane.origin);
    let starts: Vec<CameraPose> = starts(&linear, &plane)
        .map(|turn| {
            // Turn the scene about its centroid so that it stays in front of the camera.
            CameraPose {
                rotation: turn * linear.rotation,
                translation: centre - turn * (centre - linear.translation),
            }
        })
        .collect();
    let refined = refine_starts(intrinsics, points, &starts, threads);
    let mut minima = Vec::with_capacity(starts.len());
    let mut lowest_unconverged = f64::INFINITY;
    for r in refined.into_iter().flatten() {
        if r.converged {
            minima.push(Minimum {
                pose: r.pose,
                rms_px: r.rms_px,
                iterations: r.iterations,
            });
        } else {
            lowest_unconverged = lowest_unconverged.min(r.rms_px);
        }
    }
    let Some(selection) = minima::select(&minima) else {
        return Err(CalibrationError::NotConverged {
            rms_px: lowest_unconverged,
        });
    };
    let (best, runner_up) = selection?;
    Ok(Estimate {
        pose: best.pose,
        reprojection_rms_px: best.rms_px,
        method,
        runner_up_rms_px: runner_up,
        iterations: best.iterations,
    })
}

/// Each start refined, in start order: on `threads` threads, start `i` on thread
/// `i mod threads` (the refinements are independent; a thread's panic goes on here).
fn refine_starts(
    intrinsics: &CameraIntrinsics,
    points: &[Correspondence],
    starts: &[CameraPose],
    threads: usize,
) -> Vec<Option<refine::Refined>> {
    let threads = threads.clamp(1, starts.len().max(1));
    let share = |t: usize| -> Vec<(usize, Option<refine::Refined>)> {
        (t..starts.len())
            .step_by(threads)
            .map(|i| (i, refine::refine(intrinsics, points, starts[i])))
            .collect()
    };
    let mut refined: Vec<Option<refine::Refined>> = vec![None; starts.len()];
    let shares: Vec<_> = if threads == 1 {
        vec![share(0)]
    } else {
        std::thread::scope(|scope| {
            // A thread that cannot be started leaves its share to this one.
            let others: Vec<_> = (1..threads)
                .map(|t| {
                    std::thread::Builder::new()
                        .spawn_scoped(scope, move || share(t))
                        .map_err(|_| t)
                })
                .collect();
            let mut all = vec![share(0)];
            for other in others {
                match other {
                    Ok(handle) => match handle.join() {
                        Ok(part) => all.push(part),
                        Err(panic) => std::panic::resume_unwind(panic),
                    },
                    Err(t) => all.push(share(t)),
                }
            }
            all
        })
    };
    for (i, r) in shares.into_iter().flatten() {
        refined[i] = r;
    }
    refined
}

/// `z_c > 0` (false for NaN).
fn in_front(pose: &CameraPose, p: &Vector3<f64>) -> bool {
    pose.to_camera(p).z > 0.0
}

/// The multi-start rotations (camera frame, about the centroid): identity, the depth reversal,
/// then [`START_ANGLES_DEG`] about the camera x, y and z axes.
fn starts(linear: &CameraPose, plane: &linear::Plane) -> impl Iterator<Item = Matrix3<f64>> {
    let turns = (0..3).flat_map(|axis| {
        START_ANGLES_DEG.iter().map(move |deg| {
            Rotation3::from_scaled_axis(Vector3::ith(axis, deg.to_radians())).into_inner()
        })
    });
    [Matrix3::identity(), linear::depth_reversal(linear, plane)]
        .into_iter()
        .chain(turns)
}

/// Validates the set and chooses the linear method; returns the fitted plane (its origin is the
/// centroid the starts turn about). `layered`: coplanar points are an error.
fn classify(
    points: &[Correspondence],
    base: &[Vector3<f64>],
    layered: bool,
) -> Result<(Method, linear::Plane), CalibrationError> {
    if let Some(index) = points
        .iter()
        .position(|c| !(c.point.iter().chain(c.pixel.iter()).all(|v| v.is_finite())))
    {
        return Err(CalibrationError::NonFinite { index });
    }
    if points.len() < MIN_POINTS_PLANAR {
        return Err(CalibrationError::TooFewPoints {
            got: points.len(),
            required: if layered {
                MIN_POINTS_DLT
            } else {
                MIN_POINTS_PLANAR
            },
        });
    }
    let degenerate = |d| Err(CalibrationError::Degenerate(d));
    let extent_m = diameter(base.iter().copied());
    if extent_m < MIN_EXTENT_M {
        return degenerate(Degeneracy::TooSmall {
            extent_m,
            min_m: MIN_EXTENT_M,
        });
    }
    let extent_px = diameter(points.iter().map(|c| c.pixel));
    if extent_px < MIN_IMAGE_EXTENT_PX {
        return degenerate(Degeneracy::ImageTooSmall {
            extent_px,
            min_px: MIN_IMAGE_EXTENT_PX,
        });
    }
    let plane = linear::fit_plane(base);
    let ratio = |i: usize| plane.spread[i] / plane.spread[0];
    if ratio(1).is_nan() || ratio(1) < FLAT_RATIO {
        return degenerate(Degeneracy::Collinear {
            ratio: ratio(1),
            limit: FLAT_RATIO,
        });
    }
    let image_ratio = image_spread_ratio(points);
    if image_ratio.is_nan() || image_ratio < FLAT_RATIO {
        return degenerate(Degeneracy::ImageCollinear {
            ratio: image_ratio,
            limit: FLAT_RATIO,
        });
    }
    if ratio(2) < FLAT_RATIO {
        if layered {
            return degenerate(Degeneracy::Coplanar {
                ratio: ratio(2),
                limit: FLAT_RATIO,
            });
        }
        return Ok((Method::Planar, plane));
    }
    if points.len() < MIN_POINTS_DLT {
        return Err(CalibrationError::TooFewPoints {
            got: points.len(),
            required: MIN_POINTS_DLT,
        });
    }
    Ok((Method::Dlt, plane))
}

/// The largest distance between two of the points.
fn diameter<const D: usize>(points: impl Iterator<Item = SVector<f64, D>> + Clone) -> f64 {
    points
        .clone()
        .flat_map(|a| points.clone().map(move |b| (a - b).norm()))
        .fold(0.0, f64::max)
}

/// `σ₂/σ₁` of the centred pixels: near zero for collinear images (a plane seen edge-on).
fn image_spread_ratio(points: &[Correspondence]) -> f64 {
    let mean = points.iter().map(|c| c.pixel).sum::<Vector2<f64>>() / points.len() as f64;
    let scatter = points.iter().fold(Matrix2::zeros(), |acc, c| {
        let d = c.pixel - mean;
        acc + d * d.transpose()
    });
    let eigenvalues = scatter.symmetric_eigenvalues();
    let (small, large) = (eigenvalues.min().max(0.0), eigenvalues.max());
    small.sqrt() / large.sqrt()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// SPEC §1's default camera (yaw 0, tilt 15°, 2 m above T = (0.60, 0.025, 0.20)).
    fn spec_camera() -> CameraPose {
        let tilt = 15f64.to_radians();
        let base_from_camera = Rotation3::from_axis_angle(&Vector3::y_axis(), tilt)
            * Rotation3::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI);
        let centre =
            Vector3::new(0.60, 0.025, 0.20) - base_from_camera * Vector3::z() * (2.0 / tilt.cos());
        let rotation = base_from_camera.inverse().into_inner();
        CameraPose {
            rotation,
            translation: -(rotation * centre),
        }
    }

    #[test]
    fn the_depth_reversed_start_of_a_planar_set_converges_to_the_distinct_mirror_minimum() {
        let k = CameraIntrinsics::default();
        let truth = spec_camera();
        let points: Vec<Correspondence> = (0..25)
            .map(|i| {
                let point = Vector3::new(
                    0.55 + 0.025 * (i % 5) as f64,
                    -0.025 + 0.025 * (i / 5) as f64,
                    0.30,
                );
                Correspondence {
                    point,
                    pixel: truth.project(&k, &point).unwrap(),
                }
            })
            .collect();
        let base: Vec<Vector3<f64>> = points.iter().map(|c| c.point).collect();
        let (method, plane) = classify(&points, &base, false).unwrap();
        assert_eq!(method, Method::Planar);
        let normalised: Vec<Vector2<f64>> = points
            .iter()
            .map(|c| k.pixel_to_normalised(&c.pixel))
            .collect();
        let linear = linear::planar(&normalised, &base, &plane).unwrap();
        assert!(linear.rotation_error_deg(&truth) < 1e-6);

        let turn = linear::depth_reversal(&linear, &plane);
        let centre = linear.to_camera(&plane.origin);
        let start = CameraPose {
            rotation: turn * linear.rotation,
            translation: centre - turn * (centre - linear.translation),
        };
        let mirror = refine::refine(&k, &points, start).unwrap();
        assert!(mirror.converged);
        // A distinct minimum, near where the construction put it, with a residual the truth beats.
        let separation = mirror.pose.rotation_error_deg(&truth);
        assert!(separation > 10.0, "mirror {separation}° from the truth");
        assert!(mirror.pose.rotation_error_deg(&start) < 0.2 * separation);
        assert!(mirror.rms_px > 0.1, "mirror residual {} px", mirror.rms_px);
    }
}
