//! The imported thesis robot against an independent closed-form model.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic, missing_docs)]

mod common;

use common::*;
use fourbar_core::Model;
use prototype::PlanarModel;

fn urdf() -> PlanarModel {
    prototype::load(example("fourbar.urdf")).unwrap()
}

#[test]
fn sanity_print() {
    let m = urdf();
    for th in [0.0, 0.5, 1.0, 2.0, 3.0, 4.0, 5.0, 6.0] {
        let ev = m.evaluate(th, 2.0).unwrap();
        let h = hand(th);
        println!("{th}: {:?} hand M {} F {} | {:?}", ev.reduced, h.mass, h.bias_per_rate2 * 4.0, ev.newton_iterations);
    }
    assert_eq!(m.transmission_ratio(), 4.0);
}
