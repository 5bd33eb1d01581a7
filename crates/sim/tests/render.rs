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

#[test]
fn the_camera_rig_captures_and_delivers_without_allocating_after_the_first_frame() {
    use visforce_sim::camera_rig::CameraRig;
    use visforce_sim::faults::FaultClock;
    use visforce_sim::scenario::{FaultPhase, Scenario};

    // Every camera fault on: drops, latency (several frames in flight), specks, a lighting
    // change from 0.2 s, a blocked view from 0.5 s to 0.7 s, and lens distortion.
    let mut scenario = Scenario::builtin("sloped").unwrap();
    for key in [
        "faults.frame_drop_rate=0.3",
        "faults.frame_latency_s=0.2",
        "faults.spurious_blobs=20",
        "faults.lighting_at_s=0.2",
        "faults.lighting_gain=1.5",
        "faults.occlusion_at_s=0.5",
        "faults.occlusion_s=0.2",
        "camera.distortion_k1=0.5",
    ] {
        scenario.set(key).unwrap();
    }
    let surface = visforce_sim::runner::surface_of(&scenario);
    let lifted = [Vector3::new(0.55, -0.07, 0.2), Vector3::new(0.6, 0.0, 0.2)];
    let mut rig = CameraRig::new(&scenario, &surface, &lifted);
    let clock = FaultClock::new(FaultPhase::Run);
    let tip = Vector3::new(0.6, 0.02, 0.21);
    let tool = ToolGeometry {
        tip,
        top: tip + Vector3::new(0.0, 0.0, 0.10),
        marker: tip + Vector3::new(0.0, 0.0, 0.10),
    };
    rig.reference_frame();
    let mut before = None;
    let (mut delivered, mut checksum) = (0, 0u64);
    for tick in 0..1000 {
        let t = f64::from(tick) * 1e-3;
        while let Some((_, image)) = rig.arrived(t) {
            checksum += u64::from(image.pixels()[1000]);
            delivered += 1;
            rig.delivered(None);
        }
        if rig.due(t) {
            rig.capture(t, &tool, &clock);
            before.get_or_insert_with(allocations);
        }
    }
    let after = allocations();
    assert!(delivered > 10 && rig.dropped() > 0, "{delivered} delivered");
    assert!(checksum > 0);
    assert_eq!(after - before.unwrap(), 0, "heap allocations per frame");
}
