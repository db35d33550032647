//! The spec loader on any text: it loads or refuses (naming a line), never panics; a
//! spec that loads and is small has free-free modes that solve or are refused.
#![no_main]

use beco::model::{LoadOptions, Model};
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    for allow_disconnected in [false, true] {
        let options = LoadOptions { allow_disconnected };
        if let Ok(model) = Model::from_spec_str(text, "fuzz.toml", options) {
            if model.len() <= 64 {
                if let Ok(modes) = beco::modal::solve(&model) {
                    assert!(modes.frequency_hz.iter().all(|f| f.is_finite()));
                }
            }
        }
    }
});
