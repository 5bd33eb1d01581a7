//! Perception (SPEC §4, Images) on synthetic camera images: the labeller against imageproc,
//! centroid accuracy on anti-aliased noisy disks, classification, the marker map, the tracker,
//! and no heap allocation per frame (a counting global allocator proves it).

use image::{GrayImage, Luma};
use imageproc::region_labelling::{connected_components, Connectivity};
use nalgebra::Vector2;
use visforce_test_support::alloc::{on_this_thread, Counting};
use visforce_test_support::S_PATH;
use visforce_vision::perception::{
    Blob, BlobClass, MarkerMap, MarkerState, Perception, PerceptionConfig, PerceptionError,
    Polarity, ToolObservation, Tracker,
};
use visforce_vision::GreyImage;

// Counted per thread, so that the harness and the binary's other tests, running on their own
// threads, do not disturb the count.
#[global_allocator]
static GLOBAL: Counting = Counting;

const BACKGROUND: f64 = 150.0;
const DARK: f64 = 40.0;
const BRIGHT: f64 = 250.0;
const NOISE: f64 = 2.0;
/// An 8 mm marker at ≈ 2 m: 3.1 px across.
const MARKER_RADIUS: f64 = 1.55;
const TOOL_RADIUS: f64 = 1.75;

/// xorshift64* with Box–Muller normals: a fixed-seed generator for the test images.
struct Rng(u64);

impl Rng {
    fn new(seed: u64) -> Self {
        Self(seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1)
    }

    fn next_u64(&mut self) -> u64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        self.0.wrapping_mul(0x2545_F491_4F6C_DD1D)
    }

    /// Uniform in [0, 1).
    fn uniform(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }

    fn gaussian(&mut self) -> f64 {
        let u1 = 1.0 - self.uniform();
        let u2 = self.uniform();
        (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
    }
}

#[derive(Debug, Clone, Copy)]
struct Disk {
    centre: Vector2<f64>,
    radius: f64,
    level: f64,
    /// Foreshortening: the disk seen at an angle is an ellipse whose axis at `squash_angle`
    /// (rad) is `squash` × the radius (1: a disk).
    squash: f64,
    squash_angle: f64,
}

impl Disk {
    fn new(x: f64, y: f64, radius: f64, level: f64) -> Self {
        Self {
            centre: Vector2::new(x, y),
            radius,
            level,
            squash: 1.0,
            squash_angle: 0.0,
        }
    }

    /// The disk foreshortened to `squash` × its radius along the direction at `angle` (rad).
    fn squashed(mut self, squash: f64, angle: f64) -> Self {
        self.squash = squash;
        self.squash_angle = angle;
        self
    }

    /// Whether the point `p` lies on the (foreshortened) disk.
    fn contains(&self, p: &Vector2<f64>) -> bool {
        let d = p - self.centre;
        let (c, s) = (self.squash_angle.cos(), self.squash_angle.sin());
        let along = (d.x * c + d.y * s) / self.squash;
        let across = -d.x * s + d.y * c;
        along * along + across * across <= self.radius * self.radius
    }
}

/// Renders disks on the background with exact area coverage (16×16 sub-samples per pixel; the
/// first disk containing a sub-sample gives its level), adds Gaussian noise of σ = `noise`,
/// rounds and clamps to 8 bits. Pixel centres at integers.
fn render(width: usize, height: usize, disks: &[Disk], noise: f64, rng: &mut Rng) -> GreyImage {
    const SUB: usize = 16;
    let mut image = GreyImage::new(width, height);
    for y in 0..height {
        for x in 0..width {
            let (xf, yf) = (x as f64, y as f64);
            let near = |d: &&Disk| {
                (d.centre.x - xf).abs() < d.radius + 1.0 && (d.centre.y - yf).abs() < d.radius + 1.0
            };
            let mut value = BACKGROUND;
            if disks.iter().any(|d| near(&d)) {
                let mut sum = 0.0;
                for sy in 0..SUB {
                    for sx in 0..SUB {
                        let p = Vector2::new(
                            xf - 0.5 + (sx as f64 + 0.5) / SUB as f64,
                            yf - 0.5 + (sy as f64 + 0.5) / SUB as f64,
                        );
                        sum += disks
                            .iter()
                            .find(|d| d.contains(&p))
                            .map_or(BACKGROUND, |d| d.level);
                    }
                }
                value = sum / (SUB * SUB) as f64;
            }
            let noisy = value + noise * rng.gaussian();
            image.set(x, y, noisy.round().clamp(0.0, 255.0) as u8);
        }
    }
    image
}

