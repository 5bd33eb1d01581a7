//! The camera estimate on a worker thread, as a robot would wire it (issue 8): the control
//! loop never solves an estimate. When the controller asks for one it copies the request into a
//! preallocated buffer and hands it over through a wait-free ring (`rtrb`); the worker solves
//! it and hands the result back; the control loop installs it between ticks. Here the
//! simulated workcell stands in for the robot, and the control loop runs as fast as it can, so
//! an estimate's latency in simulated time is the solve's wall time times the speed-up.
//!
//! Run: `cargo run --release -p visforce-sim --example estimate_worker [SCENARIO]`
//! (default `camera-moved`: three estimates — the free-space pass, the on-surface pass and the
//! recovery after the camera move).

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use rtrb::RingBuffer;
use visforce_sim::{NullSink, Scenario, Simulation, StepOutcome};
use visforce_vision::estimate::{EstimateRequest, EstimateResult};
use visforce_vision::guidance::ESTIMATE_CAPACITY;
use visforce_vision::CameraIntrinsics;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let name = std::env::args()
        .nth(1)
        .unwrap_or_else(|| "camera-moved".into());
    let scenario = Scenario::builtin(&name)?;
    let mut sim = Simulation::new(&scenario)?;
    // The run leaves the controller's requests to us.
    sim.serve_estimates(false);

    // Requests go out in boxes allocated here, before the loop, and come back to `spare`.
    let (mut to_worker, mut worker_in) = RingBuffer::<Box<EstimateRequest>>::new(2);
    let (mut give_back, mut spare) = RingBuffer::<Box<EstimateRequest>>::new(2);
    let (mut results_out, mut results) = RingBuffer::<EstimateResult>::new(2);
    for _ in 0..2 {
        let buffer = EstimateRequest::with_capacity(CameraIntrinsics::default(), ESTIMATE_CAPACITY);
        give_back
            .push(Box::new(buffer))
            .map_err(|_| "the spare ring is full")?;
    }
    let done = Arc::new(AtomicBool::new(false));
    let worker_done = Arc::clone(&done);
    let worker = std::thread::spawn(move || {
        let mut solved = Vec::new();
        while !worker_done.load(Ordering::Acquire) {
            let Ok(request) = worker_in.pop() else {
                std::thread::sleep(Duration::from_micros(200));
                continue;
            };
            let started = Instant::now();
            let result = request.solve();
            solved.push((request.pass, started.elapsed()));
            // Both rings hold two: the control loop has at most one request out at a time.
            let _ = results_out.push(result);
            let _ = give_back.push(request);
        }
        solved
    });

    // The control loop (on a robot: the 1 kHz real-time thread).
    let mut sink = NullSink;
    let mut requested = Vec::new();
    let mut installed = Vec::new();
    let started = Instant::now();
    loop {
        let outcome = sim.step(&mut sink)?;
        let t = sim.time();
        let controller = sim.controller_mut();
        if let Some(request) = controller.estimate_request() {
            match spare.pop() {
                Ok(mut buffer) => {
                    buffer.copy_from(request); // within its capacity: no allocation
                    requested.push((request.pass, t));
                    if to_worker.push(buffer).is_err() {
                        eprintln!("the worker's ring is full: request dropped");
                    }
                }
                Err(_) => eprintln!("no spare buffer: request dropped"),
            }
        }
        while let Ok(result) = results.pop() {
            let taken = controller.install_estimate(result);
            installed.push((t, taken));
        }
        if outcome != StepOutcome::Running {
            break;
        }
    }
    done.store(true, Ordering::Release);
    let solved = worker.join().map_err(|_| "the worker panicked")?;

    let summary = sim.summary(started.elapsed().as_secs_f64(), false);
    println!(
        "{name}: {} ({}), {:.1} s simulated in {:.2} s",
        if summary.completed {
            "completed"
        } else {
            "not completed"
        },
        summary.final_state.as_str(),
        summary.duration_s,
        started.elapsed().as_secs_f64()
    );
    for (((pass, at), (_, wall)), (installed_at, taken)) in
        requested.iter().zip(&solved).zip(&installed)
    {
        println!(
            "  {pass}: requested at {at:.3} s, solved in {:.1} ms on the worker, installed at \
             {installed_at:.3} s ({})",
            wall.as_secs_f64() * 1e3,
            if *taken { "taken" } else { "discarded" }
        );
    }
    println!(
        "  path RMS {} mm, max {} mm; camera estimate {} ° from the true camera",
        summary
            .path_rms_mm
            .map_or("—".into(), |v| format!("{v:.3}")),
        summary
            .path_max_mm
            .map_or("—".into(), |v| format!("{v:.3}")),
        summary
            .camera_angle_error_deg
            .map_or("—".into(), |v| format!("{v:.3}"))
    );
    Ok(())
}
