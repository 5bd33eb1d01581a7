//! Perception (SPEC §4, Images): from the camera's grey image to blobs, the map of the path
//! markers, and frame after frame which markers are seen, lost or merged and where the tool
//! marker is.
//!
//! Per frame, [`Perception::detect`]:
//! 1. background level `b`: the median grey level (256-bin histogram, interpolated inside the
//!    median bin — robust to everything covering less than half the image);
//! 2. two masks: dark `I < b − Δ_dark` (path markers), bright `I > b + Δ_bright` (tool marker);
//! 3. the 8-connected components of both masks (two-pass labelling with union–find,
//!    `labelling.rs`);
//! 4. per component: pixel count, bounding box, border and opposite-polarity contact, and the
//!    intensity-weighted centroid `c = Σ wᵢ xᵢ / Σ wᵢ`, `w = |I − b|`, over the component grown
//!    by one pixel (see [`Blob::centroid`] for why);
//! 5. classification ([`BlobClass`]) by polarity, pixel count and elongation.
//!
//! [`MarkerMap::from_blobs`] orders the path markers of a first image; [`Tracker::update`]
//! associates every later frame's blobs with the map.
//!
//! Everything is allocated by the constructors: `detect` and `update` neither allocate nor panic.

mod background;
mod labelling;
mod map;
mod tracker;

use nalgebra::Vector2;
use thiserror::Error;

use super::GreyImage;
use labelling::Labeller;
pub use map::MarkerMap;
pub use tracker::{FrameReport, MarkerState, ToolObservation, Tracker};

/// Why perception refused a frame or a map.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum PerceptionError {
    /// The image is not the size [`Perception`] was built for.
    #[error("image is {}×{} px, expected {}×{}", got.0, got.1, expected.0, expected.1)]
    WrongImageSize {
        /// (width, height) the perception was built for.
        expected: (usize, usize),
        /// (width, height) of the image given.
        got: (usize, usize),
    },
    /// More connected components than the preallocated blob capacity
    /// ([`PerceptionConfig::max_blobs`]): the frame is unusable (noise, a wrong threshold).
    #[error("more than {limit} blobs in the image")]
    TooManyBlobs {
        /// The capacity.
        limit: usize,
    },
    /// Too few path markers to make a path.
    #[error("{found} path marker(s) found, at least {required} required")]
    TooFewMarkers {
        /// Path markers found.
        found: usize,
        /// The minimum.
        required: usize,
    },
    /// More path markers than a [`MarkerMap`] holds ([`MarkerMap::CAPACITY`]).
    #[error("{found} path markers found, at most {limit} supported")]
    TooManyMarkers {
        /// Path markers found.
        found: usize,
        /// The capacity.
        limit: usize,
    },
    /// A configuration value or image size is invalid.
    #[error("perception parameter {name} = {value}: {requirement}")]
    InvalidParameter {
        /// The field.
        name: &'static str,
        /// Its value.
        value: f64,
        /// What is required.
        requirement: &'static str,
    },
}

/// Whether a blob is darker or brighter than the background.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Polarity {
    /// Below `b − Δ_dark`: path markers.
    Dark,
    /// Above `b + Δ_bright`: the tool marker.
    Bright,
}

/// What a blob is taken to be, from its polarity, pixel count `n` and elongation, with `A` the
/// expected area `π d²/4` of a marker of that polarity.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum BlobClass {
    /// Dark, `min_area_factor·A ≤ n ≤ merged_area_factor·A`, round.
    PathMarker,
    /// Bright, same size rule with the tool marker's `A`.
    ToolMarker,
    /// Up to `max_area_factor·A`, but larger than `merged_area_factor·A` or elongated: two or
    /// more markers (or a marker and something else) that touch in the image.
    Merged,
    /// Too small (a speck) or too large (the arm, a shadow) to be a marker.
    Unknown,
}