fn perception(width: usize, height: usize) -> Perception {
    Perception::new(PerceptionConfig::default(), width, height).expect("perception")
}

// ---------------------------------------------------------------------------------------------
// Labelling against imageproc

/// A three-level image (40 / 150 / 250) of random anti-aliased dark and bright disks with
/// noise, thresholded, plus salt of both polarities: the masks are unambiguous.
fn random_three_level_scene(seed: u64, width: usize, height: usize) -> GreyImage {
    let mut rng = Rng::new(seed);
    let disks: Vec<Disk> = (0..40)
        .map(|_| {
            let level = if rng.uniform() < 0.6 { DARK } else { BRIGHT };
            Disk::new(
                rng.uniform() * width as f64,
                rng.uniform() * height as f64,
                0.6 + 4.0 * rng.uniform(),
                level,
            )
        })
        .collect();
    let mut image = render(width, height, &disks, 6.0, &mut rng);
    for p in image.pixels_mut() {
        *p = match *p {
            0..95 => 40,
            201.. => 250,
            _ => 150,
        };
    }
    for p in image.pixels_mut() {
        let u = rng.uniform();
        if u < 0.02 {
            *p = 40;
        } else if u < 0.03 {
            *p = 250;
        }
    }
    image
}

/// Dense three-level noise: 25 % dark, 20 % bright — many touching, branching components.
fn dense_noise(seed: u64, width: usize, height: usize) -> GreyImage {
    let mut rng = Rng::new(seed);
    let pixels = (0..width * height)
        .map(|_| match rng.uniform() {
            u if u < 0.25 => 40,
            u if u < 0.45 => 250,
            _ => 150,
        })
        .collect();
    GreyImage::from_pixels(width, height, pixels).expect("size")
}

/// Sorted pixel counts of imageproc's 8-connected components of the dark and bright masks.
fn imageproc_component_sizes(image: &GreyImage) -> (Vec<usize>, Vec<usize>) {
    let classes: Vec<u8> = image
        .pixels()
        .iter()
        .map(|&p| match p {
            40 => 1,
            250 => 2,
            _ => 0,
        })
        .collect();
    let mask = GrayImage::from_raw(image.width() as u32, image.height() as u32, classes.clone())
        .expect("size");
    let labels = connected_components(&mask, Connectivity::Eight, Luma([0u8]));
    let mut sizes = vec![(0usize, 0u8); image.width() * image.height() + 1];
    for (label, class) in labels.pixels().zip(&classes) {
        if label[0] != 0 {
            sizes[label[0] as usize].0 += 1;
            sizes[label[0] as usize].1 = *class;
        }
    }
    let pick = |c: u8| {
        let mut v: Vec<usize> = sizes
            .iter()
            .filter(|s| s.1 == c && s.0 > 0)
            .map(|s| s.0)
            .collect();
        v.sort_unstable();
        v
    };
    (pick(1), pick(2))
}

fn own_component_sizes(blobs: &[Blob]) -> (Vec<usize>, Vec<usize>) {
    let pick = |polarity: Polarity| {
        let mut v: Vec<usize> = blobs
            .iter()
            .filter(|b| b.polarity == polarity)
            .map(|b| b.pixel_count)
            .collect();
        v.sort_unstable();
        v
    };
    (pick(Polarity::Dark), pick(Polarity::Bright))
}

