#![no_main]
// rtvg::fuzzing::scene: the bytes as one input file; errors are fine, panics,
// hangs and unbounded allocations are not.
libfuzzer_sys::fuzz_target!(|data: &[u8]| rtvg::fuzzing::scene(data));
