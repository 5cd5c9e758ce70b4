//! SIGINT and SIGTERM as a request to stop at the next update (`ductbench train`, `reproduce`,
//! `verify`, `bless`): the learner writes a resume point there and the command exits with
//! 128 + the signal (130, 143). A second signal ends the process at once.
//!
//! The handlers come from signal-hook: the first signal stores its number in an atomic, a
//! second one ends the process with 128 + its number (signal-hook's conditional shutdown, armed
//! by the first). Nothing is installed unless [`install`] is called (the library's own users and
//! the tests keep the default behaviour).

use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::{Arc, OnceLock};

/// The signal that asked to stop (0: none), and whether one has arrived.
fn state() -> &'static (Arc<AtomicUsize>, Arc<AtomicBool>) {
    static S: OnceLock<(Arc<AtomicUsize>, Arc<AtomicBool>)> = OnceLock::new();
    S.get_or_init(|| {
        (
            Arc::new(AtomicUsize::new(0)),
            Arc::new(AtomicBool::new(false)),
        )
    })
}

/// The signal that asked to stop, if any.
pub fn requested() -> Option<i32> {
    match state().0.load(Ordering::SeqCst) {
        0 => None,
        s => Some(s as i32),
    }
}

/// Installs the handlers for SIGINT and SIGTERM (Unix; elsewhere the default stays).
pub fn install() {
    #[cfg(unix)]
    {
        use signal_hook::consts::{SIGINT, SIGTERM};
        use signal_hook::flag;
        let (sig, any) = state();
        for s in [SIGINT, SIGTERM] {
            // The shutdown first: it only fires once the flag below is set (the second signal).
            let ok = flag::register_conditional_shutdown(s, 128 + s, any.clone()).is_ok()
                && flag::register_usize(s, sig.clone(), s as usize).is_ok()
                && flag::register(s, any.clone()).is_ok();
            if !ok {
                eprintln!("warning: cannot install the handler of signal {s}");
            }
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