#[test]
fn labelling_matches_imageproc_connected_components_on_random_images() {
    let (width, height) = (96, 80);
    let config = PerceptionConfig {
        max_blobs: width * height,
        ..PerceptionConfig::default()
    };
    let mut perception = Perception::new(config, width, height).unwrap();
    for seed in 1..=12u64 {
        let image = if seed % 3 == 0 {
            dense_noise(seed, width, height)
        } else {
            random_three_level_scene(seed, width, height)
        };
        let reference = imageproc_component_sizes(&image);
        let blobs = perception.detect(&image).unwrap();
        let own = own_component_sizes(blobs);
        println!(
            "seed {seed}: {} dark and {} bright components, background {:.2}",
            own.0.len(),
            own.1.len(),
            perception.background()
        );
        assert_eq!(own, reference, "seed {seed}");
    }
}

// ---------------------------------------------------------------------------------------------
// Centroid accuracy

/// RMS centroid error over 200 random sub-pixel centres of one disk, px.
fn centroid_rms(radius: f64, level: f64, noise: f64, seed: u64) -> f64 {
    let size = 24;
    let config = PerceptionConfig {
        path_marker_diameter_px: 2.0 * radius,
        tool_marker_diameter_px: 2.0 * radius,
        ..PerceptionConfig::default()
    };
    let mut perception = Perception::new(config, size, size).unwrap();
    let mut rng = Rng::new(seed);
    let polarity = if level < BACKGROUND {
        Polarity::Dark
    } else {
        Polarity::Bright
    };
    let trials = 200;
    let mut sum_sq = 0.0;
    for _ in 0..trials {
        let centre = Vector2::new(11.5 + rng.uniform(), 11.5 + rng.uniform());
        let image = render(
            size,
            size,
            &[Disk::new(centre.x, centre.y, radius, level)],
            noise,
            &mut rng,
        );
        let blobs = perception.detect(&image).unwrap();
        let marker: Vec<&Blob> = blobs.iter().filter(|b| b.polarity == polarity).collect();
        assert_eq!(
            marker.len(),
            1,
            "radius {radius}, centre {centre}: {blobs:?}"
        );
        sum_sq += (marker[0].centroid - centre).norm_squared();
    }
    (sum_sq / trials as f64).sqrt()
}

fn check_centroid_accuracy(level: f64, name: &str) {
    for (k, radius) in [1.2, 1.5, 2.0, 2.5, 3.0].into_iter().enumerate() {
        let noisy = centroid_rms(radius, level, NOISE, 100 + k as u64);
        let clean = centroid_rms(radius, level, 0.0, 200 + k as u64);
        println!("{name} disk r = {radius} px: RMS centroid error {noisy:.4} px with σ = {NOISE}, {clean:.4} px without noise");
        assert!(noisy <= 0.1, "{name} r = {radius}: {noisy} px");
        assert!(clean <= 0.1, "{name} r = {radius}: {clean} px");
    }
}

#[test]
fn dark_disk_centroid_rms_error_is_within_a_tenth_of_a_pixel() {
    check_centroid_accuracy(DARK, "dark");
}

#[test]
fn bright_disk_centroid_rms_error_is_within_a_tenth_of_a_pixel() {
    check_centroid_accuracy(BRIGHT, "bright");
}

// ---------------------------------------------------------------------------------------------
// Classification

fn detect_one(disks: &[Disk], seed: u64) -> Vec<Blob> {
    let mut perception = perception(32, 32);
    let image = render(32, 32, disks, NOISE, &mut Rng::new(seed));
    perception.detect(&image).unwrap().to_vec()
}

