//! Components in a model, as data: a component's cantilever modal data, a component
//! attached in modal coordinates, and the equivalent spring-mass branches added as
//! joints and springs (Section II-A-3 and II-B-2 of the memorandum). What turns a
//! component file into these (the μ renormalization, a re-orthogonalization that needs
//! an eigen-solve) is component synthesis, `crate::synthesis`, above the model; spec
//! parsing asks its caller to attach each `[[components]]` entry ([`Attacher`]).

use super::{Joint, JointId, Model, Spring};
use faer::Mat;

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

/// A `[[components]]` entry of a spec: a component file attached at a joint.
#[derive(Debug, Clone, PartialEq, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ComponentEntry {
    /// Path of the component file, as the spec writes it (relative to the spec).
    pub file: String,
    pub attach: JointId,
    /// Identical copies (at least 1).
    #[serde(default = "one_count")]
    pub count: usize,
    pub form: Form,
    /// The ids of the branch joints, one per mode (`form = "branches"`).
    #[serde(default)]
    pub branch_ids: Vec<JointId>,
}

fn one_count() -> usize {
    1
}

/// What attaches a `[[components]]` entry to the model being built (the loading layer
/// reads the entry's file, component synthesis puts it in: `Model::from_spec_str`), or
/// says why it cannot.
pub type Attacher<'a> = dyn Fn(&mut Model, &ComponentEntry) -> Result<(), String> + 'a;

/// A component in cantilever normal-mode coordinates, attached at one joint, in the
/// model's consistent mass units (lb·in·s² or kg·m²).
///
/// Its kinetic energy over (attachment rotation α, modal coordinates q) is
/// `½ [α̇ q̇] [[M_rr, M_re], [M_er, M_ee]] [α̇ q̇]ᵀ`, its strain energy
/// `½ Σ ω_r² M_ee,rr q_r²` (a measured `M_ee` may carry small off-diagonal terms).
/// Checking it and its branches are component synthesis (`crate::synthesis`).
#[derive(Debug, Clone, PartialEq)]
pub struct ModalComponent {
    /// Rigid-body inertia about the roll axis at the attachment.
    pub m_rr: f64,
    /// Rigid–elastic coupling per mode.
    pub m_re: Vec<f64>,
    /// Generalized mass matrix of the elastic modes.
    pub m_ee: Mat<f64>,
    /// Cantilever ω² per mode, rad²/s².
    pub omega2: Vec<f64>,
    /// Modal damping ratio per mode.
    pub zeta: Vec<f64>,
}

impl ModalComponent {
    /// Number of elastic modes.
    pub fn len(&self) -> usize {
        self.omega2.len()
    }

    /// Whether the component has no elastic modes.
    pub fn is_empty(&self) -> bool {
        self.omega2.is_empty()
    }

    /// Whether the generalized mass matrix is diagonal.
    pub fn is_diagonal(&self) -> bool {
        let n = self.len();
        (0..n).all(|i| (0..n).all(|j| i == j || self.m_ee[(i, j)] == 0.0))
    }

    /// The component with every inertia multiplied by `factor` (unit conversion, or
    /// several identical units moving together).
    pub fn scaled(&self, factor: f64) -> ModalComponent {
        ModalComponent {
            m_rr: self.m_rr * factor,
            m_re: self.m_re.iter().map(|m| m * factor).collect(),
            m_ee: Mat::from_fn(self.len(), self.len(), |i, j| self.m_ee[(i, j)] * factor),
            omega2: self.omega2.clone(),
            zeta: self.zeta.clone(),
        }
    }
}

/// A modal component attached to a joint of a model.
#[derive(Debug, Clone, PartialEq)]
pub struct AttachedComponent {
    pub name: String,
    /// Index of the attachment joint in the model.
    pub attach: usize,
    pub modal: ModalComponent,
}