/// An axis-aligned pixel rectangle, bounds inclusive.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct PixelBox {
    /// Leftmost column.
    pub x_min: usize,
    /// Top row.
    pub y_min: usize,
    /// Rightmost column.
    pub x_max: usize,
    /// Bottom row.
    pub y_max: usize,
}

impl PixelBox {
    /// Columns spanned.
    pub fn width(&self) -> usize {
        self.x_max - self.x_min + 1
    }

    /// Rows spanned.
    pub fn height(&self) -> usize {
        self.y_max - self.y_min + 1
    }

    /// Whether the point lies within the box's pixels (their edges at ±½) grown by `margin` px.
    pub fn contains(&self, point: &Vector2<f64>, margin: f64) -> bool {
        let m = 0.5 + margin;
        point.x >= self.x_min as f64 - m
            && point.x <= self.x_max as f64 + m
            && point.y >= self.y_min as f64 - m
            && point.y <= self.y_max as f64 + m
    }
}

/// One connected component of the dark or bright mask.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Blob {
    /// Dark or bright.
    pub polarity: Polarity,
    /// What it is taken to be.
    pub class: BlobClass,
    /// Pixels in the mask (beyond the threshold), the size used for classification.
    pub pixel_count: usize,
    /// Intensity-weighted centroid, px (pixel centres at integers, x right, y down):
    /// `c = Σ wᵢ xᵢ / Σ wᵢ` over the component and the one-pixel rim around it, `w = b − I`
    /// (dark) or `I − b` (bright), i.e. `|I − b|` on the marker's side of the background.
    ///
    /// Why the rim: with anti-aliasing a pixel's contrast is proportional to the fraction of it
    /// the marker covers, so over *every* pixel the marker touches `Σ w x / Σ w` is the centroid
    /// of the pixel-integrated marker — its true centre, up to aliasing of a few hundredths of a
    /// pixel. The mask alone drops the partly covered edge pixels below the threshold
    /// (coverage < Δ/contrast ≈ 36 %), and which ones it drops depends on the sub-pixel
    /// position: a bias of ≈ 0.1 px on a 3 px marker. Every pixel a marker of radius ≥ 1 px
    /// touches is an 8-neighbour of a pixel it covers by well over half, which is in the mask,
    /// so the one-pixel rim takes them all, chosen by position and not by value. A lower rim
    /// threshold would instead pick rim pixels by their noise, a bias again. The weight is
    /// signed so that rim pixels the marker does not touch add zero-mean noise rather than
    /// `|noise|`. Rim pixels in the other polarity's mask are left out; a rim pixel shared by
    /// two blobs counts in both.
    pub centroid: Vector2<f64>,
    /// `Σ w` over the component and its rim, grey levels × px (≈ contrast × marker area).
    pub mass: f64,
    /// Bounding box of the mask pixels.
    pub bbox: PixelBox,
    /// `√(λ_max/λ_min)` of the weighted second moments (1 for a disk, ≈ 2 for two touching
    /// disks; `∞` when degenerate). Used instead of the bounding box's aspect ratio, which a
    /// 3 px marker's pixel grid makes as large as 1.5.
    pub elongation: f64,
    /// A mask pixel lies on the image border: the marker may be cut off.
    pub touches_border: bool,
    /// A mask pixel is an 8-neighbour of the other polarity's mask (the tool marker over a path
    /// marker): the centroids of both are biased.
    pub touches_opposite: bool,
}

impl Blob {
    const EMPTY: Blob = Blob {
        polarity: Polarity::Dark,
        class: BlobClass::Unknown,
        pixel_count: 0,
        centroid: Vector2::new(0.0, 0.0),
        mass: 0.0,
        bbox: PixelBox {
            x_min: 0,
            y_min: 0,
            x_max: 0,
            y_max: 0,
        },
        elongation: 1.0,
        touches_border: false,
        touches_opposite: false,
    };
}

