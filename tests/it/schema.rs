//! The README names columns and topics as `beco::schema` makes them (the names the
//! program writes are checked against its files by the batch, deconvolve, replay and
//! qualify tests).

use beco::model::JointId;
use beco::schema::{self, ACCELERATION_SUFFIX, DERIVED};
use beco::units::System;
use std::path::Path;

#[test]
fn the_readme_names_columns_and_topics_as_the_schema_makes_them() {
    let readme =
        std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("README.md")).unwrap();
    let theta = schema::joint_acceleration(JointId::new(43));
    let predicted = schema::predicted(&theta);
    let torque = schema::torque_column(&schema::joint_torque(JointId::new(41)), System::InchPound);
    let std = schema::torque_column(
        &format!("{}_std", schema::joint_torque(JointId::new(41))),
        System::InchPound,
    );
    for name in [
        schema::joint_acceleration_column(JointId::new(43)),
        schema::column(&predicted, ACCELERATION_SUFFIX),
        torque.clone(),
        schema::topic(DERIVED, &theta),
        schema::topic(DERIVED, &predicted),
        schema::topic(DERIVED, &torque),
        schema::topic(DERIVED, &std),
    ] {
        assert!(
            readme.contains(&format!("`{name}`")),
            "the README does not state `{name}`"
        );
    }
}
