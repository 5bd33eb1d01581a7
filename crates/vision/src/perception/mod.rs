//! Perception (SPEC §4, Images): from the camera's grey image to blobs, the map of the path
//! markers, and frame after frame which markers are seen, lost or merged and where the tool
//! marker is.
//!
//! Per frame, [`Perception::detect`] (`detect.rs`):
//! 1. background level `b`: the median grey level (256-bin histogram, interpolated inside the
//!    median bin — robust to everything covering less than half the image);
//! 2. two masks: dark `I < b − Δ_dark` (path markers), bright `I > b + Δ_bright` (tool marker);
//! 3. the 8-connected components of both masks (two-pass labelling with union–find,
//!    `labelling.rs`);
//! 4. per component: pixel count, bounding box, border and opposite-polarity contact, and the
//!    intensity-weighted centroid `c = Σ wᵢ xᵢ / Σ wᵢ`, `w = |I − b|`, over the component grown
//!    by one pixel (see [`Blob::centroid`] for why; `moments.rs`);
//! 5. classification ([`BlobClass`]) by polarity, pixel count and elongation
//!    ([`PerceptionConfig::classify`], `config.rs`);
//! 6. the tool marker, where it meets something darker than the table (its stylus), centred
//!    against that local background (`local_background.rs`).
//!
//! [`MarkerMap::from_blobs`] orders the path markers of a first image; [`Tracker::update`]
//! associates every later frame's blobs with the map.
//!
//! Everything is allocated by the constructors: `detect` and `update` neither allocate nor panic.

mod background;
mod config;
mod detect;
mod labelling;
mod local_background;
mod map;
mod moments;
mod tracker;

use nalgebra::Vector2;
use thiserror::Error;

pub use config::PerceptionConfig;
pub use detect::Perception;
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
