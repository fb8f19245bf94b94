//! ilc: iterative learning control for repetitive motion, `#![no_std]` without `alloc`.
#![no_std]
