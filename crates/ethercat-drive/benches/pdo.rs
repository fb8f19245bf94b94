//! Process-data handling of one master cycle, without the bus.
#![allow(missing_docs)]

use criterion::{Criterion, criterion_group, criterion_main};
use ethercat_drive::cia402::{Cia402Master, Controlword, ModeOfOperation, Statusword, Target};
use ethercat_drive::pdo::{CstInputs, CstOutputs};
use ethercat_drive::units::DriveUnits;
use std::hint::black_box;

fn bench(c: &mut Criterion) {
    let units = DriveUnits::default();
    let inputs = CstInputs {
        position_counts: 123_456,
        torque_actual_per_mille: -321,
        statusword: Statusword(0x1637),
        mode_display: ModeOfOperation::CyclicSyncTorque,
        velocity_counts_per_s: -54_321,
    };
    let mut in_buf = [0u8; CstInputs::LEN];
    inputs.pack(&mut in_buf).unwrap_or_default();
    let mut out_buf = [0u8; CstOutputs::LEN];
    // Pack the 6 output bytes (0x6071, 0x6040, 0x6060 + pad).
    c.bench_function("pdo/pack_cst_outputs", |b| {
        let out = CstOutputs {
            target_torque_per_mille: 42,
            controlword: Controlword::ENABLE_OPERATION_CMD,
            mode: ModeOfOperation::CyclicSyncTorque,
        };
        b.iter(|| black_box(&out).pack(black_box(&mut out_buf)));
    });
    // Unpack the 14 input bytes (0x6064, 0x6077, 0x6041, 0x6061 + pad, 0x606C).
    c.bench_function("pdo/unpack_cst_inputs", |b| {
        b.iter(|| CstInputs::unpack(black_box(&in_buf)));
    });
    c.bench_function(
        // One master cycle's data work: unpack inputs, decode the power state, counts → rad
        // and rad/s, N·m → ‰ with the limit, the controlword, pack outputs.
        "pdo/master_cycle_data",
        |b| {
            let mut cia = Cia402Master::new();
            b.iter(|| {
                let i = CstInputs::unpack(black_box(&in_buf)).unwrap_or_default();
                let theta = units.counts_to_link_rad(i.position_counts);
                let omega = units.counts_per_s_to_link_rad_s(i.velocity_counts_per_s);
                let tau = black_box(0.01 * theta + 0.001 * omega);
                let cmd = units.link_nm_to_command(tau, 1000).unwrap_or(
                    ethercat_drive::units::TorqueCommand {
                        per_mille: 0,
                        saturated: false,
                    },
                );
                let out = CstOutputs {
                    target_torque_per_mille: cmd.per_mille,
                    controlword: cia.step(i.statusword.state(), Target::OperationEnabled),
                    mode: ModeOfOperation::CyclicSyncTorque,
                };
                out.pack(&mut out_buf)
            });
        },
    );
}

criterion_group!(benches, bench);
criterion_main!(benches);
