//! SIGINT and SIGTERM as a request to stop at the next update (`ductbench train`, `reproduce`,
//! `verify`, `bless`): the learner writes a resume point there and the command exits with
//! 128 + the signal (130, 143). A second signal ends the process at once.
//!
//! The handler only stores the signal in an atomic (or calls `_exit` for the second one): both
//! are async-signal-safe. Nothing is installed unless [`install`] is called (the library's own
//! users and the tests keep the default behaviour).

use std::sync::atomic::{AtomicI32, Ordering};

static SIGNAL: AtomicI32 = AtomicI32::new(0);

/// The signal that asked to stop, if any.
pub fn requested() -> Option<i32> {
    match SIGNAL.load(Ordering::SeqCst) {
        0 => None,
        s => Some(s),
    }
}

/// Installs the handlers for SIGINT and SIGTERM (Linux; elsewhere the default stays).
pub fn install() {
    #[cfg(target_os = "linux")]
    {
        extern "C" fn on_signal(sig: libc::c_int) {
            if SIGNAL.swap(sig, Ordering::SeqCst) != 0 {
                // SAFETY: `_exit` is async-signal-safe.
                unsafe { libc::_exit(128 + sig) };
            }
        }
        let handler = on_signal as extern "C" fn(libc::c_int) as libc::sighandler_t;
        // SAFETY: installing a handler that only touches an atomic or calls `_exit`.
        unsafe {
            libc::signal(libc::SIGINT, handler);
            libc::signal(libc::SIGTERM, handler);
        }
    }
}

/// The error a learner returns when it stopped on a signal at `at` (an update or a timestep),
/// with how to continue.
pub fn stopped(
    signal: i32,
    what: &str,
    at: u64,
    dir: &std::path::Path,
) -> crate::base::error::Error {
    crate::base::error::Error::Stopped {
        signal,
        message: format!(
            "stopped by signal {signal} after {what} {at}; its state is saved in {}: run the \
             same command with --resume (reproduce: run it again) to continue with the same \
             bytes",
            dir.display()
        ),
    }
}
