//! The ceiling camera's 8-bit frames (SPEC §1 Camera, §4 Images): a noisy constant background,
//! dark flat marker disks on the surface, the stylus and its bright spherical marker, drawn by
//! supersampled ray casting (perspective-correct and anti-aliased), optionally blurred, then
//! camera noise, clamped and rounded to `u8`.
//!
//! Each sample ray leaves the optical centre along `(x̃, ỹ, 1)` in camera coordinates, i.e.
//! along `Rᵀ·(x̃, ỹ, 1)` in the base frame, with `x̃ = (u − u₀)·s/f` (SPEC §4). The objects are
//! moved into camera coordinates once per frame (`p_c = R p_b + S`, (4.30)) so that the
//! per-sample work is a few multiply-adds; the geometry is the same.

mod draw;
mod normal;
mod pixels;
#[cfg(test)]
mod reuse;
mod shapes;
#[cfg(test)]
mod tests;
mod tool;

use nalgebra::Vector3;
use serde::{Deserialize, Serialize};
use visforce_vision::{CameraIntrinsics, CameraPose, GreyImage};

use crate::noise::Gaussian;
use draw::SampleGrid;

/// Supersampling is clamped to `1..=MAX_SUPERSAMPLING` per axis (a fixed-size stack table).
const MAX_SUPERSAMPLING: usize = 32;

/// Diameter of a path marker, m (8 mm, SPEC §4 Path): the renderer's default, and the unit of
/// the closest spacing of markers the scenario check allows with vision guidance.
pub const MARKER_DIAMETER_M: f64 = 0.008;

/// What the rendered frame looks like (SPEC §4 Images). Grey levels are 0–255.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct RenderConfig {
    /// Background grey level (the table top).
    pub background: f64,
    /// Camera noise σ, grey levels, added to every pixel after the objects and the blur.
    pub background_noise: f64,
    /// Grey level of the path markers (dark dots, SPEC §4 Path).
    pub marker_level: f64,
    /// Path marker diameter, m (8 mm, SPEC §4 Path).
    pub marker_diameter_m: f64,
    /// Grey level of the tool marker (bright, SPEC §1 Tool).
    pub tool_marker_level: f64,
    /// Tool marker (a sphere) diameter, m.
    pub tool_marker_diameter_m: f64,
    /// Grey level of the stylus body.
    pub tool_level: f64,
    /// Stylus radius, m.
    pub tool_radius_m: f64,
    /// Gaussian blur σ, px, applied before the noise; 0 turns it off.
    pub blur_sigma_px: f64,
    /// Samples per pixel along each axis (`s` gives `s×s` samples), clamped to 1–32.
    pub supersampling: usize,
}

impl Default for RenderConfig {
    /// Mid-grey table, σ = 2 grey levels of camera noise, 8 mm dark markers, a 12 mm bright
    /// tool marker on a 10 mm stylus, no blur, 8×8 samples per pixel: an 8 mm marker is
    /// only 3 px across at 2 m, and 4×4 samples leave up to 3 % error in its area and 0.045 px in
    /// its centroid, 8×8 1.4 % and 0.022 px (SPEC §4 Images).
    fn default() -> Self {
        Self {
            background: 150.0,
            background_noise: 2.0,
            marker_level: 40.0,
            marker_diameter_m: MARKER_DIAMETER_M,
            tool_marker_level: 250.0,
            tool_marker_diameter_m: 0.012,
            tool_level: 90.0,
            tool_radius_m: 0.005,
            blur_sigma_px: 0.0,
            supersampling: 8,
        }
    }
}

/// A path marker (SPEC §4 Path): a flat disk of diameter `marker_diameter_m` on the surface,
/// seen from either side.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MarkerDisk {
    /// Centre, base frame, m.
    pub center: Vector3<f64>,
    /// Normal of the disk's plane, base frame (any non-zero length).
    pub normal: Vector3<f64>,
}

/// The tool as the camera sees it (SPEC §1 Tool), base frame: a cylinder (the stylus, with
/// flat end caps) from `tip` up to `top` of radius `tool_radius_m`, and the bright spherical
/// marker centred at `marker`.
///
/// With SPEC §1's geometry (marker 5 cm below the flange on the stylus) a `top` at the flange
/// buries the 12 mm sphere in the 10 mm stylus: from the default camera only ≈ 29 % of it shows
/// and its blob centroid moves ≈ 1.1 px. `top = marker` shows the whole sphere.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ToolGeometry {
    /// The stylus tip, base frame, m.
    pub tip: Vector3<f64>,
    /// The other end of the stylus, base frame, m.
    pub top: Vector3<f64>,
    /// The tool marker's centre, base frame, m.
    pub marker: Vector3<f64>,
}

/// An inclusive run of columns in one row; empty when `lo > hi`.
#[derive(Debug, Clone, Copy)]
struct Span {
    lo: usize,
    hi: usize,
}

impl Span {
    const EMPTY: Span = Span {
        lo: usize::MAX,
        hi: 0,
    };

    fn is_empty(&self) -> bool {
        self.lo > self.hi
    }

    fn include(&mut self, lo: usize, hi: usize) {
        self.lo = self.lo.min(lo);
        self.hi = self.hi.max(hi);
    }
}

