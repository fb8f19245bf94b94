//! Links fourbar-core and ilc into a `#![no_std]` static library with its own panic handler
//! and no global allocator. If `std` creeps in through any dependency, the two `panic_impl`
//! lang items collide; if `alloc` does, linking demands a global allocator. Either way this
//! crate stops building, and the test command fails.
#![no_std]

use core::panic::PanicInfo;

use fourbar_core::{Model, Reduced};

#[panic_handler]
fn panic(_info: &PanicInfo<'_>) -> ! {
    loop {}
}

/// Forces code from both crates to be compiled and linked into this library.
#[unsafe(no_mangle)]
pub extern "C" fn fourbar_nostd_check(theta1dd_rad_s2: f64) -> f64 {
    let r = Reduced {
        mass_kgm2: 1.0,
        bias_nm: 0.0,
        friction_nm: 0.0,
    };
    let _ = core::mem::size_of::<&dyn Model>();
    r.torque_nm(theta1dd_rad_s2)
}
