//! SIGINT/SIGTERM for the command line: the first signal raises the library's stop flag (the
//! run stops at a clean point with a complete log), a second ends the process at once.

use std::sync::Arc;
use std::sync::atomic::AtomicBool;

use fourbar::log::LogError;

/// Returns a flag that becomes `true` on SIGINT (Ctrl-C) or SIGTERM, for the run loop to poll
/// so that it can stop at a clean point and [`fourbar::log::Logger::finish`] writes a complete
/// file.
///
/// A second signal while the flag is already set ends the process at once (exit code 128 + the
/// signal: 130, 143), so a stuck shutdown can still be interrupted. Calling this again returns the same flag.
///
/// # Errors
/// [`LogError::Signal`] when a handler cannot be installed.
pub fn install_sigint_flag() -> Result<Arc<AtomicBool>, LogError> {
    fourbar::log::install_stop_flag(|flag| {
        for signal in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
            // Order matters: the conditional shutdown sees the flag as it was before this
            // signal, so only a second signal terminates.
            signal_hook::flag::register_conditional_shutdown(
                signal,
                128 + signal,
                Arc::clone(flag),
            )
            .and_then(|_| {
                let number = signal as usize;
                signal_hook::flag::register_usize(
                    signal,
                    Arc::clone(fourbar::error::cancel_signal()),
                    number,
                )
            })
            .and_then(|_| signal_hook::flag::register(signal, Arc::clone(flag)))
            .map_err(|e| LogError::Signal {
                message: e.to_string(),
            })?;
        }
        Ok(())
    })
}
