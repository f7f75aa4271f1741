#![no_main]
// rtvg::fuzzing::dicom: the bytes as one .dcm file; errors are fine, panics,
// hangs and unbounded allocations are not.
libfuzzer_sys::fuzz_target!(|data: &[u8]| rtvg::fuzzing::dicom(data));
