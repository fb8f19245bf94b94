//! Entry points of the fuzz targets. `entry.rs` is also compiled into the main workspace's
//! stable test run (tests/fuzz_regressions.rs replays fuzz/regressions and fuzz/seeds
//! through it), so a crash found here stays fixed there.
pub mod entry;
