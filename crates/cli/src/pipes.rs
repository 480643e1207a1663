//! A closed pipe ends a command quietly: `tcod infer … | head` exits 0, as `cat` would, instead
//! of panicking with "failed printing to stdout: Broken pipe" (exit 101).
//!
//! Rust ignores SIGPIPE, so a write to a closed stdout or stderr fails with `EPIPE`, which
//! `println!` turns into a panic. The panic is the right way out (it unwinds, so every staged
//! output is removed on the way, leaving no half-written folder), only its message and exit
//! status are wrong: the hook recognises it and prints nothing, and [`run`] turns it into
//! exit 0. Any other panic is reported as before.

use std::panic::{self, AssertUnwindSafe};
use std::process::ExitCode;
use std::sync::atomic::{AtomicBool, Ordering};

/// Set once a write to a closed stdout or stderr panicked.
static PIPE_CLOSED: AtomicBool = AtomicBool::new(false);

/// Whether a panic's message is the standard library's for a write to a closed pipe.
fn is_closed_pipe(message: &str) -> bool {
    (message.contains("failed printing to stdout") || message.contains("failed printing to stderr"))
        && (message.contains("Broken pipe") || message.contains("os error 32"))
}

/// The text of a panic's payload, when it has one.
fn payload_text(payload: &(dyn std::any::Any + Send)) -> Option<&str> {
    payload
        .downcast_ref::<&str>()
        .copied()
        .or_else(|| payload.downcast_ref::<String>().map(String::as_str))
}

/// Runs `command`, ending with exit 0 and no message when a closed pipe stopped it.
pub fn run(command: impl FnOnce() -> ExitCode) -> ExitCode {
    let default_hook = panic::take_hook();
    panic::set_hook(Box::new(move |info| {
        if payload_text(info.payload()).is_some_and(is_closed_pipe) {
            PIPE_CLOSED.store(true, Ordering::SeqCst);
        }
        // Once the pipe is closed, panics that follow from it (a thread's join, a worker) are
        // part of the same quiet ending, and there is nowhere to print them anyway.
        if !PIPE_CLOSED.load(Ordering::SeqCst) {
            default_hook(info);
        }
    }));
    match panic::catch_unwind(AssertUnwindSafe(command)) {
        Ok(code) => code,
        Err(_) if PIPE_CLOSED.load(Ordering::SeqCst) => ExitCode::SUCCESS,
        Err(payload) => panic::resume_unwind(payload),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn only_the_standard_librarys_closed_pipe_messages_count() {
        assert!(is_closed_pipe(
            "failed printing to stdout: Broken pipe (os error 32)"
        ));
        assert!(is_closed_pipe(
            "failed printing to stderr: Broken pipe (os error 32)"
        ));
        assert!(!is_closed_pipe(
            "failed printing to stdout: No space left on device"
        ));
        assert!(!is_closed_pipe("index out of bounds"));
    }
}
