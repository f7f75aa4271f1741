//! The process-level operating-system calls rtvg makes, kept with the rest
//! of its `unsafe` code (all of it lives under `src/gpu/`; a test checks).

/// Output piped into `head` and closed: end quietly like other Unix tools
/// (the default SIGPIPE action), not with a panic from a failed write.
pub fn default_sigpipe() {
    #[cfg(unix)]
    // SAFETY: setting a signal's disposition to the default action has no
    // memory effects; it runs before any thread is spawned.
    unsafe {
        libc::signal(libc::SIGPIPE, libc::SIG_DFL);
    }
}
