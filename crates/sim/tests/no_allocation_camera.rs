//! The camera rig captures, paints, perceives and delivers frames without allocating after
//! the first (SPEC §4 Images; STYLE "Fixed sizes, no allocation"), on the painting thread as
//! in place: counted with a global allocator over every thread of the process (this file's
//! one test runs alone in its binary, so nothing else allocates meanwhile).

use nalgebra::Vector3;
use visforce_sim::camera::TrueCamera;
use visforce_sim::camera_rig::CameraRig;
use visforce_sim::faults::FaultClock;
use visforce_sim::render::ToolGeometry;
use visforce_sim::scenario::FaultPhase;
use visforce_test_support::alloc::{in_process, Counting};
use visforce_test_support::scenario::builtin;
use visforce_vision::perception::{Perception, PerceptionConfig};

// Counted over every thread of the process, the painting thread's too.
#[global_allocator]
static GLOBAL: Counting = Counting;

/// Runs a rig with every camera fault on — drops, latency (several frames in flight),
/// specks, a lighting change from 0.2 s, a blocked view from 0.5 s to 0.7 s, lens distortion
/// — for 1 s; the allocations from the first capture on, and the frames delivered.
fn run_rig(threaded: bool) -> (usize, usize) {
    let scenario = builtin(
        "sloped",
        &[
            "faults.frame_drop_rate=0.3",
            "faults.frame_latency_s=0.2",
            "faults.spurious_blobs=20",
            "faults.lighting_at_s=0.2",
            "faults.lighting_gain=1.5",
            "faults.occlusion_at_s=0.5",
            "faults.occlusion_s=0.2",
            "camera.distortion_k1=0.5",
        ],
    );
    let surface = visforce_sim::workcell::surface_of(&scenario);
    let lifted = [Vector3::new(0.55, -0.07, 0.2), Vector3::new(0.6, 0.0, 0.2)];
    let k = TrueCamera::new(&scenario.camera).intrinsics;
    let perception = Perception::new(PerceptionConfig::default(), k.width, k.height).unwrap();
    let mut rig =
        CameraRig::with_painting_thread(&scenario, &surface, &lifted, Some(perception), threaded);
    let clock = FaultClock::new(FaultPhase::Run);
    let tip = Vector3::new(0.6, 0.02, 0.21);
    let tool = ToolGeometry {
        tip,
        top: tip + Vector3::new(0.0, 0.0, 0.10),
        marker: tip + Vector3::new(0.0, 0.0, 0.10),
    };
    rig.reference_frame();
    let mut before = None;
    let (mut delivered, mut blobs) = (0, 0);
    for tick in 0..1000 {
        let t = f64::from(tick) * 1e-3;
        while let Some(arrival) = rig.arrived(t) {
            blobs += arrival.perceived.map_or(0, |p| p.map_or(0, <[_]>::len));
            delivered += 1;
            rig.delivered(None);
        }
        if rig.due(t) {
            rig.capture(t, &tool, &clock);
            before.get_or_insert_with(in_process);
        }
    }
    let allocated = in_process() - before.unwrap();
    assert!(delivered > 10 && rig.dropped() > 0, "{delivered} delivered");
    assert!(blobs > delivered, "{blobs} blobs in {delivered} frames");
    (allocated, delivered)
}

#[test]
fn the_camera_rig_paints_perceives_and_delivers_without_allocating_after_the_first_frame() {
    for threaded in [false, true] {
        let (allocated, delivered) = run_rig(threaded);
        assert_eq!(
            allocated, 0,
            "threaded {threaded}: heap allocations over {delivered} frames"
        );
    }
}
