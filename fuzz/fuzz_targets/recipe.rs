//! Fuzzes the recipe reader (`facecorpus::recipe::Plan::from_bytes`, what
//! `Plan::load` does after reading the file): TOML parsing, key checks and
//! resolution never panic.
#![no_main]

use facecorpus::recipe::Plan;
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    // The recipe's folder must exist (paths resolve against it); nothing is
    // read or written there.
    let path = std::env::temp_dir().join("facecorpus-fuzz-recipe.toml");
    let _ = Plan::from_bytes(data, &path);
});
