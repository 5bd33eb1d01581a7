//! A whole built-in scenario (known path): tare, approach, ramp, 0.277 m of tracking.
//! Run: `cargo bench -p visforce-sim --bench scenario`.

use std::sync::atomic::AtomicBool;

use divan::Bencher;
use visforce_sim::{NullSink, Scenario, Simulation};

fn main() {
    divan::main();
}

#[divan::bench(args = ["flat", "sloped", "curved"], sample_count = 5, sample_size = 1)]
fn whole_scenario(b: Bencher, name: &str) {
    let scenario = Scenario::builtin(name).expect("builtin");
    b.bench_local(|| {
        let mut sim = Simulation::new(&scenario).expect("valid");
        sim.run(&mut NullSink, &mut |_| {}, &AtomicBool::new(false))
            .expect("run")
            .duration_s
    });
}
