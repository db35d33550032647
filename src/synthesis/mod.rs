//! Component synthesis: components given in cantilever normal-mode coordinates (modal
//! survey data, engine models) put into a lumped model, either directly in modal
//! coordinates or as equivalent spring-mass branches (the memorandum's μ
//! renormalization, Sections II-A-3, II-B-2, III-B).

use faer::Mat;

mod attach;
pub mod cms;
mod component;
pub mod derive;
pub mod tune;

use crate::model::ModalComponent;
pub use attach::attach;
pub use component::{Component, SurveyPoint};

/// Errors in component data.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SynthesisError {
    #[error("mismatched lengths: {0}")]
    Lengths(String),
    /// A change the model refused (see [`crate::Model::set_stiffness`]), its message.
    #[error("{0}")]
    Model(String),
    #[error("mode {mode} has generalized mass {value}; a generalized mass must be positive")]
    GeneralizedMass { mode: usize, value: f64 },
    #[error(
        "the elastic modes carry more rigid inertia than the component has: \
         Σ M_re²/M_ee = {carried:.6e} > M_rr = {m_rr:.6e} (the mass matrix is not positive definite)"
    )]
    Overfull { carried: f64, m_rr: f64 },
    #[error("{what} is {value}; it must be {requirement}")]
    Value {
        what: String,
        value: f64,
        requirement: &'static str,
    },
    #[error("the survey has no station at the attachment station {station}; the base rotation cannot be removed")]
    NoAttachmentStation { station: f64 },
    #[error(
        "stations at the attachment station {station} disagree on its rotation in mode {mode}"
    )]
    AttachmentRotation { station: f64, mode: usize },
    #[error("unknown inertia unit \"{0}\"")]
    Unit(String),
    #[error("no {what} in [{low}, {high}] gives {target_hz} Hz for mode {mode} (it gives {low_hz:.4} to {high_hz:.4} Hz there)")]
    NoSolution {
        what: String,
        mode: usize,
        target_hz: f64,
        low: f64,
        high: f64,
        low_hz: f64,
        high_hz: f64,
    },
    #[error("the eigen-solution failed: {0}")]
    Eigen(String),
    /// The model refused a component at its attachment.
    #[error(transparent)]
    Attach(#[from] crate::model::AttachError),
    /// A component's data, named.
    #[error("component `{component}`: {source}")]
    Component {
        component: String,
        #[source]
        source: Box<SynthesisError>,
    },
}

/// One equivalent spring-mass branch of a component mode (μ renormalization).
#[derive(Debug, Clone, PartialEq)]
pub struct Branch {
    /// 1-based mode of the (re-orthogonalized) component.
    pub mode: usize,
    /// Renormalization factor μ = M_re / M_ee.
    pub mu: f64,
    /// Branch inertia M_re² / M_ee (the component's units).
    pub inertia: f64,
    /// Cantilever ω² of the mode.
    pub omega2: f64,
    pub zeta: f64,
}

impl Branch {
    /// Branch spring `ω² · inertia`, given the inertia's conversion to mass units.
    pub fn stiffness(&self, mass_factor: f64) -> f64 {
        self.omega2 * self.inertia * mass_factor
    }
}

