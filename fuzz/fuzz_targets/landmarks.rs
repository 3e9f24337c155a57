//! Fuzzes the landmark file reader (`facecorpus::io::landmarks`): no panic,
//! and an accepted file holds finite points only.
#![no_main]

use libfuzzer_sys::fuzz_target;
use std::path::Path;

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    let path = Path::new("/nonexistent-facecorpus-fuzz/scan.landmarks.json");
    if let Ok(f) = facecorpus::io::landmarks::parse(text, path) {
        for (name, p) in &f.landmarks.0 {
            assert!(p.iter().all(|c| c.is_finite()), "{name:?}: {p:?}");
        }
    }
});
