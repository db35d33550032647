//! Components in a model: attached directly in modal coordinates, or converted to
//! equivalent spring-mass branches (Section II-A-3 and II-B-2 of the memorandum).

use super::{Joint, JointId, Model, Spring};
use crate::synthesis::{AttachedComponent, Component, SynthesisError};

/// How a component enters a model.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Form {
    /// In its cantilever modal coordinates, with the rigid–elastic mass coupling (as
    /// the JPL Modal Combination Program did). Several identical components stay
    /// separate, so their anti-phase ("symmetric") modes appear.
    Modal,
    /// As equivalent spring-mass branches (μ renormalization), one joint and spring per
    /// mode, the residual inertia added at the attachment. Identical components are
    /// combined into one set of branches.
    Branches,
}

/// What went wrong attaching a component.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum AttachError {
    #[error("component `{component}`: the model has no joint {id} to attach it to")]
    UnknownJoint { component: String, id: JointId },
    #[error("component `{component}`: branch joint id {id} is already a joint of the model")]
    TakenId { component: String, id: JointId },
    #[error("component `{component}`: {source}")]
    Data {
        component: String,
        #[source]
        source: SynthesisError,
    },
}

impl Model {
    /// Attaches `count` identical copies of `component` at joint `attach` in `form`;
    /// branch joints take the ids `branch_ids` (one per mode).
    pub fn attach(
        &mut self,
        component: &Component,
        attach: JointId,
        form: Form,
        count: usize,
        branch_ids: &[JointId],
    ) -> Result<(), AttachError> {
        let mass_factor = component
            .unit
            .to_mass_inertia(self.units.system, self.g_in_s2());
        let spec_factor = self
            .units
            .inertia
            .to_mass_inertia(self.units.system, self.g_in_s2());
        let data = |source| AttachError::Data {
            component: component.name.clone(),
            source,
        };
        let at = self
            .joint_index(attach)
            .ok_or_else(|| AttachError::UnknownJoint {
                component: component.name.clone(),
                id: attach,
            })?;
        match form {
            Form::Modal => {
                let modal = component.modal.scaled(mass_factor);
                for copy in 1..=count {
                    let name = if count > 1 {
                        format!("{} #{copy}", component.name)
                    } else {
                        component.name.clone()
                    };
                    self.components.push(AttachedComponent {
                        name,
                        attach: at,
                        modal: modal.clone(),
                    });
                }
                Ok(())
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
                let station = self.joints[at].station;
                self.joints[at].mass_inertia += residual;
                self.joints[at].inertia += residual / spec_factor;
                for (branch, &id) in branches.iter().zip(branch_ids) {
                    if self.joint_index(id).is_some() {
                        return Err(AttachError::TakenId {
                            component: component.name.clone(),
                            id,
                        });
                    }
                    let joint = Joint {
                        id,
                        station,
                        inertia: branch.inertia / spec_factor,
                        mass_inertia: branch.inertia,
                        label: Some(format!(
                            "{} mode {} branch (μ = {:.5})",
                            component.name, branch.mode, branch.mu
                        )),
                    };
                    let index = self.insert_joint(joint);
                    let at = self.joint_index(attach).unwrap_or(index);
                    self.springs.push(Spring {
                        a: at,
                        b: index,
                        k: branch.stiffness(1.0),
                        label: Some(format!(
                            "{} mode {} branch spring",
                            component.name, branch.mode
                        )),
                    });
                }
                Ok(())
            }
        }
    }

    /// Inserts a joint keeping the joints sorted by id; returns its index and shifts
    /// the indices held by springs and components.
    fn insert_joint(&mut self, joint: Joint) -> usize {
        let index = self.joints.partition_point(|j| j.id < joint.id);
        self.joints.insert(index, joint);
        let shift = |i: &mut usize| {
            if *i >= index {
                *i += 1;
            }
        };
        for s in &mut self.springs {
            shift(&mut s.a);
            shift(&mut s.b);
        }
        for c in &mut self.components {
            shift(&mut c.attach);
        }
        index
    }
}