/// The component-synthesis side of [`ModalComponent`] (its data live in the model).
impl ModalComponent {
    /// Checks lengths, positive generalized masses and a positive-definite mass matrix.
    pub fn validate(&self) -> Result<(), SynthesisError> {
        let n = self.omega2.len();
        if self.m_re.len() != n
            || self.zeta.len() != n
            || self.m_ee.nrows() != n
            || self.m_ee.ncols() != n
        {
            return Err(SynthesisError::Lengths(format!(
                "{n} frequencies, {} M_re, {} damping ratios, M_ee {} × {}",
                self.m_re.len(),
                self.zeta.len(),
                self.m_ee.nrows(),
                self.m_ee.ncols()
            )));
        }
        positive("M_rr", self.m_rr)?;
        for r in 0..n {
            if !(self.m_ee[(r, r)].is_finite() && self.m_ee[(r, r)] > 0.0) {
                return Err(SynthesisError::GeneralizedMass {
                    mode: r + 1,
                    value: self.m_ee[(r, r)],
                });
            }
            positive(&format!("ω² of mode {}", r + 1), self.omega2[r])?;
            finite(&format!("M_re of mode {}", r + 1), self.m_re[r])?;
            if !(self.zeta[r].is_finite() && self.zeta[r] >= 0.0) {
                return Err(SynthesisError::Value {
                    what: format!("the damping ratio of mode {}", r + 1),
                    value: self.zeta[r],
                    requirement: "finite and not negative",
                });
            }
        }
        let orthogonal = self.orthogonalized()?;
        let carried: f64 = orthogonal
            .m_re
            .iter()
            .enumerate()
            .map(|(r, m)| m * m / orthogonal.m_ee[(r, r)])
            .sum();
        if carried >= self.m_rr {
            return Err(SynthesisError::Overfull {
                carried,
                m_rr: self.m_rr,
            });
        }
        Ok(())
    }

    /// The same component in orthogonal cantilever modes: a measured `M_ee` with
    /// off-diagonal terms is re-solved with `K_ee = diag(ω² M_ee,rr)`, and `M_re`
    /// transformed to the new modes (normalized to the old diagonal's scale).
    pub fn orthogonalized(&self) -> Result<ModalComponent, SynthesisError> {
        if self.is_diagonal() {
            return Ok(self.clone());
        }
        let n = self.len();
        let k = Mat::from_fn(n, n, |i, j| {
            if i == j {
                self.omega2[i] * self.m_ee[(i, i)]
            } else {
                0.0
            }
        });
        let assembly = crate::modal::Assembly {
            k,
            m: self.m_ee.clone(),
            rigid: Mat::zeros(n, 0),
            dof_names: (1..=n).map(|r| format!("mode {r}")).collect(),
            joint_count: n,
        };
        let eigen = crate::modal::solve_assembly(&assembly, "component")
            .map_err(|e| SynthesisError::Eigen(e.to_string()))?;
        let psi = &eigen.shapes;
        let m_re: Vec<f64> = (0..n)
            .map(|r| (0..n).map(|i| psi[(i, r)] * self.m_re[i]).sum())
            .collect();
        Ok(ModalComponent {
            m_rr: self.m_rr,
            m_re,
            m_ee: Mat::from_fn(n, n, |i, j| if i == j { 1.0 } else { 0.0 }),
            omega2: eigen.omega2,
            zeta: self.zeta.clone(),
        })
    }

    /// The equivalent branches (μ renormalization) and the residual inertia
    /// `ΔM = M_rr − Σ M_re²/M_ee` that stays at the attachment joint.
    pub fn branches(&self) -> Result<(Vec<Branch>, f64), SynthesisError> {
        let orthogonal = self.orthogonalized()?;
        let branches: Vec<Branch> = (0..orthogonal.len())
            .map(|r| {
                let m_ee = orthogonal.m_ee[(r, r)];
                let m_re = orthogonal.m_re[r];
                Branch {
                    mode: r + 1,
                    mu: m_re / m_ee,
                    inertia: m_re * m_re / m_ee,
                    omega2: orthogonal.omega2[r],
                    zeta: orthogonal.zeta[r],
                }
            })
            .collect();
        let residual = self.m_rr - branches.iter().map(|b| b.inertia).sum::<f64>();
        if residual <= 0.0 {
            return Err(SynthesisError::Overfull {
                carried: self.m_rr - residual,
                m_rr: self.m_rr,
            });
        }
        Ok((branches, residual))
    }
}

fn positive(what: &str, value: f64) -> Result<(), SynthesisError> {
    if value.is_finite() && value > 0.0 {
        Ok(())
    } else {
        Err(SynthesisError::Value {
            what: what.to_string(),
            value,
            requirement: "finite and positive",
        })
    }
}

fn finite(what: &str, value: f64) -> Result<(), SynthesisError> {
    if value.is_finite() {
        Ok(())
    } else {
        Err(SynthesisError::Value {
            what: what.to_string(),
            value,
            requirement: "finite",
        })
    }
}
