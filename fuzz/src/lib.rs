//! What the fuzz targets share: a per-process scratch file (the readers take paths), the
//! model the records are converted with, and the checks every successful read passes.

use beco::flight::{joint_accelerations, FlightRecord};
use beco::model::{LoadOptions, Model};
use std::path::PathBuf;
use std::sync::OnceLock;

/// A scratch file of this process with the extension `ext`, holding `data`.
pub fn scratch(data: &[u8], ext: &str) -> PathBuf {
    let dir = std::env::temp_dir().join("beco-fuzz");
    let _ = std::fs::create_dir_all(&dir);
    let path = dir.join(format!("input-{}.{ext}", std::process::id()));
    std::fs::write(&path, data).expect("the scratch file can be written");
    path
}

/// The shipped Ranger model (its spec text is compiled in, so a run needs no files).
pub fn ranger() -> &'static Model {
    static MODEL: OnceLock<Model> = OnceLock::new();
    MODEL.get_or_init(|| {
        Model::from_spec_str(
            include_str!("../../specs/ranger_final.toml"),
            "ranger_final.toml",
            LoadOptions::default(),
        )
        .expect("the shipped spec loads")
    })
}

/// What must hold of any record that reads: channels with as many times as values, and
/// a conversion that either refuses or gives finite angular accelerations.
pub fn check_record(record: &FlightRecord) {
    for channel in &record.channels {
        assert_eq!(channel.times_ns.len(), channel.values.len(), "{}", channel.name);
    }
    if let Ok(series) = joint_accelerations(record, ranger()) {
        for s in &series {
            assert!(
                s.accel_rad_s2.iter().all(|v| v.is_finite()),
                "a conversion that succeeds gives finite values"
            );
        }
    }
}
