//! Helpers every benchmark binary shares: reading `--key value` and
//! `--set key=value` arguments,
//! the median of repeated timings, and the process's memory figures. Each bench includes this module with
//! `mod common;` (Cargo does not take `benches/common/` for a bench of its
//! own).

#![allow(dead_code)]

/// The value after `key` in `args` (`--faces 10` gives `Some("10")`), or
/// `None` when `key` is absent or last.
pub fn arg(args: &[String], key: &str) -> Option<String> {
    args.iter()
        .position(|a| a == key)
        .and_then(|i| args.get(i + 1))
        .cloned()
}

/// Every `--set key=value` of `args`, in order, the value read as a TOML
/// value (`0.3`, `true`, `"text"`, `[1, 2]`). Panics with the argument
/// when one is not `key=value` or its value is not TOML.
pub fn sets(args: &[String]) -> Vec<(String, toml::Value)> {
    args.iter()
        .enumerate()
        .filter(|(_, a)| *a == "--set")
        .map(|(i, _)| {
            let kv = args.get(i + 1).map_or("", String::as_str);
            let (k, v) = kv
                .split_once('=')
                .unwrap_or_else(|| panic!("--set takes key=value, got `{kv}`"));
            let value = toml::from_str::<toml::Table>(&format!("x = {v}"))
                .unwrap_or_else(|e| panic!("--set {kv}: the value is not TOML ({e})"))["x"]
                .clone();
            (k.to_string(), value)
        })
        .collect()
}

/// A `/proc/self/status` figure (`VmRSS:`, `VmHWM:`, ...) in MiB; NaN
/// where there is none (not Linux).
pub fn status_mib(key: &str) -> f64 {
    std::fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|s| {
            s.lines().find(|l| l.starts_with(key)).and_then(|l| {
                l.split_whitespace()
                    .nth(1)
                    .and_then(|k| k.parse::<f64>().ok())
            })
        })
        .map_or(f64::NAN, |kb| kb / 1024.0)
}

/// The median of repeated timings: the upper middle element for an even
/// count (the benches print it as the run's time). NaN for none.
pub fn median(mut v: Vec<f64>) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    facecorpus::stats::upper_median(&mut v)
}
