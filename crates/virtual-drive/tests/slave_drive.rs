//! The CiA 402 drive inside the virtual servo: CST torque chain and limit, encoder counts,
//! quick stop, fault and fault reset, unsupported modes, fault injection, and the four-bar
//! plant from fourbar-core. Expected numbers are derived by hand in the comments.
#![cfg(test)]

mod slave_common;
use ethercat_drive::cia402::PowerState;
use ethercat_drive::error::AlState;
use fourbar_core::{Integrator, RobotParams};
use slave_common::*;
use std::f64::consts::TAU;
use virtual_drive::{DriveConfig, Fault, FrameOutcome, TorqueBasis, VirtualDrive, four_bar_plant};

#[test]
fn torque_chain_and_torque_limit() {
    let mut b = Bench::new(DriveConfig::default());
    b.enter_op_cst();
    b.enable_cst();
    b.cst(500, 0x000F, 10);
    // 500 ‰ × 128 mN·m = 0.064 N·m at the motor, × 4 (pulley) = 0.256 N·m on the link.
    let st = b.drive.status();
    assert!((st.tau_link_nm - 0.256).abs() < 1e-15, "{}", st.tau_link_nm);
    let s = b.cst(500, 0x000F, 10);
    assert_eq!(s.torque, 500);
    assert_eq!(s.statusword & 0x0800, 0, "no internal limit");
    // 0x6072 = 300 ‰: the command is clipped, bit 11 (internal limit active) is set.
    b.sdo_write(0x6072, 0, &300u16.to_le_bytes());
    b.cst(-500, 0x000F, 10);
    let s = b.cst(-500, 0x000F, 10);
    assert_eq!(s.torque, -300);
    assert_ne!(s.statusword & 0x0800, 0, "internal limit active");
    assert!((b.drive.status().tau_link_nm + 0.3 * 0.128 * 4.0).abs() < 1e-15);
}

#[test]
fn torque_per_mille_of_rated_current() {
    let mut b = Bench::new(DriveConfig {
        torque_basis: TorqueBasis::RatedCurrent {
            torque_constant_nm_per_a: 0.05,
        },
        rated_current_ma: 3000,
        ..DriveConfig::default()
    });
    b.enter_op_cst();
    b.enable_cst();
    b.cst(200, 0x000F, 10);
    // 200 ‰ of 3 A = 0.6 A × 0.05 N·m/A = 0.03 N·m motor, × 4 = 0.12 N·m link.
    assert!((b.drive.status().tau_link_nm - 0.12).abs() < 1e-15);
}

#[test]
fn encoder_counts_follow_the_plant() {
    let mut b = Bench::new(DriveConfig {
        zero_offset_counts: 1000,
        ..DriveConfig::default()
    });
    b.enter_op_cst();
    b.enable_cst();
    // Constant link torque τ = 0.256 N·m on J = 2e-3 kg·m²: a = 128 rad/s². After n steps
    // of 1 ms from rest: θ = a (n·1e-3)² / 2, ω = a·n·1e-3.
    let n = 100;
    for _ in 0..n {
        b.cst(500, 0x000F, 10);
    }
    // The reply of the next frame carries the state after n torque steps.
    let s = b.cst(0, 0x000F, 10);
    let t = f64::from(n) * 1e-3;
    let theta = 128.0 * t * t / 2.0;
    let omega = 128.0 * t;
    // Motor side: × 4; counts: × 4096 per motor turn.
    let counts = 1000 + (theta * 4.0 / TAU * 4096.0).round() as i32;
    let vel = (omega * 4.0 / TAU * 4096.0).round() as i32;
    assert_eq!(s.position, counts);
    assert_eq!(s.velocity, vel);
    assert_eq!(
        b.drive.read_object(0x608F, 1).unwrap(),
        4096u32.to_le_bytes()
    );
    assert_eq!(b.drive.read_object(0x6091, 1).unwrap(), 4u32.to_le_bytes());
}

#[test]
fn quick_stop_brakes_then_switches_on_disabled() {
    let mut b = Bench::new(DriveConfig::default());
    b.enter_op_cst();
    b.enable_cst();
    for _ in 0..50 {
        b.cst(1000, 0x000F, 10);
    }
    assert!(b.drive.status().theta1d_rad_s > 0.0);
    // Quick stop (0x0002): quick stop active, braking with the full 0x6072 = 3000 ‰.
    b.cst(1000, 0x0002, 10);
    let s = b.cst(1000, 0x0002, 10);
    assert_eq!(s.statusword & 0x006F, 0x0007, "quick stop active");
    assert_eq!(s.torque, -3000);
    // 50 steps at 1000 ‰ are undone by ~17 steps at 3000 ‰; then switch on disabled (option 2).
    let mut steps = 0;
    while b.drive.status().power_state == PowerState::QuickStopActive {
        b.cst(1000, 0x0002, 10);
        steps += 1;
        assert!(steps < 100);
    }
    assert!((14..=20).contains(&steps), "{steps}");
    let st = b.drive.status();
    assert_eq!(st.power_state, PowerState::SwitchOnDisabled);
    // Stopped to within one braking step: |ω| ≤ 3 × 0.512 / 2e-3 × 1e-3 = 0.768 rad/s.
    assert!(
        st.theta1d_rad_s.abs() <= 0.768 + 1e-12,
        "{}",
        st.theta1d_rad_s
    );
    assert_eq!(st.tau_link_nm, 0.0);
}

