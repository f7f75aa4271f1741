//! The tests that need no GPU in one binary: volume readers, hostile
//! input, the fuzz corpora, the curvature filters' closed forms.

mod common;

mod curvature;
mod fuzz_corpus;
mod hostile;
mod volume_io;