#[test]
fn single_markers_are_classified_by_polarity() {
    let blobs = detect_one(
        &[
            Disk::new(9.3, 10.6, MARKER_RADIUS, DARK),
            Disk::new(21.7, 20.2, TOOL_RADIUS, BRIGHT),
        ],
        1,
    );
    assert_eq!(blobs.len(), 2, "{blobs:?}");
    let dark = blobs.iter().find(|b| b.polarity == Polarity::Dark).unwrap();
    let bright = blobs
        .iter()
        .find(|b| b.polarity == Polarity::Bright)
        .unwrap();
    assert_eq!(dark.class, BlobClass::PathMarker, "{dark:?}");
    assert_eq!(bright.class, BlobClass::ToolMarker, "{bright:?}");
    assert!(dark.elongation < 1.2 && bright.elongation < 1.2);
    assert!(!dark.touches_border && !dark.touches_opposite);
    // Σw ≈ contrast × area.
    let area = std::f64::consts::PI * MARKER_RADIUS * MARKER_RADIUS;
    assert!(
        (dark.mass / ((BACKGROUND - DARK) * area) - 1.0).abs() < 0.05,
        "{}",
        dark.mass
    );
}

#[test]
fn a_foreshortened_marker_is_a_marker_not_two() {
    // A marker on a surface seen 50–60° off its normal (a 40° slope under a camera tilted 20°:
    // SPEC §7's envelope) is an ellipse of elongation 1/cos: 1.56–2. It is smaller than a
    // marker seen face-on, where two touching markers are twice as big.
    let mut seen = 0;
    for (k, (squash, angle)) in [(0.64, 0.0f64), (0.6, 0.7), (0.55, 1.9), (0.5, 2.6)]
        .into_iter()
        .enumerate()
    {
        for seed in 0..4 {
            let disk = Disk::new(15.3 + 0.17 * seed as f64, 15.6, MARKER_RADIUS, DARK)
                .squashed(squash, angle);
            let blobs = detect_one(&[disk], 40 + 4 * k as u64 + seed);
            assert_eq!(blobs.len(), 1, "{blobs:?}");
            assert_eq!(blobs[0].class, BlobClass::PathMarker, "{:?}", blobs[0]);
            seen += usize::from(blobs[0].elongation > 1.5);
        }
    }
    // The elongation alone would have called these merged.
    assert!(seen >= 8, "{seen} of 16 elongated past 1.5");
}

#[test]
fn two_touching_disks_are_one_merged_blob() {
    for (k, angle) in [0.0f64, 0.6, 1.2].into_iter().enumerate() {
        let (dx, dy) = (angle.cos() * MARKER_RADIUS, angle.sin() * MARKER_RADIUS);
        let blobs = detect_one(
            &[
                Disk::new(15.3 - dx, 15.6 - dy, MARKER_RADIUS, DARK),
                Disk::new(15.3 + dx, 15.6 + dy, MARKER_RADIUS, DARK),
            ],
            10 + k as u64,
        );
        assert_eq!(blobs.len(), 1, "{blobs:?}");
        assert_eq!(blobs[0].class, BlobClass::Merged, "{:?}", blobs[0]);
        assert!(blobs[0].elongation > 1.8, "{:?}", blobs[0]);
    }
}

#[test]
fn a_speck_and_a_large_patch_are_unknown() {
    let mut image = render(
        32,
        32,
        &[Disk::new(20.0, 20.0, 6.0, DARK)],
        NOISE,
        &mut Rng::new(3),
    );
    image.set(5, 5, 40);
    let mut perception = perception(32, 32);
    let blobs = perception.detect(&image).unwrap();
    assert_eq!(blobs.len(), 2, "{blobs:?}");
    assert!(
        blobs.iter().all(|b| b.class == BlobClass::Unknown),
        "{blobs:?}"
    );
    assert_eq!(blobs[0].pixel_count, 1);
}

