//! EtherCAT timings: packing and unpacking the CST images exchanged every cycle
//! (crates/ethercat-drive/src/pdo.rs), and the virtual servo drive processing one cyclic
//! frame (crates/virtual-drive).
#![allow(clippy::unwrap_used, clippy::expect_used, missing_docs)]

mod common;

use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use ethercat_drive::cia402::PowerState;
use ethercat_drive::cia402::{Controlword, ModeOfOperation, Statusword};
use ethercat_drive::pdo::{CstInputs, CstOutputs};
use fourbar_core::Integrator;
use fourbar_core::params::RobotParams;
use virtual_drive::testing::{bring_to_op_cst, cst_cycle_frame, working_counter};
use virtual_drive::{DriveConfig, FrameOutcome, PlantClock, VirtualDrive, four_bar_plant};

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

fn virtual_drive(c: &mut Criterion) {
    // The drive in OP with the CST mapping, the thesis four-bar as its plant (RK4), one plant
    // step of 1 ms per cycle frame, as `fourbar virtual-drive` runs it.
    let config = DriveConfig {
        clock: PlantClock::Lockstep { dt_s: 1e-3 },
        ..DriveConfig::default()
    };
    let plant = four_bar_plant(RobotParams::THESIS, 0.0, Integrator::Rk4).unwrap();
    let mut drive = VirtualDrive::new(config, plant).unwrap();
    let mut now_ns = 0u64;
    bring_to_op_cst(&mut drive, now_ns).unwrap();
    // CiA 402: shutdown, switch on, enable operation.
    for cw in [0x0006u16, 0x0007, 0x000F, 0x000F] {
        now_ns += 1_000_000;
        let mut f = cst_cycle_frame(0, cw);
        assert_eq!(drive.process_frame(&mut f, now_ns), FrameOutcome::Reply);
    }
    assert_eq!(drive.status().power_state, PowerState::OperationEnabled);
    // A small torque so the plant moves (20 ‰ of 128 mN·m at the motor).
    let template = cst_cycle_frame(20, 0x000F);
    let mut frame = template.clone();
    assert_eq!(
        drive.process_frame(&mut frame, now_ns + 1_000_000),
        FrameOutcome::Reply
    );
    assert_eq!(working_counter(&frame, 0), Some(3));
    now_ns += 1_000_000;
    c.benchmark_group("drive").bench_function(
        "one virtual-drive cycle frame (LRW 20 B + FPRD AL status): ESC datagrams, PDO in/out, CiA 402, four-bar RK4 step 1 ms",
        |b| {
            b.iter(|| {
                frame.copy_from_slice(&template);
                now_ns += 1_000_000;
                drive.process_frame(black_box(&mut frame), now_ns)
            });
        },
    );
    assert!(drive.status().theta1_rad.is_finite());
}

criterion_group! {
    name = benches;
    config = common::fast();
    targets = pdo, virtual_drive
}
criterion_main!(benches);
