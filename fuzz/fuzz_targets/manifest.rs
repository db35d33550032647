//! Batch manifests on any bytes: rows of paths and options, or a refusal naming the line.
#![no_main]

use beco::pipeline::batch::{read_manifest, RecordOptions};
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let path = beco_fuzz::scratch(data, "csv");
    if let Ok(rows) = read_manifest(&path, &RecordOptions::default()) {
        for (_, options) in rows {
            assert!(options.full_scale_g.is_none_or(|g| g.is_finite() && g > 0.0));
        }
    }
});
