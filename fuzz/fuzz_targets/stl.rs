//! Fuzzes the STL reader (ASCII and binary) (`facecorpus::io`) on whole files.
#![no_main]

use facecorpus::io::Format;
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    facecorpus_fuzz::check_mesh(data, "scan.stl", Format::Stl);
});