#[test]
fn a_disk_at_the_border_touches_it() {
    let blobs = detect_one(&[Disk::new(0.6, 14.2, MARKER_RADIUS, DARK)], 4);
    assert_eq!(blobs.len(), 1);
    assert!(blobs[0].touches_border);
    let inside = detect_one(&[Disk::new(3.6, 14.2, MARKER_RADIUS, DARK)], 4);
    assert!(!inside[0].touches_border);
}

#[test]
fn a_tool_marker_over_a_path_marker_flags_both() {
    let blobs = detect_one(
        &[
            Disk::new(14.0, 14.0, TOOL_RADIUS, BRIGHT),
            Disk::new(16.5, 14.0, MARKER_RADIUS, DARK),
        ],
        5,
    );
    assert_eq!(blobs.len(), 2, "{blobs:?}");
    assert!(blobs.iter().all(|b| b.touches_opposite), "{blobs:?}");
}

// ---------------------------------------------------------------------------------------------
// Errors

#[test]
fn wrong_sizes_too_many_blobs_and_bad_parameters_are_typed_errors() {
    let mut perception = perception(32, 32);
    assert_eq!(
        perception.detect(&GreyImage::new(32, 31)).unwrap_err(),
        PerceptionError::WrongImageSize {
            expected: (32, 32),
            got: (32, 31)
        }
    );
    let mut specks = GreyImage::from_pixels(32, 32, vec![150; 32 * 32]).unwrap();
    for k in 0..100 {
        specks.set(3 * (k % 10) + 1, 3 * (k / 10) + 1, 40);
    }
    assert_eq!(
        perception.detect(&specks).unwrap_err(),
        PerceptionError::TooManyBlobs { limit: 64 }
    );
    assert!(perception.blobs().is_empty());
    let bad = PerceptionConfig {
        dark_delta: -1.0,
        ..PerceptionConfig::default()
    };
    assert!(matches!(
        Perception::new(bad, 32, 32),
        Err(PerceptionError::InvalidParameter {
            name: "dark_delta",
            ..
        })
    ));
    assert!(matches!(
        Perception::new(PerceptionConfig::default(), 0, 32),
        Err(PerceptionError::InvalidParameter { .. })
    ));
}

// ---------------------------------------------------------------------------------------------
// Marker map and tracker

const IMAGE_SIZE: usize = 256;

/// The S-path of SPEC §5 seen from above at ≈ 2.56 mm per pixel.
fn s_path_pixels() -> Vec<Vector2<f64>> {
    S_PATH
        .iter()
        .map(|[x, y]| Vector2::new(127.3 + (x - 0.60) / 2.56e-3, 130.1 + (y - 0.01) / 2.56e-3))
        .collect()
}

fn markers(points: &[Vector2<f64>]) -> Vec<Disk> {
    points
        .iter()
        .map(|p| Disk::new(p.x, p.y, MARKER_RADIUS, DARK))
        .collect()
}

fn frame(disks: &[Disk], seed: u64) -> GreyImage {
    render(IMAGE_SIZE, IMAGE_SIZE, disks, NOISE, &mut Rng::new(seed))
}

/// The map from a first image of the S-path, started next to its first marker.
fn s_path_map(perception: &mut Perception) -> MarkerMap {
    let path = s_path_pixels();
    let blobs = perception.detect(&frame(&markers(&path), 1)).unwrap();
    MarkerMap::from_blobs(blobs, path[0] + Vector2::new(3.0, -2.0)).unwrap()
}

#[test]
fn marker_map_orders_an_s_path_from_the_start_by_nearest_neighbour() {
    let path = s_path_pixels();
    let mut perception = perception(IMAGE_SIZE, IMAGE_SIZE);
    let map = s_path_map(&mut perception);
    assert_eq!(map.len(), 9);
    for (measured, truth) in map.positions().iter().zip(&path) {
        assert!((measured - truth).norm() < 0.1, "{measured} vs {truth}");
    }
    // The order does not depend on the blobs' order, and starting at the other end reverses it.
    let mut blobs = perception.blobs().to_vec();
    blobs.reverse();
    assert_eq!(MarkerMap::from_blobs(&blobs, path[0]).unwrap(), map);
    let reversed = MarkerMap::from_blobs(&blobs, path[8] + Vector2::new(-1.0, 2.0)).unwrap();
    assert!(reversed.positions().iter().rev().eq(map.positions().iter()));
}