/// The frame renderer (SPEC §4 Images): configuration, intrinsics and preallocated workspace,
/// so that [`Renderer::render`] does not allocate.
#[derive(Debug, Clone)]
pub struct Renderer {
    config: RenderConfig,
    intrinsics: CameraIntrinsics,
    /// The frame before noise, grey levels.
    accum: Vec<f32>,
    /// The horizontally blurred frame (empty without blur).
    blur_tmp: Vec<f32>,
    /// Normalised blur kernel of `2·radius + 1` taps (empty without blur).
    kernel: Vec<f32>,
    /// Per row, the columns an object may have touched this frame.
    dirty: Vec<Span>,
    /// Per row, the columns the blur's vertical pass must write.
    dirty_blur: Vec<Span>,
    /// Per row, the columns of `accum` the last frame wrote (the rest holds the background).
    written: Vec<Span>,
    /// The background plus noise at every entry of the noise table (empty without noise).
    noisy_background: Vec<u8>,
}

impl Renderer {
    /// A renderer for `intrinsics` (SPEC §1 Camera) with `config` (SPEC §4 Images); allocates
    /// every buffer a frame needs. Out-of-range settings are made harmless: non-finite or
    /// negative sizes hide that object, a non-finite or non-positive blur σ or noise σ turns it
    /// off, and the blur radius is limited to the image size.
    pub fn new(config: RenderConfig, intrinsics: CameraIntrinsics) -> Self {
        let n = intrinsics.width.saturating_mul(intrinsics.height);
        let sigma = config.blur_sigma_px;
        let max_radius = intrinsics.width.max(intrinsics.height);
        let radius = if sigma.is_finite() && sigma > 0.0 {
            ((3.0 * sigma).ceil() as usize).min(max_radius)
        } else {
            0
        };
        let kernel = if radius > 0 {
            let taps: Vec<f64> = (0..=2 * radius)
                .map(|i| {
                    let x = i as f64 - radius as f64;
                    (-0.5 * (x / sigma).powi(2)).exp()
                })
                .collect();
            let sum: f64 = taps.iter().sum();
            taps.iter().map(|k| (k / sum) as f32).collect()
        } else {
            Vec::new()
        };
        Self {
            config,
            intrinsics,
            accum: vec![config.background as f32; n],
            blur_tmp: if radius > 0 { vec![0.0; n] } else { Vec::new() },
            kernel,
            dirty: vec![Span::EMPTY; intrinsics.height],
            dirty_blur: if radius > 0 {
                vec![Span::EMPTY; intrinsics.height]
            } else {
                Vec::new()
            },
            written: vec![Span::EMPTY; intrinsics.height],
            noisy_background: pixels::noisy_background(
                config.background as f32,
                config.background_noise as f32,
            ),
        }
    }

    /// The configuration in use.
    pub fn config(&self) -> &RenderConfig {
        &self.config
    }

    /// The intrinsics in use.
    pub fn intrinsics(&self) -> &CameraIntrinsics {
        &self.intrinsics
    }

    /// Renders one frame (SPEC §4 Images) seen from `pose` (SPEC §1 Camera, `p_c = R p_b + S`)
    /// into `out`: background, `markers` (painted in order), then the tool's body and marker
    /// (nearest hit per sample), each anti-aliased by `s×s` samples per pixel; then the blur,
    /// then `background_noise`·N(0, 1) on every pixel, clamped to 0–255 and rounded. The noise
    /// is read from a table of normal samples at offsets drawn for every row of every frame
    /// from a stream seeded by two draws from `noise`, so a seed fixes every frame.
    ///
    /// `out` should be `intrinsics.width × height`; another size is replaced by one (the only
    /// allocation). Objects behind the camera, with non-finite geometry or of zero size are
    /// skipped; one that straddles the camera plane is ray-cast over the whole image.
    pub fn render(
        &mut self,
        pose: &CameraPose,
        markers: &[MarkerDisk],
        tool: Option<&ToolGeometry>,
        noise: &mut Gaussian,
        out: &mut GreyImage,
    ) {
        let (w, h) = (self.intrinsics.width, self.intrinsics.height);
        if out.width() != w || out.height() != h {
            *out = GreyImage::new(w, h);
        }
        // Only what the last frame wrote is put back to the background (the rest still is).
        let background = self.config.background as f32;
        for (y, span) in self.written.iter_mut().enumerate() {
            if !span.is_empty() {
                self.accum[y * w + span.lo..=y * w + span.hi].fill(background);
                *span = Span::EMPTY;
            }
        }
        self.dirty.fill(Span::EMPTY);

        let k = &self.intrinsics;
        let scale = k.pixel_m / k.focal_m;
        let pose_ok = pose
            .rotation
            .iter()
            .chain(pose.translation.iter())
            .all(|v| v.is_finite());
        if pose_ok && scale.is_finite() && scale > 0.0 && k.u0.is_finite() && k.v0.is_finite() {
            let n = self.config.supersampling.clamp(1, MAX_SUPERSAMPLING);
            let mut offsets = [0.0; MAX_SUPERSAMPLING];
            for (i, o) in offsets.iter_mut().enumerate().take(n) {
                *o = (i as f64 + 0.5) / n as f64 - 0.5;
            }
            let grid = SampleGrid {
                n,
                offsets,
                scale,
                u0: k.u0,
                v0: k.v0,
            };
            for marker in markers {
                self.draw_marker(pose, marker, &grid);
            }
            if let Some(tool) = tool {
                self.draw_tool(pose, tool, &grid);
            }
        }

        self.blur();
        for (y, written) in self.written.iter_mut().enumerate() {
            let span = self.dirty[y];
            if !span.is_empty() {
                written.include(span.lo, span.hi);
            }
            if let Some(span) = self.dirty_blur.get(y).filter(|s| !s.is_empty()) {
                written.include(span.lo, span.hi);
            }
        }
        self.finish(noise, out);
    }
}
