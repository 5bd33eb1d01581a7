//! One camera frame as the controller saw it, with what it made of it drawn on top: the path
//! markers and the tool marker it detected, the tool point it servoes (the predicted tip), the
//! look-ahead target and the planned direction (SPEC §4; `frame.png` of a vision run).

use std::path::Path;

use anyhow::{anyhow, Context};
use plotters::prelude::*;
use visforce_vision::guidance::VisionParams;
use visforce_vision::perception::{BlobClass, Perception};
use visforce_vision::GreyImage;

/// Upscaling of the 256×256 frame.
const SCALE: u32 = 3;

/// What to draw over the frame.
pub struct FrameOverlay<'a> {
    pub title: &'a str,
    pub image: &'a GreyImage,
    /// The tool point and the target, px (from the controller's telemetry for this frame).
    pub tool: Option<[f64; 2]>,
    pub target: Option<[f64; 2]>,
}

/// Writes `path` (PNG): the frame scaled ×3, detected blobs circled (path markers green, the
/// tool marker yellow), the tool point (cyan), the target (red) and the planned direction.
pub fn write_frame_overlay(path: &Path, overlay: &FrameOverlay) -> anyhow::Result<()> {
    crate::plot::register_font()?;
    let image = overlay.image;
    let (w, h) = (image.width() as u32, image.height() as u32);
    let (width, height) = (w * SCALE, h * SCALE + 60);
    let mut rgb = vec![255u8; (width * height * 3) as usize];
    for y in 0..h * SCALE {
        for x in 0..width {
            let v = image
                .get((x / SCALE) as usize, (y / SCALE) as usize)
                .unwrap_or(0);
            let i = ((y * width + x) * 3) as usize;
            rgb[i..i + 3].copy_from_slice(&[v, v, v]);
        }
    }
    let params = VisionParams::default();
    let mut perception = Perception::new(params.perception, image.width(), image.height())
        .map_err(|e| anyhow!("perception: {e}"))?;
    let blobs: Vec<_> = perception
        .detect(image)
        .map_err(|e| anyhow!("perception: {e}"))?
        .to_vec();
    {
        let root = BitMapBackend::with_buffer(&mut rgb, (width, height)).into_drawing_area();
        let to_px = |p: [f64; 2]| {
            (
                ((p[0] + 0.5) * f64::from(SCALE)) as i32,
                ((p[1] + 0.5) * f64::from(SCALE)) as i32,
            )
        };
        let draw =
            |e: Result<(), DrawingAreaErrorKind<_>>| e.map_err(|e| anyhow!("drawing: {e:?}"));
        for blob in &blobs {
            let colour = match blob.class {
                BlobClass::PathMarker => RGBColor(0, 170, 0),
                BlobClass::ToolMarker => RGBColor(230, 180, 0),
                BlobClass::Merged => RGBColor(200, 0, 200),
                BlobClass::Unknown => continue,
            };
            let c = to_px([blob.centroid.x, blob.centroid.y]);
            draw(root.draw(&Circle::new(c, 9, colour.stroke_width(2))))?;
        }
        if let (Some(tool), Some(target)) = (overlay.tool, overlay.target) {
            let (a, b) = (to_px(tool), to_px(target));
            // The planned direction, extended 5× past the target so that it reads.
            let far = (a.0 + 5 * (b.0 - a.0), a.1 + 5 * (b.1 - a.1));
            draw(root.draw(&PathElement::new(
                vec![a, far],
                RGBColor(0, 120, 255).stroke_width(2),
            )))?;
        }
        for (point, colour) in [
            (overlay.tool, RGBColor(0, 200, 255)),
            (overlay.target, RGBColor(230, 0, 0)),
        ] {
            if let Some(p) = point {
                let (x, y) = to_px(p);
                draw(root.draw(&PathElement::new(
                    vec![(x - 7, y), (x + 7, y)],
                    colour.stroke_width(2),
                )))?;
                draw(root.draw(&PathElement::new(
                    vec![(x, y - 7), (x, y + 7)],
                    colour.stroke_width(2),
                )))?;
            }
        }
        let font = ("sans-serif", 15).into_font();
        let text_y = (h * SCALE) as i32 + 8;
        draw(root.draw(&Text::new(
            overlay.title.to_owned(),
            (8, text_y),
            font.clone(),
        )))?;
        draw(root.draw(&Text::new(
            "green: path markers found   yellow: tool marker   cyan +: tool point (predicted tip)   red +: target   blue: planned direction",
            (8, text_y + 24),
            ("sans-serif", 11).into_font(),
        )))?;
        root.present().map_err(|e| anyhow!("drawing: {e:?}"))?;
    }
    image::save_buffer_with_format(
        path,
        &rgb,
        width,
        height,
        image::ExtendedColorType::Rgb8,
        image::ImageFormat::Png,
    )
    .with_context(|| format!("writing {}", path.display()))
}