#[test]
fn marker_map_needs_two_markers() {
    let mut perception = perception(IMAGE_SIZE, IMAGE_SIZE);
    let blobs = perception
        .detect(&frame(&[Disk::new(100.2, 80.7, MARKER_RADIUS, DARK)], 2))
        .unwrap();
    assert_eq!(
        MarkerMap::from_blobs(blobs, Vector2::new(100.0, 80.0)).unwrap_err(),
        PerceptionError::TooFewMarkers {
            found: 1,
            required: 2
        }
    );
    let too_many = vec![Vector2::new(1.0, 1.0); MarkerMap::CAPACITY + 1];
    assert_eq!(
        MarkerMap::from_positions(&too_many).unwrap_err(),
        PerceptionError::TooManyMarkers {
            found: 33,
            limit: 32
        }
    );
}

#[test]
fn tracker_reports_a_hidden_marker_lost_and_finds_the_tool() {
    let path = s_path_pixels();
    let mut perception = perception(IMAGE_SIZE, IMAGE_SIZE);
    let mut tracker = Tracker::new(s_path_map(&mut perception), Tracker::DEFAULT_GATE_PX);
    let tool = Vector2::new(160.4, 60.8);
    let mut disks = markers(&path);
    disks.remove(4);
    disks.push(Disk::new(tool.x, tool.y, TOOL_RADIUS, BRIGHT));
    let report = tracker.update(perception.detect(&frame(&disks, 3)).unwrap());
    assert_eq!(
        (report.seen, report.lost, report.merged),
        (8, 1, 0),
        "{report:?}"
    );
    assert_eq!(tracker.markers()[4], MarkerState::Lost);
    match report.tool {
        ToolObservation::Seen {
            centroid,
            touches_opposite,
        } => {
            assert!((centroid - tool).norm() < 0.1, "{centroid}");
            assert!(!touches_opposite);
        }
        other => panic!("tool {other:?}"),
    }
    assert!(report.static_residual_px.unwrap() < 0.1, "{report:?}");
}

#[test]
fn tracker_follows_a_marker_moved_by_one_pixel() {
    let mut path = s_path_pixels();
    let mut perception = perception(IMAGE_SIZE, IMAGE_SIZE);
    let mut tracker = Tracker::new(s_path_map(&mut perception), Tracker::DEFAULT_GATE_PX);
    path[2] += Vector2::new(0.6, -0.8);
    let report = tracker.update(perception.detect(&frame(&markers(&path), 4)).unwrap());
    assert_eq!(report.seen, 9, "{report:?}");
    let MarkerState::Seen { centroid } = tracker.markers()[2] else {
        panic!("{:?}", tracker.markers()[2]);
    };
    assert!(
        (centroid - path[2]).norm() < 0.1,
        "{centroid} vs {}",
        path[2]
    );
    // One marker 1 px off among nine: √(1/9) px.
    let residual = report.static_residual_px.unwrap();
    assert!((residual - 1.0 / 3.0).abs() < 0.05, "{residual}");
    assert_eq!(report.tool, ToolObservation::Lost);
}

