//! The MCAP reader on any bytes (seeded with the shipped records, both schemas, with and
//! without summary, and the MCAP conformance files): it reads or refuses, never panics,
//! never allocates beyond what the file holds (run with `-rss_limit_mb`).
#![no_main]

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let path = beco_fuzz::scratch(data, "mcap");
    if let Ok(record) = beco::flight::read_record(&path, &Default::default()) {
        beco_fuzz::check_record(&record);
    }
});
