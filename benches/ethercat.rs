//! EtherCAT process-data timings: packing and unpacking the CST images exchanged every
//! cycle (crates/ethercat-drive/src/pdo.rs).
#![allow(clippy::unwrap_used, clippy::expect_used, missing_docs)]

mod common;

use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use ethercat_drive::cia402::{Controlword, ModeOfOperation, Statusword};
use ethercat_drive::pdo::{CstInputs, CstOutputs};

fn pdo(c: &mut Criterion) {
    let out = CstOutputs {
        target_torque_per_mille: -312,
        controlword: Controlword::ENABLE_OPERATION_CMD,
        mode: ModeOfOperation::CyclicSyncTorque,
    };
    let inp = CstInputs {
        position_counts: -1_234_567,
        torque_actual_per_mille: 250,
        statusword: Statusword(0x1237),
        mode_display: ModeOfOperation::CyclicSyncTorque,
        velocity_counts_per_s: 98_765,
    };
    // Round trip once outside the timing: a bench of a broken codec would be meaningless.
    let mut b6 = [0u8; CstOutputs::LEN];
    out.pack(&mut b6).unwrap();
    assert_eq!(CstOutputs::unpack(&b6).unwrap(), out);
    let mut b14 = [0u8; CstInputs::LEN];
    inp.pack(&mut b14).unwrap();
    assert_eq!(CstInputs::unpack(&b14).unwrap(), inp);

    let mut g = c.benchmark_group("pdo");
    g.bench_function(
        "CstOutputs pack + unpack (6 B: 0x6071, 0x6040, 0x6060)",
        |b| {
            b.iter(|| {
                black_box(&out).pack(black_box(&mut b6)).unwrap();
                CstOutputs::unpack(black_box(&b6)).unwrap()
            });
        },
    );
    g.bench_function(
        "CstInputs pack + unpack (14 B: 0x6064, 0x6077, 0x6041, 0x6061, 0x606C)",
        |b| {
            b.iter(|| {
                black_box(&inp).pack(black_box(&mut b14)).unwrap();
                CstInputs::unpack(black_box(&b14)).unwrap()
            });
        },
    );
    g.finish();
}

criterion_group! {
    name = benches;
    config = common::fast();
    targets = pdo
}
criterion_main!(benches);