/// One equivalent spring-mass branch to add: a joint at the attachment's station, and
/// its spring to the attachment.
#[derive(Debug, Clone, PartialEq)]
pub struct BranchJoint {
    pub id: JointId,
    /// Mass moment of inertia in the consistent system.
    pub mass_inertia: f64,
    /// Stiffness of the spring to the attachment, in the consistent system.
    pub k: f64,
    pub joint_label: String,
    pub spring_label: String,
}

/// What went wrong attaching a component.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum AttachError {
    #[error("component `{component}`: the model has no joint {id} to attach it to")]
    UnknownJoint { component: String, id: JointId },
    #[error("component `{component}`: branch joint id {id} is already a joint of the model")]
    TakenId { component: String, id: JointId },
    #[error("component `{component}`: {what} is {value}; it must be {requirement}")]
    BadValue {
        component: String,
        what: String,
        value: f64,
        requirement: &'static str,
    },
}

impl Model {
    /// Attaches `count` copies of the modal component `modal` (in the consistent
    /// system) named `component` at joint `attach`; several copies are numbered.
    pub fn attach_modal(
        &mut self,
        component: &str,
        attach: JointId,
        modal: &ModalComponent,
        count: usize,
    ) -> Result<(), AttachError> {
        let at = self.attachment(component, attach)?;
        for copy in 1..=count {
            let name = if count > 1 {
                format!("{component} #{copy}")
            } else {
                component.to_string()
            };
            self.components.push(AttachedComponent {
                name,
                attach: at,
                modal: modal.clone(),
            });
        }
        Ok(())
    }

    /// Adds `residual` (a mass moment of inertia) to joint `attach` and the branches
    /// as new joints, each with its spring to `attach`; the component is named
    /// `component` in errors. Refused, the model unchanged, if `attach` is not a joint
    /// or a branch id is taken.
    pub fn attach_branches(
        &mut self,
        component: &str,
        attach: JointId,
        residual: f64,
        branches: &[BranchJoint],
    ) -> Result<(), AttachError> {
        let at = self.attachment(component, attach)?;
        let bad = |what: String, value: f64, requirement| AttachError::BadValue {
            component: component.to_string(),
            what,
            value,
            requirement,
        };
        if !(residual.is_finite() && residual >= 0.0) {
            return Err(bad(
                "the residual inertia".into(),
                residual,
                "finite and not negative",
            ));
        }
        for (n, branch) in branches.iter().enumerate() {
            let what = |name: &str| format!("the {name} of branch joint {}", branch.id);
            if !(branch.mass_inertia.is_finite() && branch.mass_inertia >= 0.0) {
                let value = branch.mass_inertia;
                return Err(bad(what("inertia"), value, "finite and not negative"));
            }
            if !(branch.k.is_finite() && branch.k > 0.0) {
                return Err(bad(what("stiffness"), branch.k, "finite and positive"));
            }
            let repeated = branches[..n].iter().any(|b| b.id == branch.id);
            if repeated || self.joint_index(branch.id).is_some() {
                return Err(AttachError::TakenId {
                    component: component.to_string(),
                    id: branch.id,
                });
            }
        }
        let factor = self.inertia_factor();
        let station = self.joints[at].station;
        self.joints[at].mass_inertia += residual;
        self.joints[at].inertia += residual / factor;
        for branch in branches {
            let joint = Joint {
                id: branch.id,
                station,
                inertia: branch.mass_inertia / factor,
                mass_inertia: branch.mass_inertia,
                label: Some(branch.joint_label.clone()),
            };
            let index = self.insert_joint(joint);
            let at = self.joint_index(attach).unwrap_or(index);
            self.springs.push(Spring {
                a: at,
                b: index,
                k: branch.k,
                label: Some(branch.spring_label.clone()),
            });
        }
        Ok(())
    }

    fn attachment(&self, component: &str, attach: JointId) -> Result<usize, AttachError> {
        self.joint_index(attach)
            .ok_or_else(|| AttachError::UnknownJoint {
                component: component.to_string(),
                id: attach,
            })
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
