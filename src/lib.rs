//! fourbar-cli: the `fourbar` command line — its subcommands ([`cli`]), the real-time loop with
//! its drives ([`rt`]: simulated, EtherCAT, virtual) and the signal handling ([`signal`]). The
//! configuration, runner, analysis and logs it calls are the `fourbar` library.

pub mod cli;
pub mod rt;
pub mod signal;
