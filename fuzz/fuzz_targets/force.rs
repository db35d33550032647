//! Force files (`simulate --force FILE.csv`) on any text: a uniformly sampled history or
//! a refusal; a history that loads has finite samples at a positive step.
#![no_main]

use beco::response::TimeHistory;
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    if let Ok(history) = TimeHistory::from_csv_str(text, "fuzz.csv") {
        assert!(history.dt_s.is_finite() && history.dt_s > 0.0);
        assert!(history.start_s.is_finite());
    }
});
