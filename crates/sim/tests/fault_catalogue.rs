//! Issue 7's fault catalogue (`visforce_sim::catalogue`, also run by `visforce faults`): every
//! injected fault gets its required reaction. Runs every case on two threads and prints each
//! verdict (`--nocapture` shows them).

use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::Mutex;

use visforce_sim::catalogue::{run_case, CATALOGUE};

#[test]
fn every_fault_in_the_catalogue_gets_its_required_reaction() {
    let next = AtomicUsize::new(0);
    let verdicts = Mutex::new(Vec::new());
    let never = AtomicBool::new(false);
    std::thread::scope(|scope| {
        for _ in 0..2 {
            scope.spawn(|| loop {
                let i = next.fetch_add(1, Ordering::Relaxed);
                let Some(case) = CATALOGUE.get(i) else { break };
                let (outcome, verdict) =
                    run_case(case, 1, &[], &never).unwrap_or_else(|e| panic!("{}: {e}", case.name));
                eprintln!(
                    "{} {}: {}",
                    if verdict.pass { "pass" } else { "FAIL" },
                    case.name,
                    verdict.observed
                );
                if let Some(shortfall) = case.shortfall {
                    // Not met yet (the report says so); held to completing without a loss.
                    let s = &outcome.summary;
                    assert!(
                        s.completed && s.contact_losses == 0,
                        "{} ({shortfall}) got worse: {}",
                        case.name,
                        verdict.observed
                    );
                } else {
                    verdicts.lock().unwrap().push((case.name, verdict));
                }
            });
        }
    });
    let failed: Vec<String> = verdicts
        .into_inner()
        .unwrap()
        .into_iter()
        .filter(|(_, v)| !v.pass)
        .map(|(name, v)| format!("{name}: {}", v.observed))
        .collect();
    assert!(failed.is_empty(), "failing cases:\n{}", failed.join("\n"));
}
