//! SIGINT, SIGTERM and SIGHUP: stop the run and leave no partial file. On the first
//! signal the pipeline is asked to stop (`io::request_stop`): the writers fail at their
//! next block and the run ends at its next stage, removes its temporary files, writes its
//! report ("interrupted") and exits with 128 + the signal's number. A stage that does not
//! end within `GRACE` (a long smoothing, a decode) and a second signal are not waited for:
//! the temporary files are removed here and the process exits with that code at once.
//! SIGKILL cannot be caught; its leftovers are named `.NAME.mcube-PID.part`
//! (docs/reliability.md says how to find and remove them).

use signal_hook::consts::{SIGHUP, SIGINT, SIGTERM};
use std::sync::atomic::{AtomicI32, Ordering};
use std::time::Duration;

/// How long the run may take to stop on its own after the first signal.
const GRACE: Duration = Duration::from_secs(3);

/// The signal received, 0 before any.
static RECEIVED: AtomicI32 = AtomicI32::new(0);

/// Starts the thread that waits for the signals. Without it (it could not be installed)
/// the signals keep their default action, which kills the process.
pub fn install() {
    let Ok(mut signals) = signal_hook::iterator::Signals::new([SIGINT, SIGTERM, SIGHUP]) else { return };
    let spawned = std::thread::Builder::new().name("signals".into()).spawn(move || {
        let Some(first) = signals.forever().next() else { return };
        RECEIVED.store(first, Ordering::SeqCst);
        mcube::io::request_stop();
        // The run stops by itself (and exits) if it can; past the grace, or on a second
        // signal, it is ended here.
        let step = Duration::from_millis(50);
        let mut waited = Duration::ZERO;
        while waited < GRACE && signals.pending().next().is_none() {
            std::thread::sleep(step);
            waited += step;
        }
        mcube::io::remove_temp_files();
        std::process::exit(i32::from(exit_status()));
    });
    drop(spawned);
}

/// 128 + the number of the signal received (130 for SIGINT, 143 for SIGTERM, 129 for
/// SIGHUP).
pub fn exit_status() -> u8 {
    let signal = RECEIVED.load(Ordering::SeqCst);
    u8::try_from(128 + signal.clamp(0, 127)).unwrap_or(255)
}

/// The signal's name, for the message.
pub fn name() -> &'static str {
    match RECEIVED.load(Ordering::SeqCst) {
        SIGINT => "SIGINT",
        SIGTERM => "SIGTERM",
        SIGHUP => "SIGHUP",
        _ => "a signal",
    }
}