/// Thresholds and the expected marker sizes.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PerceptionConfig {
    /// `Δ_dark`, grey levels below the background for the dark mask (40: markers at ≈ 40 on a
    /// ≈ 150 background with ≈ 2 levels of noise — 20σ of margin, and ≈ 36 % coverage).
    pub dark_delta: f64,
    /// `Δ_bright`, grey levels above the background for the bright mask (40; the tool marker is
    /// ≈ 250).
    pub bright_delta: f64,
    /// Expected image diameter of a path marker, px (3.1: 8 mm at ≈ 2 m with f = 12.5 mm and
    /// 16 µm pixels).
    pub path_marker_diameter_px: f64,
    /// Expected image diameter of the tool marker, px (3.5; set it from the marker on the tool).
    pub tool_marker_diameter_px: f64,
    /// Fewer mask pixels than this × the expected area: a speck, [`BlobClass::Unknown`] (0.3).
    pub min_area_factor: f64,
    /// More mask pixels than this × the expected area: [`BlobClass::Merged`] (1.8).
    pub merged_area_factor: f64,
    /// More mask pixels than this × the expected area: [`BlobClass::Unknown`] (8).
    pub max_area_factor: f64,
    /// [`Blob::elongation`] above this: [`BlobClass::Merged`] (1.5; a noisy single marker stays
    /// below ≈ 1.15, two touching ones are ≈ 2).
    pub max_elongation: f64,
    /// Blob capacity per frame (64); more components fail the frame with
    /// [`PerceptionError::TooManyBlobs`].
    pub max_blobs: usize,
}

impl Default for PerceptionConfig {
    fn default() -> Self {
        Self {
            dark_delta: 40.0,
            bright_delta: 40.0,
            path_marker_diameter_px: 3.1,
            tool_marker_diameter_px: 3.5,
            min_area_factor: 0.3,
            merged_area_factor: 1.8,
            max_area_factor: 8.0,
            max_elongation: 1.5,
            max_blobs: 64,
        }
    }
}

impl PerceptionConfig {
    /// Expected mask area `π d²/4` of a marker of this polarity, px.
    pub fn expected_area_px(&self, polarity: Polarity) -> f64 {
        let d = match polarity {
            Polarity::Dark => self.path_marker_diameter_px,
            Polarity::Bright => self.tool_marker_diameter_px,
        };
        std::f64::consts::FRAC_PI_4 * d * d
    }

    /// The class of a blob of this polarity, mask pixel count and elongation.
    pub fn classify(&self, polarity: Polarity, pixel_count: usize, elongation: f64) -> BlobClass {
        let area = self.expected_area_px(polarity);
        let n = pixel_count as f64;
        if n < self.min_area_factor * area || n > self.max_area_factor * area {
            BlobClass::Unknown
        } else if n > self.merged_area_factor * area
            || elongation.is_nan()
            || elongation > self.max_elongation
        {
            BlobClass::Merged
        } else {
            match polarity {
                Polarity::Dark => BlobClass::PathMarker,
                Polarity::Bright => BlobClass::ToolMarker,
            }
        }
    }

    fn validate(&self) -> Result<(), PerceptionError> {
        let check = |name, value: f64, ok: bool, requirement| {
            if ok && value.is_finite() {
                Ok(())
            } else {
                Err(PerceptionError::InvalidParameter {
                    name,
                    value,
                    requirement,
                })
            }
        };
        let level = "expected in (0, 255)";
        check(
            "dark_delta",
            self.dark_delta,
            self.dark_delta > 0.0 && self.dark_delta < 255.0,
            level,
        )?;
        check(
            "bright_delta",
            self.bright_delta,
            self.bright_delta > 0.0 && self.bright_delta < 255.0,
            level,
        )?;
        let positive = "expected > 0";
        check(
            "path_marker_diameter_px",
            self.path_marker_diameter_px,
            self.path_marker_diameter_px > 0.0,
            positive,
        )?;
        check(
            "tool_marker_diameter_px",
            self.tool_marker_diameter_px,
            self.tool_marker_diameter_px > 0.0,
            positive,
        )?;
        check(
            "min_area_factor",
            self.min_area_factor,
            self.min_area_factor >= 0.0,
            "expected ≥ 0",
        )?;
        check(
            "merged_area_factor",
            self.merged_area_factor,
            self.merged_area_factor > self.min_area_factor,
            "expected > min_area_factor",
        )?;
        check(
            "max_area_factor",
            self.max_area_factor,
            self.max_area_factor >= self.merged_area_factor,
            "expected ≥ merged_area_factor",
        )?;
        check(
            "max_elongation",
            self.max_elongation,
            self.max_elongation >= 1.0,
            "expected ≥ 1",
        )?;
        check(
            "max_blobs",
            self.max_blobs as f64,
            self.max_blobs >= 1,
            "expected ≥ 1",
        )
    }
}

