//! Blob detection on one frame: background level, the two masks, labelling, and one sweep of
//! per-blob sums (the steps of the module documentation).

use super::background;
use super::config::PerceptionConfig;
use super::labelling::Labeller;
use super::local_background;
use super::moments::Accumulator;
use super::{Blob, BlobClass, PerceptionError, Polarity};
use crate::GreyImage;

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
    /// Per row: the columns of its first and last mask pixel (`None`: none).
    row_span: Vec<Option<(usize, usize)>>,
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
            row_span: vec![None; height],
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
        // `new` rejects empty images, so the median exists. Counting from the last frame's
        // level gives the histogram's median in one or two passes.
        let hint = self.background.round().clamp(0.0, 255.0) as u8;
        let background = background::median_level_near(pixels, hint).unwrap_or(0.0);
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
        // The tool marker beside something darker than the table (its stylus): centred
        // against its local background (`local_background.rs`).
        let frame = local_background::Frame {
            pixels,
            labels: &self.labels,
            width: self.width,
            height: self.height,
            background,
        };
        for (label, blob) in (1u32..).zip(self.blobs[..count].iter_mut()) {
            if blob.class == BlobClass::ToolMarker {
                if let Some(c) = local_background::bright_centroid(&frame, label, &blob.bbox) {
                    blob.centroid = c;
                }
            }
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
        // Per row, the columns from its first labelled pixel to its last: a pixel further than
        // one column from every such span in its own and the adjacent rows has no labelled
        // neighbour and adds to nothing, so each row is swept only over that range (in raster
        // order still, so every sum adds the same terms in the same order).
        let may_hold = self.labeller.rows_with_labels();
        for ((span, row), &may) in self
            .row_span
            .iter_mut()
            .zip(labels.chunks_exact(w))
            .zip(may_hold)
        {
            *span = if may {
                row.iter()
                    .position(|&l| l != 0)
                    .zip(row.iter().rposition(|&l| l != 0))
            } else {
                None
            };
        }
        for y in 0..h {
            let (y0, y1) = (y.saturating_sub(1), (y + 1).min(h - 1));
            let Some((lo, hi)) = self.row_span[y0..=y1].iter().flatten().fold(
                None,
                |acc: Option<(usize, usize)>, &(a, b)| {
                    Some(acc.map_or((a, b), |(lo, hi)| (lo.min(a), hi.max(b))))
                },
            ) else {
                continue;
            };
            for x in lo.saturating_sub(1)..=(hi + 1).min(w - 1) {
                let i = y * w + x;
                let contrast = f64::from(pixels[i]) - background;
                let label = labels[i];
                let window = Window { labels, w, h, x, y };
                if label != 0 {
                    let Some(acc) = accumulators.get_mut(label as usize - 1) else {
                        continue;
                    };
                    let dark = class[usize::from(pixels[i])] == DARK;
                    add_mask_pixel(acc, &window, label, dark, contrast);
                } else {
                    add_rim_pixel(accumulators, &window, contrast);
                }
            }
        }
    }
}

/// A pixel of the sweep, at `(x, y)` of a `w × h` labelled image: its 8-neighbourhood.
struct Window<'a> {
    labels: &'a [u32],
    w: usize,
    h: usize,
    x: usize,
    y: usize,
}

impl Window<'_> {
    /// The labels of the pixel's 8-neighbourhood (and its own), row by row.
    #[inline(always)]
    fn rows(&self) -> impl Iterator<Item = &[u32]> {
        let (w, h) = (self.w, self.h);
        let (x0, x1) = (self.x.saturating_sub(1), (self.x + 1).min(w - 1));
        let (y0, y1) = (self.y.saturating_sub(1), (self.y + 1).min(h - 1));
        (y0..=y1).map(move |ny| &self.labels[ny * w + x0..=ny * w + x1])
    }
}

/// A pixel of blob `label` adds to its count, box, flags and mask moments.
#[inline(always)]
fn add_mask_pixel(acc: &mut Accumulator, p: &Window, label: u32, dark: bool, contrast: f64) {
    let (x, y, w, h) = (p.x, p.y, p.w, p.h);
    acc.polarity = if dark {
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
    // An 8-neighbour with another label has the other polarity (same-polarity neighbours
    // share the component).
    let mut opposite = false;
    for row in p.rows() {
        for &l in row {
            opposite |= l != 0 && l != label;
        }
    }
    acc.touches_opposite |= opposite;
    acc.mask.add(contrast, x as f64, y as f64);
}

/// A background pixel adds to the rim moments of every distinct blob among its 8 neighbours
/// (at most 8), bright or dark by its contrast.
#[inline(always)]
fn add_rim_pixel(accumulators: &mut [Accumulator], p: &Window, contrast: f64) {
    let mut seen = [0u32; 8];
    let mut n = 0;
    for row in p.rows() {
        for &l in row {
            if l != 0 && n < seen.len() && !seen[..n].contains(&l) {
                seen[n] = l;
                n += 1;
            }
        }
    }
    let (xf, yf) = (p.x as f64, p.y as f64);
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
