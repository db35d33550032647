//! A component put into a model: in modal coordinates, or as its equivalent
//! spring-mass branches (μ renormalization), in the model's units.

use super::{Component, SynthesisError};
use crate::model::{BranchJoint, Form, JointId, Model};

/// Attaches `count` identical copies of `component` at joint `attach` in `form`;
/// branch joints take the ids `branch_ids` (one per mode). On an error the model may
/// be left part-changed (spec parsing drops it).
pub fn attach(
    model: &mut Model,
    component: &Component,
    attach: JointId,
    form: Form,
    count: usize,
    branch_ids: &[JointId],
) -> Result<(), SynthesisError> {
    let units = model.units();
    let mass_factor = component
        .unit
        .to_mass_inertia(units.system, model.g_in_s2());
    let data = |source| SynthesisError::Component {
        component: component.name.clone(),
        source: Box::new(source),
    };
    match form {
        Form::Modal => {
            let modal = component.modal.scaled(mass_factor);
            model.attach_modal(&component.name, attach, &modal, count)?;
        }
        Form::Branches => {
            let modal = component.modal.scaled(mass_factor * count as f64);
            let (branches, residual) = modal.branches().map_err(data)?;
            if branch_ids.len() != branches.len() {
                return Err(data(SynthesisError::Lengths(format!(
                    "{} branch ids for {} branches",
                    branch_ids.len(),
                    branches.len()
                ))));
            }
            let joints: Vec<BranchJoint> = branches
                .iter()
                .zip(branch_ids)
                .map(|(branch, &id)| BranchJoint {
                    id,
                    mass_inertia: branch.inertia,
                    k: branch.stiffness(1.0),
                    joint_label: format!(
                        "{} mode {} branch (μ = {:.5})",
                        component.name, branch.mode, branch.mu
                    ),
                    spring_label: format!("{} mode {} branch spring", component.name, branch.mode),
                })
                .collect();
            model.attach_branches(&component.name, attach, residual, &joints)?;
        }
    }
    Ok(())
}
