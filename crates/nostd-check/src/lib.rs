//! Links the controller that runs — fourbar-core's [`Controller`] with its learner and
//! zero-phase Q filter — and the no_std modules of ethercat-drive into a `#![no_std]` static
//! library with its own panic handler and no global allocator. If `std` creeps in through any
//! dependency, the two `panic_impl` lang items collide; if `alloc` does, linking demands a
//! global allocator. Either way this crate stops building, and the test command fails.
//!
//! The controllers live in `static`s of uninitialised memory (`.bss`: RAM, no flash), as
//! firmware would keep them; their sizes in the symbol table are the static RAM the
//! controller needs for 3 000 and 16 384 samples per cycle: `FOURBAR_CONTROLLER_3000` and
//! `FOURBAR_CONTROLLER_16384` with the default law (P-type with a zero-phase Q filter), and
//! `FOURBAR_CONTROLLER_NORM_OPTIMAL_3000` / `_16384` able to run the norm-optimal law too.
//! `scripts/test` prints them.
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
use ilc::{Injection, LawConfig, NormOptimalConfig, QFilter};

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

/// The thesis cycle at 1 kHz, with the norm-optimal law's storage.
#[unsafe(no_mangle)]
static mut FOURBAR_CONTROLLER_NORM_OPTIMAL_3000: MaybeUninit<Controller<FourBarModel, 3000, 3000>> =
    MaybeUninit::uninit();

/// 16 384 samples per cycle, with the norm-optimal law's storage.
#[unsafe(no_mangle)]
static mut FOURBAR_CONTROLLER_NORM_OPTIMAL_16384: MaybeUninit<
    Controller<FourBarModel, 16_384, 16_384>,
> = MaybeUninit::uninit();

/// The plant the proof's controller drives (the firmware would read an encoder instead).
static mut PLANT: MaybeUninit<Plant<FourBarModel>> = MaybeUninit::uninit();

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

/// The norm-optimal law with its default weights, the rest as [`settings`].
fn norm_optimal_settings(period_s: f64) -> ControllerSettings {
    let mut s = settings(period_s);
    s.ilc.injection = Injection::SerialPosition;
    s.norm_optimal = Some(NormOptimalConfig::DEFAULT);
    s.norm_optimal_feedback = true;
    s
}

/// Builds both controllers in their statics and the simulated plant. Returns 0, or −1 if a
/// controller refused its settings. Call once, before [`fourbar_nostd_step`].
#[unsafe(no_mangle)]
pub extern "C" fn fourbar_nostd_init() -> i32 {
    let model = FourBarModel::thesis();
    // SAFETY: single-threaded firmware-style use; nothing else references these statics.
    let (small, large, norm_small, norm_large, plant) = unsafe {
        (
            &mut *addr_of_mut!(FOURBAR_CONTROLLER_3000),
            &mut *addr_of_mut!(FOURBAR_CONTROLLER_16384),
            &mut *addr_of_mut!(FOURBAR_CONTROLLER_NORM_OPTIMAL_3000),
            &mut *addr_of_mut!(FOURBAR_CONTROLLER_NORM_OPTIMAL_16384),
            &mut *addr_of_mut!(PLANT),
        )
    };
    plant.write(Plant::new(model, 0.0, Integrator::Rk4));
    let ok_small = Controller::init(small, model, &settings(1e-3)).is_ok();
    // The thesis cycle at 4 kHz: 12 000 samples.
    let ok_large = Controller::init(large, model, &settings(0.25e-3)).is_ok();
    let ok_norm = Controller::init(norm_small, model, &norm_optimal_settings(1e-3)).is_ok()
        && Controller::init(norm_large, model, &norm_optimal_settings(0.25e-3)).is_ok();
    if ok_small && ok_large && ok_norm {
        0
    } else {
        -1
    }
}

/// One 1-kHz controller step at sample `i` of the thesis cycle on the simulated plant, with
/// the torque packed for the drive; at the cycle's last sample, also the learning update.
/// Returns the packed target torque, or `i16::MIN` if anything failed.
#[unsafe(no_mangle)]
pub extern "C" fn fourbar_nostd_step(i: usize) -> i16 {
    step(i).unwrap_or(i16::MIN)
}

/// The same with the norm-optimal controller (`FOURBAR_CONTROLLER_NORM_OPTIMAL_3000`) on the
/// same plant: links the law's between-cycle update.
#[unsafe(no_mangle)]
pub extern "C" fn fourbar_nostd_step_norm_optimal(i: usize) -> i16 {
    // SAFETY: single-threaded use after `fourbar_nostd_init`, which initialised both.
    let (c, plant) = unsafe {
        (
            (*addr_of_mut!(FOURBAR_CONTROLLER_NORM_OPTIMAL_3000)).assume_init_mut(),
            (*addr_of_mut!(PLANT)).assume_init_mut(),
        )
    };
    step_on(c, plant, i).unwrap_or(i16::MIN)
}

fn step(i: usize) -> Option<i16> {
    // SAFETY: single-threaded use after `fourbar_nostd_init`, which initialised both.
    let (c, plant) = unsafe {
        (
            (*addr_of_mut!(FOURBAR_CONTROLLER_3000)).assume_init_mut(),
            (*addr_of_mut!(PLANT)).assume_init_mut(),
        )
    };
    step_on(c, plant, i)
}

fn step_on<const N: usize, const NO: usize>(
    c: &mut Controller<FourBarModel, N, NO>,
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