/// Weighted sums `Σ w·(1, x, y, x², xy, y²)` with `w = I − b` (the sign of the polarity is
/// applied at the end, so a rim pixel met before its blob's first mask pixel needs no polarity).
#[derive(Debug, Clone, Copy)]
struct Moments {
    mass: f64,
    x: f64,
    y: f64,
    xx: f64,
    xy: f64,
    yy: f64,
}

impl Moments {
    const ZERO: Moments = Moments {
        mass: 0.0,
        x: 0.0,
        y: 0.0,
        xx: 0.0,
        xy: 0.0,
        yy: 0.0,
    };

    fn add(&mut self, w: f64, x: f64, y: f64) {
        self.mass += w;
        self.x += w * x;
        self.y += w * y;
        self.xx += w * x * x;
        self.xy += w * x * y;
        self.yy += w * y * y;
    }

    /// `sign·self + sign·other`.
    fn signed_sum(&self, other: &Moments, sign: f64) -> Moments {
        Moments {
            mass: sign * (self.mass + other.mass),
            x: sign * (self.x + other.x),
            y: sign * (self.y + other.y),
            xx: sign * (self.xx + other.xx),
            xy: sign * (self.xy + other.xy),
            yy: sign * (self.yy + other.yy),
        }
    }
}

/// What one sweep gathers for one blob: its mask pixels and its rim apart.
#[derive(Debug, Clone, Copy)]
struct Accumulator {
    polarity: Polarity,
    pixel_count: usize,
    bbox: PixelBox,
    touches_border: bool,
    touches_opposite: bool,
    mask: Moments,
    /// Rim pixels brighter and darker than the background, apart: a blob uses only the rim on
    /// its own side (see [`Accumulator::finish`]).
    rim_bright: Moments,
    rim_dark: Moments,
}

impl Accumulator {
    const EMPTY: Accumulator = Accumulator {
        polarity: Polarity::Dark,
        pixel_count: 0,
        bbox: PixelBox {
            x_min: usize::MAX,
            y_min: usize::MAX,
            x_max: 0,
            y_max: 0,
        },
        touches_border: false,
        touches_opposite: false,
        mask: Moments::ZERO,
        rim_bright: Moments::ZERO,
        rim_dark: Moments::ZERO,
    };

