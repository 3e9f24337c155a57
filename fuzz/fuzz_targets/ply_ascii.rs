//! Fuzzes the PLY reader on whole files (seeds: ASCII PLY; `ply_binary`
//! fuzzes binary bodies).
#![no_main]

use facecorpus::io::Format;
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    facecorpus_fuzz::check_mesh(data, "scan.ply", Format::Ply);
});
