//! The integration tests, one binary (as ripgrep lays them out): one module per area,
//! shared helpers in [`common`]. Run one area with `cargo test --release --test it batch::`.

mod common;

mod batch;
mod chain_properties;
mod cli_spec;
mod cli_synthesis;
mod deconvolve;
mod deconvolve_cli;
mod figures;
mod flight_records;
mod foxglove_layout;
mod hostile;
mod identify;
mod identify_records;
mod layering;
mod mcap_fixtures;
mod model_check_chain;
mod model_updating;
mod modes_large;
mod modes_memorandum;
mod modes_oracles;
mod monte_carlo;
mod qualify;
mod readme_examples;
mod recover_bounds;
mod replay_cli;
mod report_html;
mod response_cli;
mod schema;
mod sensors;
mod shock;
mod shock_cli;
mod shock_spec;
mod si_chain;
mod stages;
mod strain;
mod synth;
mod synthesis;
mod transcription;
mod uff;
mod update_records;
