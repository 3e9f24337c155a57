//! Fuzzes the trained landmark model reader
//! (`facecorpus::landmarks::trained::TrainedModel::from_bytes`): no panic,
//! and an accepted model passes its own checks and writes back to bytes
//! that read as the same model.
#![no_main]

use facecorpus::landmarks::trained::TrainedModel;
use libfuzzer_sys::fuzz_target;
use std::path::Path;

fuzz_target!(|data: &[u8]| {
    let path = Path::new("/nonexistent-facecorpus-fuzz/landmark-model.json");
    if let Ok(m) = TrainedModel::from_bytes(data, path) {
        m.validate().expect("an accepted model is valid");
        let bytes = m.to_bytes().expect("an accepted model writes");
        let again = TrainedModel::from_bytes(&bytes, path).expect("a written model reads");
        assert_eq!(again.to_bytes().unwrap(), bytes, "written twice differently");
    }
});
