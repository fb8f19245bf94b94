//! Links fourbar-core, ilc and the no_std modules of ethercat-drive into a `#![no_std]` static
//! library with its own panic handler and no global allocator. If `std` creeps in through any
//! dependency, the two `panic_impl` lang items collide; if `alloc` does, linking demands a
//! global allocator. Either way this crate stops building, and the test command fails.
//!
//! Build it alone (`cargo build -p nostd-check --profile nostd`): in a whole-workspace build,
//! Cargo unifies features with the std crates and the proof would not be about these crates.
#![no_std]

use core::panic::PanicInfo;

use ethercat_drive::pdo::CstOutputs;
use fourbar_core::control::{ComputedTorque, CtOptions, PidGains};
use fourbar_core::integrate::Integrator;
use fourbar_core::plant::Plant;
use fourbar_core::trajectory::{IlcCycle, Trajectory};
use fourbar_core::{FourBarModel, Model};
use ilc::{IlcConfig, LawConfig, Learner};

#[panic_handler]
fn panic(_info: &PanicInfo<'_>) -> ! {
    loop {}
}

/// One learner for the thesis cycle, in a `static` as firmware would keep it.
static mut LEARNER: Learner<3000> = Learner::empty();

/// One 1-kHz controller step of the thesis scenario at sample `i`, with the torque packed for
/// the drive: exercises the model, computed torque, the plant, the learner and PDO packing.
/// Returns the packed target torque, or `i16::MIN` if any step failed.
#[unsafe(no_mangle)]
pub extern "C" fn fourbar_nostd_step(i: usize) -> i16 {
    step(i).unwrap_or(i16::MIN)
}

fn step(i: usize) -> Option<i16> {
    let model = FourBarModel::thesis();
    let cycle = IlcCycle::THESIS;
    let reference = cycle.sample(i as f64 * 1e-3);
    let mut ct = ComputedTorque::new(
        model,
        PidGains::pid_from_response_time(0.25),
        CtOptions::default(),
    );
    let mut plant = Plant::new(model, 0.0, Integrator::Rk8);
    // SAFETY: single-threaded use; nothing else references LEARNER.
    let learner = unsafe { &mut *core::ptr::addr_of_mut!(LEARNER) };
    if learner.cycle_samples() == 0 {
        learner
            .configure(IlcConfig::with_law(LawConfig::p_type(0.5)), 3000)
            .ok()?;
    }
    let mut shifted = reference;
    shifted.pos_rad += learner.correction(i);
    let terms = ct
        .step(&shifted, plant.theta1_rad, plant.theta1d_rad_s, 1e-3)
        .ok()?;
    plant.step(terms.tau_link_nm, 1e-3).ok()?;
    learner
        .record(i, reference.pos_rad - plant.theta1_rad, 0.0)
        .ok()?;
    let motor_nm = model.motor_torque_nm(terms.tau_link_nm);
    let out = CstOutputs {
        target_torque_per_mille: (motor_nm / 0.128 * 1000.0) as i16,
        ..CstOutputs::default()
    };
    let mut buf = [0u8; CstOutputs::LEN];
    out.pack(&mut buf).ok()?;
    Some(i16::from_le_bytes([buf[0], buf[1]]))
}