#[test]
fn the_averaged_offsets_show_a_shift_far_below_the_move_threshold() {
    let path = s_path_pixels();
    let mut perception = perception(IMAGE_SIZE, IMAGE_SIZE);
    let mut tracker = Tracker::new(s_path_map(&mut perception), Tracker::DEFAULT_GATE_PX);
    // 0.08 px: a quarter of the move threshold, under three times a frame's centroid noise.
    let shift = Vector2::new(0.064, -0.048);
    let shifted: Vec<_> = path.iter().map(|p| p + shift).collect();
    let mut disks = markers(&shifted);
    disks.remove(6);
    for k in 0..Tracker::CREEP_FRAMES {
        assert!(tracker.creep()[0].is_none(), "after {k} frames");
        let report = tracker.update(
            perception
                .detect(&frame(&disks, 100 + u64::from(k)))
                .unwrap(),
        );
        assert_eq!(report.seen, 8);
    }
    let creep = tracker.creep();
    // The hidden marker has no average; every other reads where it is now against its map
    // position (itself measured from one frame) to the averaged noise.
    assert!(creep[6].is_none());
    for (i, c) in creep.iter().enumerate().take(9).filter(|(i, _)| *i != 6) {
        let c = c.unwrap_or_else(|| panic!("marker {i}"));
        let expected = shifted[i] - tracker.map().positions()[i];
        assert!(
            (c - expected).norm() < 0.03,
            "marker {i}: {c} vs {expected}"
        );
    }
    // Over the eight, the shift itself.
    let mean: Vector2<f64> = creep.iter().flatten().sum::<Vector2<f64>>() / 8.0;
    let map_error: Vector2<f64> = (0..9)
        .filter(|&i| i != 6)
        .map(|i| path[i] - tracker.map().positions()[i])
        .sum::<Vector2<f64>>()
        / 8.0;
    assert!(
        (mean - map_error - shift).norm() < 0.015,
        "{mean} {map_error}"
    );
    // A new map, or a reset, starts the averages again.
    tracker.reset_creep();
    assert!(tracker.creep().iter().all(Option::is_none));
}

#[test]
fn static_residual_measures_a_three_pixel_shift_of_all_markers() {
    let path = s_path_pixels();
    let mut perception = perception(IMAGE_SIZE, IMAGE_SIZE);
    let mut tracker = Tracker::new(s_path_map(&mut perception), Tracker::DEFAULT_GATE_PX);
    let shifted: Vec<_> = path.iter().map(|p| p + Vector2::new(2.4, 1.8)).collect();
    let report = tracker.update(perception.detect(&frame(&markers(&shifted), 5)).unwrap());
    assert_eq!(report.seen, 9, "{report:?}");
    let residual = report.static_residual_px.unwrap();
    println!("static residual after a 3 px shift: {residual:.4} px");
    assert!((residual - 3.0).abs() < 0.05, "{residual}");
}

#[test]
fn tracker_reports_a_merged_marker_and_an_ambiguous_tool() {
    let path = s_path_pixels();
    let mut perception = perception(IMAGE_SIZE, IMAGE_SIZE);
    let mut tracker = Tracker::new(s_path_map(&mut perception), Tracker::DEFAULT_GATE_PX);
    let mut disks = markers(&path);
    // A dark spot touching marker 6 (dirt, a shadow) and two bright blobs.
    disks.push(Disk::new(
        path[6].x + 2.0 * MARKER_RADIUS,
        path[6].y,
        MARKER_RADIUS,
        DARK,
    ));
    disks.push(Disk::new(40.0, 40.0, TOOL_RADIUS, BRIGHT));
    disks.push(Disk::new(200.0, 40.0, TOOL_RADIUS, BRIGHT));
    let report = tracker.update(perception.detect(&frame(&disks, 6)).unwrap());
    assert_eq!(
        (report.seen, report.lost, report.merged),
        (8, 0, 1),
        "{report:?}"
    );
    assert_eq!(tracker.markers()[6], MarkerState::Merged);
    assert_eq!(report.tool, ToolObservation::Ambiguous { count: 2 });
}

