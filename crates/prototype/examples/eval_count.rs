//! Evaluates the imported thesis robot N times (for instruction counts under callgrind:
//! `valgrind --tool=callgrind target/release/examples/eval_count N [FILE|hand]`, compare
//! N = 0; `hand` evaluates fourbar-core's FourBarModel instead, for reference).
#![allow(clippy::unwrap_used, clippy::expect_used, missing_docs)]

use std::hint::black_box;

use fourbar_core::Model;

fn main() {
    let n: usize = std::env::args()
        .nth(1)
        .and_then(|a| a.parse().ok())
        .unwrap_or(1000);
    let file = std::env::args()
        .nth(2)
        .unwrap_or_else(|| format!("{}/../../examples/fourbar.urdf", env!("CARGO_MANIFEST_DIR")));
    if file == "hand" {
        run(&fourbar_core::FourBarModel::thesis(), n);
    } else {
        run(&prototype::load(file).unwrap(), n);
    }
}

fn run<M: Model>(m: &M, n: usize) {
    let mut acc = 0.0;
    for i in 0..n {
        let th = (i as f64) * 0.0137;
        acc += m.reduced(black_box(th), black_box(3.0)).unwrap().mass_kgm2;
    }
    println!("{acc}");
}
