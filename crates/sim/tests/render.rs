//! The renderer allocates nothing per frame after its first (SPEC §4 Images; STYLE "Fixed
//! sizes, no allocation"): counted with a global allocator, per thread.

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;

use nalgebra::{Matrix3, Vector3};
use visforce_control::vision::{CameraIntrinsics, CameraPose, GreyImage};
use visforce_sim::camera::LensDistortion;
use visforce_sim::noise::Gaussian;
use visforce_sim::render::{MarkerDisk, RenderConfig, Renderer, ToolGeometry};

struct Counting;

thread_local! {
    static ALLOCATIONS: Cell<usize> = const { Cell::new(0) };
}

// SAFETY: forwards to the system allocator; the counter is a const-initialised thread-local
// `Cell`, which neither allocates nor needs a destructor.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        ALLOCATIONS.with(|n| n.set(n.get() + 1));
        unsafe { System.alloc(layout) }
    }

    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }

    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        ALLOCATIONS.with(|n| n.set(n.get() + 1));
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

fn allocations() -> usize {
    ALLOCATIONS.with(Cell::get)
}

#[test]
fn rendering_a_frame_does_not_allocate() {
    let k = CameraIntrinsics::default();
    let rotation = Matrix3::from_diagonal(&Vector3::new(1.0, -1.0, -1.0));
    let pose = CameraPose {
        rotation,
        translation: -(rotation * Vector3::new(0.6, 0.0, 2.2)),
    };
    let markers: Vec<MarkerDisk> = (0..9)
        .map(|i| MarkerDisk {
            center: Vector3::new(0.52 + 0.02 * f64::from(i), 0.01 * f64::from(i), 0.2),
            normal: Vector3::z(),
        })
        .collect();
    let tip = Vector3::new(0.6, 0.02, 0.21);
    let tool = ToolGeometry {
        tip,
        top: tip + Vector3::new(0.0, 0.0, 0.15),
        marker: tip + Vector3::new(0.0, 0.0, 0.10),
    };
    for config in [
        RenderConfig::default(),
        RenderConfig {
            blur_sigma_px: 1.2,
            ..RenderConfig::default()
        },
    ] {
        let mut renderer = Renderer::new(config, k);
        let mut out = GreyImage::new(k.width, k.height);
        let mut noise = Gaussian::new(3, 0);
        renderer.render(&pose, &markers, Some(&tool), &mut noise, &mut out);
        let before = allocations();
        for _ in 0..5 {
            renderer.render(&pose, &markers, Some(&tool), &mut noise, &mut out);
            renderer.render(&pose, &markers[..3], None, &mut noise, &mut out);
        }
        assert_eq!(allocations() - before, 0, "blur σ {}", config.blur_sigma_px);
    }
}

#[test]
fn distorting_a_frame_does_not_allocate_after_the_first() {
    let k = CameraIntrinsics::default();
    let mut frame = GreyImage::new(k.width, k.height);
    for (i, p) in frame.pixels_mut().iter_mut().enumerate() {
        *p = (i % 251) as u8;
    }
    let original = frame.clone();
    let mut lens = LensDistortion::new(2.0);
    lens.apply(&k, &mut frame);
    assert_ne!(frame, original, "k1 = 2 changed nothing");
    let before = allocations();
    for _ in 0..5 {
        lens.apply(&k, &mut frame);
    }
    assert_eq!(allocations() - before, 0);
}
