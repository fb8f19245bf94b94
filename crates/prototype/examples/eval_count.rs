//! Evaluates the imported thesis robot N times (for instruction counts under callgrind:
//! `valgrind --tool=callgrind target/release/examples/eval_count N`, compare N = 0).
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
    let m = prototype::load(file).unwrap();
    let mut acc = 0.0;
    for i in 0..n {
        let th = (i as f64) * 0.0137;
        acc += m.reduced(black_box(th), black_box(3.0)).unwrap().mass_kgm2;
    }
    println!("{acc}");
}
