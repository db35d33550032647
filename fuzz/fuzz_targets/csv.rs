//! The CSV record reader on any bytes.
#![no_main]

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let path = beco_fuzz::scratch(data, "csv");
    if let Ok(record) = beco::flight::read_record(&path, &Default::default()) {
        beco_fuzz::check_record(&record);
    }
});
