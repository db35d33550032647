//! Component synthesis: components given in cantilever normal-mode coordinates (modal
//! survey data, engine models) put into a lumped model, either directly in modal
//! coordinates or as equivalent spring-mass branches (the memorandum's μ
//! renormalization, Sections II-A-3, II-B-2, III-B).

use faer::Mat;

/// A component in cantilever normal-mode coordinates, attached at one joint, in the
/// model's consistent mass units (lb·in·s² or kg·m²).
///
/// Its kinetic energy over (attachment rotation α, modal coordinates q) is
/// `½ [α̇ q̇] [[M_rr, M_re], [M_er, M_ee]] [α̇ q̇]ᵀ`, its strain energy
/// `½ Σ ω_r² M_ee,rr q_r²` (a measured `M_ee` may carry small off-diagonal terms).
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

/// A modal component attached to a joint of a model.
#[derive(Debug, Clone, PartialEq)]
pub struct AttachedComponent {
    pub name: String,
    /// Index of the attachment joint in the model.
    pub attach: usize,
    pub modal: ModalComponent,
}
