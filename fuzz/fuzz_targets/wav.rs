//! The WAV reader on any bytes, with two channel names and a full scale.
#![no_main]

use beco::flight::ReadOptions;
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let path = beco_fuzz::scratch(data, "wav");
    let options = ReadOptions {
        channel_names: vec!["ch12".into(), "ch11".into()],
        full_scale_g: Some(0.25),
        start_time_ns: 0,
        ..ReadOptions::default()
    };
    if let Ok(record) = beco::flight::read_record(&path, &options) {
        beco_fuzz::check_record(&record);
    }
});