    /// The blob: centroid and second moments from mask + rim with `w = ±(I − b)`, unless the
    /// rim's signed weights cancel more than half the mask's (then the mask alone — never for a
    /// marker on a flat background, but it keeps the division safe: every mask pixel has
    /// `w > Δ > 0`).
    fn finish(&self, config: &PerceptionConfig) -> Blob {
        let sign = match self.polarity {
            Polarity::Dark => -1.0,
            Polarity::Bright => 1.0,
        };
        let mask = self.mask.signed_sum(&Moments::ZERO, sign);
        // Only rim pixels on the blob's own side of the background count: a rim pixel on the
        // other side is not marker but something else next to it — the stylus beside the
        // bright tool marker, at 25 grey levels below the table, pulled the centroid 0.1 px
        // away from it with signed weights. Untouched rim pixels then add |noise|/2 on average
        // all round the blob, which does not move its centroid.
        let rim = match self.polarity {
            Polarity::Dark => &self.rim_dark,
            Polarity::Bright => &self.rim_bright,
        };
        let total = self.mask.signed_sum(rim, sign);
        let m = if total.mass >= 0.5 * mask.mass {
            total
        } else {
            mask
        };
        let (cx, cy) = (m.x / m.mass, m.y / m.mass);
        let sxx = m.xx / m.mass - cx * cx;
        let sxy = m.xy / m.mass - cx * cy;
        let syy = m.yy / m.mass - cy * cy;
        let mean = 0.5 * (sxx + syy);
        let spread = (0.25 * (sxx - syy).powi(2) + sxy * sxy).sqrt();
        let (major, minor) = (mean + spread, mean - spread);
        let elongation = if minor > 1e-9 {
            (major / minor).sqrt()
        } else {
            f64::INFINITY
        };
        Blob {
            polarity: self.polarity,
            class: config.classify(self.polarity, self.pixel_count, elongation),
            pixel_count: self.pixel_count,
            centroid: Vector2::new(cx, cy),
            mass: m.mass,
            bbox: self.bbox,
            elongation,
            touches_border: self.touches_border,
            touches_opposite: self.touches_opposite,
        }
    }
}

/// Pixel class codes of the lookup table: 0 background, then the two polarities.
const DARK: u8 = 1;
const BRIGHT: u8 = 2;

/// Blob detection for images of one size, with every buffer allocated up front.
#[derive(Debug, Clone)]
pub struct Perception {
    config: PerceptionConfig,
    width: usize,
    height: usize,
    labeller: Labeller,
    /// Final component label per pixel (0: background).
    labels: Vec<u32>,
    /// Per row: whether it holds a mask pixel (rows far from every blob are skipped).
    row_occupied: Vec<bool>,
    accumulators: Vec<Accumulator>,
    blobs: Vec<Blob>,
    blob_count: usize,
    background: f64,
}

impl Perception {
    /// Perception for `width × height` images: allocates the label image, the union–find
    /// array and `config.max_blobs` blobs. Fails on an invalid configuration or an empty or
    /// too large (≥ 2³² − 1 pixels) image.
    pub fn new(
        config: PerceptionConfig,
        width: usize,
        height: usize,
    ) -> Result<Self, PerceptionError> {
        config.validate()?;
        let pixels = width.saturating_mul(height);
        if width == 0 || height == 0 || pixels >= u32::MAX as usize {
            return Err(PerceptionError::InvalidParameter {
                name: "width·height",
                value: pixels as f64,
                requirement: "expected in [1, 2³² − 1)",
            });
        }
        Ok(Self {
            config,
            width,
            height,
            labeller: Labeller::new(width, height),
            labels: vec![0; pixels],
            row_occupied: vec![false; height],
            accumulators: vec![Accumulator::EMPTY; config.max_blobs],
            blobs: vec![Blob::EMPTY; config.max_blobs],
            blob_count: 0,
            background: 0.0,
        })
    }

    /// The configuration.
    pub fn config(&self) -> &PerceptionConfig {
        &self.config
    }

    /// The background level `b` of the last frame, grey levels.
    pub fn background(&self) -> f64 {
        self.background
    }

    /// The blobs of the last successful frame (empty after an error).
    pub fn blobs(&self) -> &[Blob] {
        &self.blobs[..self.blob_count]
    }

