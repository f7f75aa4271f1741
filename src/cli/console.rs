//! Where the command line's messages go: the process's stdout and stderr,
//! or, for a run in process (`run_captured`, the tests' entry point),
//! buffers the caller reads. Every message of `src/cli/` goes through
//! `outln!`/`out!` (results: tables, reports, "wrote FILE") and `errln!`
//! (notes, progress, the validation summary). A progress bar keeps the
//! console it was made on, so its lines from worker threads land in the
//! same place.

use std::fmt;
use std::sync::{Arc, Mutex};

#[derive(Default)]
struct Buffers {
    out: Mutex<String>,
    err: Mutex<String>,
}

thread_local! {
    static SINK: std::cell::RefCell<Option<Arc<Buffers>>> = const { std::cell::RefCell::new(None) };
}

/// The console of the calling thread: the process's own streams, or the
/// buffers of the `run_captured` it is inside.
#[derive(Clone, Default)]
pub struct Console(Option<Arc<Buffers>>);

/// `s` safe for a terminal: control characters other than newline and tab
/// (ESC, BEL, carriage return: what file contents quoted in an error could
/// carry) written as escapes (`\u{1b}`), so a file cannot drive the
/// user's terminal.
pub fn printable(s: &str) -> std::borrow::Cow<'_, str> {
    let bad = |c: char| c.is_control() && c != '\n' && c != '\t';
    if !s.chars().any(bad) {
        return std::borrow::Cow::Borrowed(s);
    }
    std::borrow::Cow::Owned(
        s.chars()
            .map(|c| {
                if bad(c) {
                    c.escape_default().collect()
                } else {
                    c.to_string()
                }
            })
            .collect(),
    )
}

impl Console {
    pub fn current() -> Console {
        Console(SINK.with(|s| s.borrow().clone()))
    }

    /// Writes to stdout (or its buffer), control characters escaped.
    pub fn out(&self, args: fmt::Arguments) {
        let text = args.to_string();
        let args = printable(&text);
        match &self.0 {
            Some(b) => {
                use fmt::Write;
                let _ = b
                    .out
                    .lock()
                    .unwrap_or_else(|e| e.into_inner())
                    .write_str(&args);
            }
            // print! (not a raw handle): a test harness's capture sees it.
            None => {
                use std::io::Write;
                print!("{args}");
                let _ = std::io::stdout().flush();
            }
        }
    }

    /// Writes to stderr (or its buffer), control characters escaped.
    pub fn err(&self, args: fmt::Arguments) {
        let text = args.to_string();
        let args = printable(&text);
        match &self.0 {
            Some(b) => {
                use fmt::Write;
                let _ = b
                    .err
                    .lock()
                    .unwrap_or_else(|e| e.into_inner())
                    .write_str(&args);
            }
            None => eprint!("{args}"),
        }
    }
}

/// `print!` for the command line's results.
macro_rules! out {
    ($($t:tt)*) => {
        $crate::cli::console::Console::current().out(format_args!($($t)*))
    };
}

/// `println!` for the command line's results.
macro_rules! outln {
    () => {
        $crate::cli::console::Console::current().out(format_args!("\n"))
    };
    ($($t:tt)*) => {
        $crate::cli::console::Console::current().out(format_args!("{}\n", format_args!($($t)*)))
    };
}

/// `eprintln!` for the command line's notes and progress.
macro_rules! errln {
    ($($t:tt)*) => {
        $crate::cli::console::Console::current().err(format_args!("{}\n", format_args!($($t)*)))
    };
}

/// What a command line run in process did: the binary's exit status
/// (`success`: 0, else 1 after printing `rtvg: error: ...`), its stdout
/// and its stderr.
pub struct Captured {
    pub result: anyhow::Result<()>,
    pub stdout: String,
    pub stderr: String,
}

impl Captured {
    pub fn success(&self) -> bool {
        self.result.is_ok()
    }
}

/// Restores the thread's previous console, also when the command panics.
struct Restore(Option<Arc<Buffers>>);

impl Drop for Restore {
    fn drop(&mut self) {
        let prev = self.0.take();
        SINK.with(|s| *s.borrow_mut() = prev);
    }
}

/// Runs `f` with this thread's console writing into buffers; an error
/// is printed to the stderr buffer as the binary prints it.
pub fn capture(f: impl FnOnce() -> anyhow::Result<()>) -> Captured {
    let bufs = Arc::new(Buffers::default());
    let prev = SINK.with(|s| s.borrow_mut().replace(bufs.clone()));
    let restore = Restore(prev);
    let result = f();
    if let Err(e) = &result {
        Console::current().err(format_args!("rtvg: error: {e:#}\n"));
    }
    drop(restore);
    let take =
        |m: &Mutex<String>| std::mem::take(&mut *m.lock().unwrap_or_else(|e| e.into_inner()));
    Captured {
        result,
        stdout: take(&bufs.out),
        stderr: take(&bufs.err),
    }
}
