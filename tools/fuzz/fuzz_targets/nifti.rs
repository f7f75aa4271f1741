#![no_main]
// rtvg::fuzzing::nifti: the bytes as one .nii file; errors are fine, panics,
// hangs and unbounded allocations are not.
libfuzzer_sys::fuzz_target!(|data: &[u8]| rtvg::fuzzing::nifti(data));