    /// Finds, measures and classifies the blobs of one frame, in raster order of their first
    /// pixel. Allocation-free.
    pub fn detect(&mut self, image: &GreyImage) -> Result<&[Blob], PerceptionError> {
        self.blob_count = 0;
        let got = (image.width(), image.height());
        if got != (self.width, self.height) {
            return Err(PerceptionError::WrongImageSize {
                expected: (self.width, self.height),
                got,
            });
        }
        let pixels = image.pixels();
        // `new` rejects empty images, so the median exists.
        let background = background::median_level(pixels).unwrap_or(0.0);
        self.background = background;
        let dark_below = background - self.config.dark_delta;
        let bright_above = background + self.config.bright_delta;
        let mut class = [0u8; 256];
        for (level, c) in class.iter_mut().enumerate() {
            let level = level as f64;
            if level < dark_below {
                *c = DARK;
            } else if level > bright_above {
                *c = BRIGHT;
            }
        }
        let limit = self.config.max_blobs;
        let count = self
            .labeller
            .label(pixels, &class, &mut self.labels, limit)
            .ok_or(PerceptionError::TooManyBlobs { limit })?;
        self.accumulate(pixels, &class, background, count);
        for (blob, acc) in self.blobs.iter_mut().zip(&self.accumulators[..count]) {
            *blob = acc.finish(&self.config);
        }
        self.blob_count = count;
        Ok(&self.blobs[..count])
    }

    /// One sweep over the labelled image: mask pixels add to their blob's count, box, flags and
    /// moments; background pixels add to the rim moments of every blob they touch.
    fn accumulate(&mut self, pixels: &[u8], class: &[u8; 256], background: f64, count: usize) {
        let (w, h) = (self.width, self.height);
        let accumulators = &mut self.accumulators[..count];
        accumulators.fill(Accumulator::EMPTY);
        let labels = &self.labels;
        for (occupied, row) in self.row_occupied.iter_mut().zip(labels.chunks_exact(w)) {
            *occupied = row.iter().any(|&l| l != 0);
        }
        for y in 0..h {
            let (y0, y1) = (y.saturating_sub(1), (y + 1).min(h - 1));
            if !self.row_occupied[y0..=y1].contains(&true) {
                continue;
            }
            for x in 0..w {
                let (x0, x1) = (x.saturating_sub(1), (x + 1).min(w - 1));
                let i = y * w + x;
                let contrast = f64::from(pixels[i]) - background;
                let (xf, yf) = (x as f64, y as f64);
                let label = labels[i];
                if label != 0 {
                    let Some(acc) = accumulators.get_mut(label as usize - 1) else {
                        continue;
                    };
                    acc.polarity = if class[usize::from(pixels[i])] == DARK {
                        Polarity::Dark
                    } else {
                        Polarity::Bright
                    };
                    acc.pixel_count += 1;
                    acc.bbox.x_min = acc.bbox.x_min.min(x);
                    acc.bbox.y_min = acc.bbox.y_min.min(y);
                    acc.bbox.x_max = acc.bbox.x_max.max(x);
                    acc.bbox.y_max = acc.bbox.y_max.max(y);
                    acc.touches_border |= x == 0 || y == 0 || x + 1 == w || y + 1 == h;
                    // An 8-neighbour with another label has the other polarity (same-polarity
                    // neighbours share the component).
                    let mut opposite = false;
                    for ny in y0..=y1 {
                        for &l in &labels[ny * w + x0..=ny * w + x1] {
                            opposite |= l != 0 && l != label;
                        }
                    }
                    acc.touches_opposite |= opposite;
                    acc.mask.add(contrast, xf, yf);
                } else {
                    // The distinct blobs among the 8 neighbours (at most 8).
                    let mut seen = [0u32; 8];
                    let mut n = 0;
                    for ny in y0..=y1 {
                        for &l in &labels[ny * w + x0..=ny * w + x1] {
                            if l != 0 && n < seen.len() && !seen[..n].contains(&l) {
                                seen[n] = l;
                                n += 1;
                            }
                        }
                    }
                    for &l in &seen[..n] {
                        if let Some(acc) = accumulators.get_mut(l as usize - 1) {
                            if contrast > 0.0 {
                                acc.rim_bright.add(contrast, xf, yf);
                            } else {
                                acc.rim_dark.add(contrast, xf, yf);
                            }
                        }
                    }
                }
            }
        }
    }
}