#[test]
fn fault_and_fault_reset() {
    let mut b = Bench::new(DriveConfig::default());
    b.enter_op_cst();
    b.enable_cst();
    b.drive.inject(Fault::Drive { error_code: 0x7305 });
    b.cst(500, 0x000F, 10);
    let s = b.cst(500, 0x000F, 10);
    assert_eq!(s.statusword & 0x004F, 0x000F, "fault reaction active");
    let s = b.cst(500, 0x000F, 10);
    assert_eq!(s.statusword & 0x004F, 0x0008, "fault");
    assert_eq!(s.torque, 0);
    assert_eq!(b.drive.read_object(0x603F, 0).unwrap(), vec![0x05, 0x73]);
    // Fault reset is the rising edge of bit 7: holding it does not reset twice, and
    // "enable operation" does nothing in fault.
    b.cst(0, 0x0080, 10);
    let s = b.cst(0, 0x0080, 10);
    assert_eq!(
        s.statusword & 0x004F,
        0x0040,
        "switch on disabled after reset"
    );
    assert_eq!(b.drive.read_object(0x603F, 0).unwrap(), vec![0, 0]);
    b.enable_cst();
}

#[test]
fn only_cst_produces_torque() {
    let mut b = Bench::new(DriveConfig::default());
    b.enter_op_cst();
    for cw in [0x0006, 0x0007, 0x000F, 0x000F] {
        b.cst(500, cw, 8); // CSP: not supported by this drive
    }
    let s = b.cst(500, 0x000F, 8);
    assert_eq!(s.statusword & 0x006F, 0x0027);
    assert_eq!(s.mode, 0, "mode display stays 'no mode'");
    assert_eq!(s.torque, 0);
    assert_eq!(b.drive.status().tau_link_nm, 0.0);
    // Supported drive modes 0x6502: bit 9 (CST) only.
    assert_eq!(
        b.drive.read_object(0x6502, 0).unwrap(),
        (1u32 << 9).to_le_bytes()
    );
}

#[test]
fn fault_injection_on_frames() {
    let mut b = Bench::new(DriveConfig::default());
    b.enter_op_cst();
    b.enable_cst();
    let cycles = |b: &Bench| b.drive.status().stats.cycles;
    // Outputs: torque 0, controlword "enable operation", CST.
    let mut out = vec![0u8; 20];
    out[2] = 0x0F;
    out[4] = 10;
    let lrw = || frame(&[Dg::logical(LRW, 0, out.clone())]);

    // Lost before the drive: nothing happens.
    let c0 = cycles(&b);
    b.drive.inject(Fault::DropFrames { frames: 2 });
    for _ in 0..2 {
        let mut f = lrw();
        assert_eq!(
            b.drive.process_frame(&mut f, b.now_ns),
            FrameOutcome::Dropped
        );
    }
    assert_eq!(cycles(&b), c0);
    // Reply lost: the drive did process it.
    b.drive.inject(Fault::DropReplies { frames: 1 });
    let mut f = lrw();
    assert_eq!(
        b.drive.process_frame(&mut f, b.now_ns),
        FrameOutcome::Dropped
    );
    assert_eq!(cycles(&b), c0 + 1);
    // Wrong working counter: the reply comes back with the master's WKC (0).
    b.drive.inject(Fault::CorruptWorkingCounter { frames: 1 });
    let r = b.one(Dg::logical(LRW, 0, out.clone()));
    assert_eq!(r.wkc, 0);
    assert_eq!(b.one(Dg::logical(LRW, 0, out.clone())).wkc, 3);
    assert_eq!(b.drive.status().power_state, PowerState::OperationEnabled);
    // Link loss: nothing gets through; the SM watchdog takes the drive out of OP.
    b.drive.inject(Fault::LinkDown);
    let t = b.now_ns;
    let mut f = lrw();
    assert_eq!(
        b.drive.process_frame(&mut f, t + 50_000_000),
        FrameOutcome::Dropped
    );
    b.drive.tick(t + 150_000_000);
    let st = b.drive.status();
    assert_eq!(
        (st.al_state, st.al_error, st.al_status_code.0),
        (AlState::SafeOp, true, 0x001B)
    );
    assert_eq!(st.power_state, PowerState::Fault);
    b.drive.inject(Fault::LinkUp);
    b.now_ns = t + 150_000_000;
    assert_eq!(b.al(), (4, true, 0x001B));
}

#[test]
fn four_bar_plant_in_lockstep_matches_a_direct_simulation() {
    let params = RobotParams::default();
    let theta0 = 0.3;
    let plant = four_bar_plant(params, theta0, Integrator::Rk4).unwrap();
    let mut b = Bench {
        drive: VirtualDrive::new(DriveConfig::default(), plant).unwrap(),
        now_ns: 1_000_000,
    };
    let mut reference = four_bar_plant(params, theta0, Integrator::Rk4).unwrap();
    b.enter_op_cst();
    b.enable_cst();
    // 100 ‰ of 128 mN·m at the motor × transmission ratio (4) on the link.
    let tau_link = 0.1 * 0.128 * params.transmission_ratio;
    for _ in 0..200 {
        b.cst(100, 0x000F, 10);
        reference.step(tau_link, 1e-3).unwrap();
    }
    let st = b.drive.status();
    assert!(
        (st.theta1_rad - reference.theta1_rad()).abs() < 1e-12,
        "{} vs {}",
        st.theta1_rad,
        reference.theta1_rad()
    );
    assert!((st.theta1d_rad_s - reference.theta1d_rad_s()).abs() < 1e-9);
    assert!(st.theta1_rad > theta0, "the torque moved the mechanism");
    // And the position the master reads is the reference angle in counts.
    let s = b.cst(0, 0x000F, 10);
    let counts = (reference.theta1_rad() * 4.0 / TAU * 4096.0).round() as i32;
    assert_eq!(s.position, counts);
}
