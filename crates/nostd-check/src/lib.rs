//! Links the controller that runs — fourbar-core's [`Controller`] with its learner and
//! zero-phase Q filter — and the no_std modules of ethercat-drive into a `#![no_std]` static
//! library with its own panic handler and no global allocator. If `std` creeps in through any
//! dependency, the two `panic_impl` lang items collide; if `alloc` does, linking demands a
//! global allocator. Either way this crate stops building, and the test command fails.
//!
//! The controllers live in `static`s of uninitialised memory (`.bss`: RAM, no flash), as
//! firmware would keep them; their sizes (`FOURBAR_CONTROLLER_3000`, `FOURBAR_CONTROLLER_16384`
//! in the symbol table) are the static RAM the controller needs for 3 000 and 16 384 samples
//! per cycle. `scripts/test` prints them. A third, `FOURBAR_CONTROLLER_NORM_OPTIMAL_3000`, runs
//! the norm-optimal law (its linearisation at init, the backward pass between cycles, the
//! feedback form in the step), so that code is in the proof too.
//!
//! Build it alone (`cargo build -p nostd-check --profile nostd`): in a whole-workspace build,
//! Cargo unifies features with the std crates and the proof would not be about these crates.
#![no_std]

use core::mem::MaybeUninit;
use core::panic::PanicInfo;
use core::ptr::addr_of_mut;

use ethercat_drive::pdo::CstOutputs;
use fourbar_core::controller::{Controller, ControllerSettings};
use fourbar_core::integrate::Integrator;
use fourbar_core::plant::Plant;
use fourbar_core::{FourBarModel, Model};
use ilc::{Injection, LawConfig, QFilter};

#[panic_handler]
fn panic(_info: &PanicInfo<'_>) -> ! {
    loop {}
}

/// The thesis cycle at 1 kHz.
#[unsafe(no_mangle)]
static mut FOURBAR_CONTROLLER_3000: MaybeUninit<Controller<FourBarModel, 3000>> =
    MaybeUninit::uninit();

/// The longest cycle the application supports (16.4 s at 1 kHz, or the thesis cycle at 4 kHz).
#[unsafe(no_mangle)]
static mut FOURBAR_CONTROLLER_16384: MaybeUninit<Controller<FourBarModel, 16_384>> =
    MaybeUninit::uninit();

/// The thesis cycle at 1 kHz under the norm-optimal law (the same type: the law's storage is
/// part of every controller).
#[unsafe(no_mangle)]
static mut FOURBAR_CONTROLLER_NORM_OPTIMAL_3000: MaybeUninit<Controller<FourBarModel, 3000>> =
    MaybeUninit::uninit();

/// The plant the proof's controller drives (the firmware would read an encoder instead).
static mut PLANT: MaybeUninit<Plant<FourBarModel>> = MaybeUninit::uninit();

/// The plant of the norm-optimal controller.
static mut PLANT_NORM_OPTIMAL: MaybeUninit<Plant<FourBarModel>> = MaybeUninit::uninit();

/// The application's default learning law: P-type 0.65, full-reference injection, zero-phase
/// second-order Butterworth Q at 20 Hz (a `period_s` control period).
fn settings(period_s: f64) -> ControllerSettings {
    let mut s = ControllerSettings::thesis();
    s.period_s = period_s;
    s.ilc.ts_s = period_s;
    s.ilc.law = LawConfig::p_type(0.65);
    s.ilc.injection = Injection::SerialFull;
    s.ilc.q_filter = QFilter::Butterworth {
        cutoff_hz: 20.0,
        order: 2,
    };
    s
}

/// The norm-optimal law with its default weights, serial position injection, current-cycle
/// feedback form, at 1 kHz.
fn norm_optimal_settings() -> ControllerSettings {
    let mut s = ControllerSettings::thesis();
    s.ilc.injection = Injection::SerialPosition;
    s.norm_optimal = Some(ilc::NormOptimalConfig {
        change_weight: 1e-3,
        ..ilc::NormOptimalConfig::DEFAULT
    });
    s.norm_optimal_feedback = true;
    s
}

/// Builds the controllers in their statics and the simulated plant. Returns 0, or −1 if a
/// controller refused its settings. Call once, before [`fourbar_nostd_step`].
#[unsafe(no_mangle)]
pub extern "C" fn fourbar_nostd_init() -> i32 {
    let model = FourBarModel::thesis();
    // SAFETY: single-threaded firmware-style use; nothing else references these statics.
    let (small, large, norm, plant, plant_norm) = unsafe {
        (
            &mut *addr_of_mut!(FOURBAR_CONTROLLER_3000),
            &mut *addr_of_mut!(FOURBAR_CONTROLLER_16384),
            &mut *addr_of_mut!(FOURBAR_CONTROLLER_NORM_OPTIMAL_3000),
            &mut *addr_of_mut!(PLANT),
            &mut *addr_of_mut!(PLANT_NORM_OPTIMAL),
        )
    };
    plant.write(Plant::new(model, 0.0, Integrator::Rk4));
    plant_norm.write(Plant::new(model, 0.0, Integrator::Rk4));
    let ok_small = Controller::init(small, model, &settings(1e-3)).is_ok();
    // The thesis cycle at 4 kHz: 12 000 samples.
    let ok_large = Controller::init(large, model, &settings(0.25e-3)).is_ok();
    let ok_norm = Controller::init(norm, model, &norm_optimal_settings()).is_ok();
    if ok_small && ok_large && ok_norm {
        0
    } else {
        -1
    }
}

/// One 1-kHz controller step at sample `i` of the thesis cycle on the simulated plant, with
/// the torque packed for the drive; at the cycle's last sample, also the learning update. The
/// default law's controller and the norm-optimal one each step their own plant. Returns the
/// default law's packed target torque, or `i16::MIN` if anything failed.
#[unsafe(no_mangle)]
pub extern "C" fn fourbar_nostd_step(i: usize) -> i16 {
    // SAFETY: single-threaded use after `fourbar_nostd_init`, which initialised all four.
    let (c, plant, norm, plant_norm) = unsafe {
        (
            (*addr_of_mut!(FOURBAR_CONTROLLER_3000)).assume_init_mut(),
            (*addr_of_mut!(PLANT)).assume_init_mut(),
            (*addr_of_mut!(FOURBAR_CONTROLLER_NORM_OPTIMAL_3000)).assume_init_mut(),
            (*addr_of_mut!(PLANT_NORM_OPTIMAL)).assume_init_mut(),
        )
    };
    match (step(c, plant, i), step(norm, plant_norm, i)) {
        (Some(packed), Some(_)) => packed,
        _ => i16::MIN,
    }
}

fn step(
    c: &mut Controller<FourBarModel, 3000>,
    plant: &mut Plant<FourBarModel>,
    i: usize,
) -> Option<i16> {
    let out = c.step(i, plant.theta1_rad, plant.theta1d_rad_s).ok()?;
    plant.step(out.tau_link_nm, c.period_s()).ok()?;
    if i + 1 == c.samples_per_cycle() {
        c.end_cycle().ok()?;
    }
    let motor_nm = c.model().motor_torque_nm(out.tau_link_nm);
    let packed = CstOutputs {
        target_torque_per_mille: (motor_nm / 0.128 * 1000.0) as i16,
        ..CstOutputs::default()
    };
    let mut buf = [0u8; CstOutputs::LEN];
    packed.pack(&mut buf).ok()?;
    Some(i16::from_le_bytes([buf[0], buf[1]]))
}
