//! The controller does not touch the heap with vision guidance either (issue 8): through the
//! calibration passes, tracking, a camera move and its recovery, no simulation step after the
//! first allocates — counted on the thread that runs them, around each whole step, so the
//! controller's `step` and `on_frame` are covered together with the plant, the camera and the
//! sensors. The camera estimates are served between steps, outside the count, as a worker
//! thread would serve them on a robot.

use visforce_control::TaskState;
use visforce_sim::{NullSink, Scenario, Simulation, StepOutcome};
use visforce_test_support::alloc::{on_this_thread, Counting};

// Counted on the thread that runs the steps.
#[global_allocator]
static GLOBAL: Counting = Counting;

#[test]
fn vision_guided_steps_and_frames_do_not_allocate_through_a_camera_move() {
    // The knock shifts the camera 20 mm as well as turning it: the full recovery.
    let mut scenario = Scenario::builtin("camera-moved").expect("builtin");
    scenario.set("camera.move_shift_m=0.02").expect("a key");
    let mut sim = Simulation::new(&scenario).expect("valid scenario");
    sim.serve_estimates(false);
    let mut sink = NullSink;
    let mut states = Vec::new();
    let mut estimates = 0;
    let mut step_allocations = Vec::new();
    loop {
        let before = on_this_thread();
        let outcome = sim.step(&mut sink).expect("step");
        step_allocations.push(on_this_thread() - before);
        let controller = sim.controller_mut();
        let state = controller.state();
        if states.last() != Some(&state) {
            states.push(state);
        }
        if let Some(request) = controller.estimate_request() {
            let result = request.solve();
            assert!(controller.install_estimate(result), "estimate discarded");
            estimates += 1;
        }
        if outcome != StepOutcome::Running {
            break;
        }
    }
    eprintln!("states {states:?}, {estimates} estimates");
    assert_eq!(sim.controller_mut().state(), TaskState::Done, "{states:?}");
    // Free-space pass, on-surface refinement, the recovery.
    assert_eq!(estimates, 3);
    assert!(states.contains(&TaskState::Hold), "no recovery: {states:?}");
    // The first step builds the run (the reference frame, the sink's start).
    let allocating: Vec<(usize, usize)> = step_allocations
        .iter()
        .copied()
        .enumerate()
        .skip(1)
        .filter(|&(_, n)| n > 0)
        .take(10)
        .collect();
    assert!(allocating.is_empty(), "(tick, allocations): {allocating:?}");
}
