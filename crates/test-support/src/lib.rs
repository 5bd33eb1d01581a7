//! Helpers the workspace's tests share, each in one place (issue 20, "Everything in its home"):
//! a counting global allocator for the no-allocation tests ([`alloc`]), SPEC §5's S-path
//! ([`S_PATH`]), with the `arm` feature the PUMA 560 with SPEC §1's stylus ([`stylus`]), and
//! with the `sim` feature scenario builders and runs ([`scenario`]).
//!
//! A dev-dependency only; never published.

pub mod alloc;
#[cfg(feature = "sim")]
pub mod scenario;
#[cfg(feature = "arm")]
pub mod stylus;

/// The S-path of SPEC §5 (0.277 m, turns ≤ 17°): (x, y) in B, m, in order — the markers of the
/// built-in `flat`, `sloped` and `camera-moved` scenarios (`visforce_sim::scenario::S_PATH`,
/// which the simulator's tests check equal to this).
pub const S_PATH: [[f64; 2]; 9] = [
    [0.52, -0.10],
    [0.55, -0.075],
    [0.58, -0.05],
    [0.60, -0.02],
    [0.61, 0.01],
    [0.62, 0.04],
    [0.64, 0.07],
    [0.66, 0.095],
    [0.68, 0.12],
];
