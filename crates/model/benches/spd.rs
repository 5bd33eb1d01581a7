//! The 7×7 Cholesky factorisation and solve of the control tick: visforce's [`SpdFactor`]
//! against nalgebra's `Cholesky`. Run: `cargo bench -p visforce-model --bench spd`.

use divan::{black_box, Bencher};
use nalgebra::{Cholesky, SMatrix, SVector};
use visforce_model::SpdFactor;

fn main() {
    divan::main();
}

fn spd() -> (SMatrix<f64, 7, 7>, SVector<f64, 7>) {
    let b = SMatrix::<f64, 7, 7>::from_fn(|i, j| ((i * 7 + j * 3) % 11) as f64 * 0.1 - 0.4);
    let a = b * b.transpose() + SMatrix::identity() * 0.2;
    (a, SVector::from_fn(|i, _| i as f64 - 2.5))
}

#[divan::bench]
fn factor_spd(b: Bencher) {
    let (a, _) = spd();
    b.bench_local(|| SpdFactor::new(black_box(&a)));
}

#[divan::bench]
fn factor_nalgebra(b: Bencher) {
    let (a, _) = spd();
    b.bench_local(|| Cholesky::new(black_box(a)));
}

#[divan::bench]
fn solve_spd(b: Bencher) {
    let (a, v) = spd();
    let f = SpdFactor::new(&a).unwrap();
    b.bench_local(|| black_box(&f).solve(black_box(&v)));
}

#[divan::bench]
fn solve_nalgebra(b: Bencher) {
    let (a, v) = spd();
    let f = Cholesky::new(a).unwrap();
    b.bench_local(|| black_box(&f).solve(black_box(&v)));
}
