//! The README names columns and topics as `beco::schema` makes them (the names the
//! program writes are checked against its files by the batch, deconvolve, replay and
//! qualify tests).

use beco::model::JointId;
use beco::schema::{self, ACCELERATION_SUFFIX, DERIVED, TRUTH};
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
    let rad_s2 = |name: &str| schema::column(name, ACCELERATION_SUFFIX);
    let theta43 = schema::joint_rotation(JointId::new(43));
    let target16 = schema::prefixed(schema::TARGET, &schema::joint_rotation(JointId::new(16)));
    let spectra =
        schema::SPECTRUM_PARTS.map(|part| rad_s2(&schema::spectrum(&format!("{theta43}_{part}"))));
    let flight = schema::spectrum("ranger_vi");
    for name in spectra.into_iter().chain([
        schema::FREQUENCY_COLUMN.to_string(),
        rad_s2(&schema::peak(&theta43)),
        rad_s2(&schema::peak(&schema::predicted(&theta43))),
        rad_s2(&schema::peak(&target16)),
        rad_s2(&schema::at_frequency(&schema::spectrum(&theta43), 5.0)),
        rad_s2(&flight),
        rad_s2(&schema::spectrum("FLIGHT")),
        rad_s2(&schema::prefixed(TRUTH, &schema::spectrum("FLIGHT"))),
        schema::joint_acceleration_column(JointId::new(16)),
        schema::torque_column(
            &schema::spring_torque([JointId::new(16), JointId::new(17)]),
            System::InchPound,
        ),
        schema::joint_acceleration_column(JointId::new(43)),
        schema::column(&predicted, ACCELERATION_SUFFIX),
        torque.clone(),
        schema::topic(DERIVED, &theta),
        schema::topic(DERIVED, &predicted),
        schema::topic(DERIVED, &torque),
        schema::topic(DERIVED, &std),
    ]) {
        assert!(
            readme.contains(&format!("`{name}`")),
            "the README does not state `{name}`"
        );
    }
}