#[test]
fn detect_and_update_do_not_allocate() {
    let path = s_path_pixels();
    let mut perception = perception(IMAGE_SIZE, IMAGE_SIZE);
    let mut tracker = Tracker::new(s_path_map(&mut perception), Tracker::DEFAULT_GATE_PX);
    // The tool moving along the path, over the markers and between them.
    let frames: Vec<GreyImage> = (0..6)
        .map(|k| {
            let tool = path[k] + (path[k + 1] - path[k]) * 0.4;
            let mut disks = markers(&path);
            disks.insert(0, Disk::new(tool.x, tool.y, TOOL_RADIUS, BRIGHT));
            frame(&disks, 10 + k as u64)
        })
        .collect();
    let mut checksum = 0.0;
    for image in &frames {
        let blobs = perception.detect(image).unwrap();
        checksum += tracker.update(blobs).static_residual_px.unwrap_or(0.0);
    }
    let before = on_this_thread();
    for k in 0..100 {
        let blobs = perception.detect(&frames[k % frames.len()]).unwrap();
        let report = tracker.update(blobs);
        checksum += report.static_residual_px.unwrap_or(0.0) + report.seen as f64;
    }
    let after = on_this_thread();
    assert!(checksum.is_finite());
    assert_eq!(after - before, 0, "heap allocations in detect() + update()");
}

#[test]
fn the_vision_loop_allocates_nothing_per_frame_through_the_camera_faults() {
    use nalgebra::Vector3;
    use visforce_vision::guidance::{VisionError, VisionGuidance, VisionParams};

    let path = s_path_pixels();
    let mut guidance = VisionGuidance::new(VisionParams::default()).unwrap();
    guidance
        .set_reference_image(&frame(&markers(&path), 1))
        .unwrap();
    let with_tool = |points: &[Vector2<f64>], seed| {
        let mut disks = markers(points);
        let tool = points[2] + Vector2::new(6.0, 2.0);
        disks.insert(0, Disk::new(tool.x, tool.y, TOOL_RADIUS, BRIGHT));
        frame(&disks, seed)
    };
    let plain = with_tool(&path, 2);
    let mut blocked = GreyImage::new(IMAGE_SIZE, IMAGE_SIZE);
    blocked.pixels_mut().fill(BACKGROUND as u8);
    let mut bright = plain.clone();
    for p in bright.pixels_mut() {
        *p = (f64::from(*p) * 2.0).min(255.0) as u8;
    }
    // The camera turned 10° about the image centre: a move (without an estimate to turn, not
    // followed as a turn), then the map measured again.
    let (c, s) = (10f64.to_radians().cos(), 10f64.to_radians().sin());
    let centre = Vector2::new(127.5, 127.5);
    let turned_path: Vec<Vector2<f64>> = path
        .iter()
        .map(|p| centre + nalgebra::Matrix2::new(c, -s, s, c) * (p - centre))
        .collect();
    let turned = with_tool(&turned_path, 3);
    let sequence = [&plain, &plain, &blocked, &bright, &plain]
        .into_iter()
        .chain([&turned; 8]);
    let marker = Vector3::new(0.6, 0.0, 0.3);
    guidance.set_collecting(true);
    let mut frames = 0;
    let mut before = on_this_thread();
    for (k, image) in sequence.enumerate() {
        let t = k as f64 / 30.0;
        guidance.record_kinematics(t, &(marker - Vector3::z() * 0.1), &marker);
        let result = guidance.on_frame(image, t, false, &Vector3::z(), &Vector3::zeros());
        if k == 0 {
            before = on_this_thread();
        }
        match result {
            Ok(_) | Err(VisionError::ViewBlocked { .. }) => frames += 1,
            Err(e) => panic!("frame {k}: {e}"),
        }
    }
    let after = on_this_thread();
    assert_eq!(frames, 13);
    assert!(guidance.camera_moved(), "the turn was not seen");
    assert!(guidance.point_count() > 5, "no calibration points kept");
    assert_eq!(
        after - before,
        0,
        "heap allocations in VisionGuidance::on_frame"
    );
}
