//! The memorandum's derivations, step by step: modal-survey data to a spacecraft branch
//! (Section II-A-3), the Atlas booster engine (II-B) and the Centaur engine (III-B).
//! Each step keeps its value beside the memorandum's where the component file gives it.

use super::component::{parse_unit, AtlasEngineFile, CentaurEngineFile, SurveyFile};
use super::tune::{self, Parameter};
use super::{Component, ModalComponent, SurveyPoint, SynthesisError};
use crate::units::InertiaUnit;
use faer::Mat;
use std::collections::BTreeMap;
use std::f64::consts::PI;

/// The steps of a derivation.
#[derive(Debug, Clone, Default, serde::Serialize)]
pub struct Derivation {
    pub description: Option<String>,
    pub steps: Vec<Step>,
}

/// One derived number.
#[derive(Debug, Clone, serde::Serialize)]
pub struct Step {
    /// Short name, also the key of the memorandum's value in the file's `[reference]`.
    pub key: String,
    pub description: String,
    pub value: f64,
    pub unit: String,
    /// The memorandum's printed value, where the file gives it.
    pub memorandum: Option<f64>,
    /// Why the computed value and the memorandum's differ, where the file says.
    pub note: Option<String>,
}

impl Derivation {
    /// Attaches the file's `[notes]` to the steps they name.
    pub(super) fn with_notes(mut self, notes: &BTreeMap<String, String>) -> Self {
        for step in &mut self.steps {
            step.note = notes.get(&step.key).cloned();
        }
        self
    }
}

impl Step {
    /// Deviation from the memorandum's value, per cent.
    pub fn deviation_pct(&self) -> Option<f64> {
        self.memorandum
            .filter(|m| *m != 0.0)
            .map(|m| 100.0 * (self.value - m) / m.abs())
    }
}

struct Steps<'a> {
    reference: &'a BTreeMap<String, f64>,
    steps: Vec<Step>,
}

impl<'a> Steps<'a> {
    fn new(reference: &'a BTreeMap<String, f64>) -> Self {
        Steps {
            reference,
            steps: Vec::new(),
        }
    }

    fn add(&mut self, key: &str, description: &str, value: f64, unit: &str) -> f64 {
        self.steps.push(Step {
            key: key.to_string(),
            description: description.to_string(),
            value,
            unit: unit.to_string(),
            memorandum: self.reference.get(key).copied(),
            note: None,
        });
        value
    }

    fn finish(self, description: Option<String>) -> Derivation {
        Derivation {
            description,
            steps: self.steps,
        }
    }
}

fn omega2_of(frequency_hz: f64) -> f64 {
    (2.0 * PI * frequency_hz).powi(2)
}

fn frequency_of(omega2: f64) -> f64 {
    omega2.max(0.0).sqrt() / (2.0 * PI)
}

/// Branch steps common to every component: μ, branch inertia and spring, residual.
fn branch_steps(steps: &mut Steps<'_>, modal: &ModalComponent, unit: InertiaUnit) {
    let label = unit_label(unit);
    let Ok((branches, residual)) = modal.branches() else {
        return;
    };
    for b in &branches {
        let i = b.mode;
        steps.add(
            &format!("mu_{i}"),
            &format!("renormalization μ = M_re/M_ee, mode {i}"),
            b.mu,
            "",
        );
        steps.add(
            &format!("branch_inertia_{i}"),
            &format!("branch inertia M_re²/M_ee, mode {i}"),
            b.inertia,
            label,
        );
        if unit.is_weight() {
            steps.add(
                &format!("branch_k_{i}"),
                &format!("branch spring ω² W / g, mode {i} (g = 386 in/s²)"),
                b.omega2 * b.inertia / crate::units::G_IN_S2,
                "in*lb/rad",
            );
        }
    }
    steps.add(
        "delta_m",
        "residual at the attachment ΔM = M_rr − Σ branch inertias",
        residual,
        label,
    );
}

pub(super) fn unit_label(unit: InertiaUnit) -> &'static str {
    match unit {
        InertiaUnit::LbIn2Weight => "lb*in^2",
        InertiaUnit::LbInS2 => "lb*in*s^2",
        InertiaUnit::SlugFt2 => "slug*ft^2",
        InertiaUnit::KgM2 => "kg*m^2",
    }
}

/// The derivation of a component given directly as modal matrices.
pub(super) fn branches_derivation(
    modal: &ModalComponent,
    unit: InertiaUnit,
    reference: &BTreeMap<String, f64>,
    description: Option<String>,
) -> Derivation {
    let mut steps = Steps::new(reference);
    steps.add(
        "M_rr",
        "rigid-body inertia about the roll axis",
        modal.m_rr,
        unit_label(unit),
    );
    branch_steps(&mut steps, modal, unit);
    steps.finish(description)
}

/// Section II-A-2/3: survey data to a cantilever modal component with the apparent base
/// rotation removed; with `[adapter]`, the adapter stiffness (Eq. 3), the inverse
/// solution for K_s and the K1/K2 split at the accelerometer station.
pub(super) fn survey(f: SurveyFile) -> Result<Component, SynthesisError> {
    let unit = parse_unit(&f.inertia_unit)?;
    let label = unit_label(unit);
    let modes = f.frequencies_hz.len();
    if modes == 0 {
        return Err(SynthesisError::Lengths(
            "the survey gives no frequencies".into(),
        ));
    }
    for s in &f.stations {
        if s.shapes.len() != modes {
            return Err(SynthesisError::Lengths(format!(
                "station {} has {} shape values for {modes} frequencies",
                s.label,
                s.shapes.len()
            )));
        }
        if !(s.izz.is_finite() && s.izz >= 0.0) {
            return Err(SynthesisError::Value {
                what: format!("I_zz of station {}", s.label),
                value: s.izz,
                requirement: "finite and not negative",
            });
        }
    }
    let zeta = if f.zeta.is_empty() {
        vec![0.0; modes]
    } else {
        f.zeta.clone()
    };
    if zeta.len() != modes {
        return Err(SynthesisError::Lengths(format!(
            "{} damping ratios for {modes} modes",
            zeta.len()
        )));
    }
    let base = base_rotation(&f, modes)?;
    let stations: Vec<SurveyPoint> = f
        .stations
        .iter()
        .map(|s| SurveyPoint {
            label: s.label.clone(),
            station: s.station,
            alpha: s.shapes.iter().zip(&base).map(|(t, b)| t - b).collect(),
        })
        .collect();

    let mut steps = Steps::new(&f.reference);
    if let Some(total) = f.stations.iter().map(|s| s.weight).sum::<Option<f64>>() {
        steps.add("W", "ΣW: weight of the surveyed structure", total, "lb");
    }
    let m_rr = steps.add(
        "M_rr",
        "ΣI_zz: rigid-body inertia about the roll axis",
        f.stations.iter().map(|s| s.izz).sum(),
        label,
    );
    let mut m_re_total = vec![0.0; modes];
    let mut m_re = vec![0.0; modes];
    let mut m_ee = Mat::<f64>::zeros(modes, modes);
    for (r, m_re_r) in m_re_total.iter_mut().enumerate() {
        *m_re_r = f.stations.iter().map(|s| s.izz * s.shapes[r]).sum();
    }
    for r in 0..modes {
        let suffix = if modes > 1 {
            format!("_{}", r + 1)
        } else {
            String::new()
        };
        steps.add(
            &format!("M_re{suffix}"),
            "ΣI_zz θ: rigid–elastic coupling as surveyed",
            m_re_total[r],
            label,
        );
        let measured_m_ee: f64 = f.stations.iter().map(|s| s.izz * s.shapes[r].powi(2)).sum();
        steps.add(
            &format!("M_ee{suffix}"),
            "ΣI_zz θ²: generalized mass as surveyed",
            measured_m_ee,
            label,
        );
        steps.add(
            &format!("theta_base{suffix}"),
            "apparent rotation at the attachment",
            base[r],
            "rad",
        );
        m_re[r] = steps.add(
            &format!("m_re{suffix}"),
            "M_re − θ_b M_rr: coupling with the base rotation removed",
            m_re_total[r] - base[r] * m_rr,
            label,
        );
    }
    for r in 0..modes {
        for s in 0..modes {
            m_ee[(r, s)] = f
                .stations
                .iter()
                .map(|st| st.izz * (st.shapes[r] - base[r]) * (st.shapes[s] - base[s]))
                .sum();
        }
        let suffix = if modes > 1 {
            format!("_{}", r + 1)
        } else {
            String::new()
        };
        steps.add(
            &format!("m_ee{suffix}"),
            "Σ I_zz (θ − θ_b)²: generalized mass with the base removed",
            m_ee[(r, r)],
            label,
        );
    }
    let modal = ModalComponent {
        m_rr,
        m_re,
        m_ee,
        omega2: f.frequencies_hz.iter().map(|&hz| omega2_of(hz)).collect(),
        zeta,
    };
    if modes > 1 {
        let (off_diagonal, i, j) = survey_quality(&modal.m_ee);
        steps.add("largest_off_diagonal", &format!("largest off-diagonal of the unit-normalized generalized mass (modes {i}, {j}), Eq. (1)"), off_diagonal, "");
    }
    branch_steps(&mut steps, &modal, unit);
    if let Some(adapter) = &f.adapter {
        adapter_steps(&mut steps, &modal, adapter, m_re_total[0], base[0])?;
    }
    Ok(Component {
        name: f.name,
        source: f.source,
        unit,
        modal,
        derivation: steps.finish(f.description),
        plotting_coefficients: None,
        stations,
        text: String::new(),
    })
}

/// The measured rotation at the attachment station in each mode.
fn base_rotation(f: &SurveyFile, modes: usize) -> Result<Vec<f64>, SynthesisError> {
    let at: Vec<_> = f
        .stations
        .iter()
        .filter(|s| {
            (s.station - f.attachment_station).abs() <= 1e-9 * f.attachment_station.abs().max(1.0)
        })
        .collect();
    if at.is_empty() {
        return Err(SynthesisError::NoAttachmentStation {
            station: f.attachment_station,
        });
    }
    (0..modes)
        .map(|r| {
            let first = at[0].shapes[r];
            if at.iter().any(|s| (s.shapes[r] - first).abs() > 1e-12) {
                Err(SynthesisError::AttachmentRotation {
                    station: f.attachment_station,
                    mode: r + 1,
                })
            } else {
                Ok(first)
            }
        })
        .collect()
}

/// Eq. (1): the generalized mass matrix renormalized to unit diagonal; its largest
/// off-diagonal term (and where) measures the quality of a modal survey.
pub fn survey_quality(m_ee: &Mat<f64>) -> (f64, usize, usize) {
    let n = m_ee.nrows();
    let mut worst = (0.0f64, 1, 1);
    for i in 0..n {
        for j in (i + 1)..n {
            let value = m_ee[(i, j)] / (m_ee[(i, i)] * m_ee[(j, j)]).sqrt();
            if value.abs() > worst.0.abs() {
                worst = (value, i + 1, j + 1);
            }
        }
    }
    worst
}

/// Section II-A-3 beyond the branch: the adapter spring K (Eq. 3), the inverse solution
/// for K_s at the measured frequency, the spacecraft's cantilever frequency and the
/// split of K into K1 and K2 at the accelerometer station.
fn adapter_steps(
    steps: &mut Steps<'_>,
    modal: &ModalComponent,
    adapter: &super::component::AdapterFile,
    m_re_surveyed: f64,
    base: f64,
) -> Result<(), SynthesisError> {
    let g = adapter.g;
    let omega2 = omega2_of(adapter.measured_frequency_hz);
    let k = steps.add(
        "K",
        "adapter stiffness ω² M_re / (g θ_b), Eqs. (2)-(3)",
        omega2 * m_re_surveyed / (g * base),
        "in*lb/rad",
    );
    let (branches, residual) = modal.branches()?;
    let spacecraft = branches[0].inertia / g;
    let separation = residual / g;
    // Two joints: separation plane (on the adapter spring K to ground) and spacecraft.
    let build = |k_s: f64| {
        let stiffness = Mat::from_fn(2, 2, |i, j| match (i, j) {
            (0, 0) => k_s,
            (1, 1) => k_s + k,
            _ => -k_s,
        });
        let mass = Mat::from_fn(2, 2, |i, j| match (i, j) {
            (0, 0) => spacecraft,
            (1, 1) => separation,
            _ => 0.0,
        });
        let d_k = Mat::from_fn(2, 2, |i, j| if i == j { 1.0 } else { -1.0 });
        (stiffness, mass, d_k)
    };
    let initial = omega2 * spacecraft;
    let solved = tune::solve(&Parameter {
        what: "K_s".into(),
        build: &build,
        mode: 0,
        target_hz: adapter.measured_frequency_hz,
        initial,
        bounds: (initial * 1e-3, initial * 1e3),
    })?;
    let k_s = steps.add(
        "K_s",
        "spacecraft spring from the inverse solution at the measured frequency",
        solved.value,
        "in*lb/rad",
    );
    steps.add(
        "cantilever_hz",
        "spacecraft cantilever frequency √(K_s/M45)/2π",
        frequency_of(k_s / spacecraft),
        "Hz",
    );
    let k1 = steps.add(
        "K1",
        "adapter spring below the accelerometer station, ratio × K",
        adapter.accelerometer_ratio * k,
        "in*lb/rad",
    );
    steps.add(
        "K2",
        "adapter spring above it, K1 K / (K1 − K)",
        k1 * k / (k1 - k),
        "in*lb/rad",
    );
    Ok(())
}

/// Section II-B: the Atlas booster engine, 2-DOF (δ, β) on the gimbal block, to a
/// cantilever modal component of two modes normalized to β = 1 (slug·ft², then
/// weight-unit lb·in² by the file's factor).
pub(super) fn atlas_engine(f: AtlasEngineFile) -> Result<Component, SynthesisError> {
    let mut steps = Steps::new(&f.reference);
    let (m, r, a) = (f.mass_slug, f.cg_offset_ft, f.gimbal_radius_ft);
    let i_y = f.pitch_inertia_slug_ft2;
    for (what, value) in [
        ("mass_slug", m),
        ("gimbal_radius_ft", a),
        ("pitch_inertia_slug_ft2", i_y),
        ("k_delta_lb_ft", f.k_delta_lb_ft),
        ("k_beta_lb_ft_rad", f.k_beta_lb_ft_rad),
        ("weight_factor", f.weight_factor),
    ] {
        if !(value.is_finite() && value > 0.0) {
            return Err(SynthesisError::Value {
                what: what.into(),
                value,
                requirement: "finite and positive",
            });
        }
    }
    let (modes, omega2) = atlas_engine_modes(m, r, i_y, f.k_delta_lb_ft, f.k_beta_lb_ft_rad)?;
    let mut m_re = Vec::new();
    let mut m_ee = Vec::new();
    let mut e = Vec::new();
    for i in 0..2 {
        let n = i + 1;
        steps.add(
            &format!("f{n}"),
            &format!("engine mode {n} on a fixed gimbal block"),
            frequency_of(omega2[i]),
            "Hz",
        );
        steps.add(
            &format!("omega2_{n}"),
            &format!("ω² of mode {n}"),
            omega2[i],
            "rad^2/s^2",
        );
        let (delta, beta) = modes[i];
        e.push(steps.add(
            &format!("e{n}"),
            &format!("e = δ/β of mode {n} (modal matrix, β = 1)"),
            delta / beta,
            "ft",
        ));
        let generalized = m * delta * delta + 2.0 * m * r * delta * beta + i_y * beta * beta;
        m_ee.push(steps.add(
            &format!("M_ee_{n}"),
            &format!("generalized mass of mode {n}"),
            generalized,
            "slug*ft^2",
        ));
        steps.add(
            &format!("K_ee_{n}"),
            &format!("generalized stiffness ω² M_ee of mode {n}"),
            omega2[i] * generalized,
            "lb*ft",
        );
    }
    let m_rr = steps.add(
        "M_rr",
        "m a² + I_oz: rigid rotation of the engine about the roll axis",
        m * a * a + f.roll_inertia_slug_ft2,
        "slug*ft^2",
    );
    for (i, e_i) in e.iter().enumerate() {
        m_re.push(steps.add(
            &format!("M_re_{}", i + 1),
            "−m a (r + e): coupling with the gimbal-block rotation",
            -m * a * (r + e_i),
            "slug*ft^2",
        ));
    }
    let zeta = if f.zeta.is_empty() {
        vec![0.0; 2]
    } else {
        f.zeta.clone()
    };
    let slug_modal = ModalComponent {
        m_rr,
        m_re,
        m_ee: Mat::from_fn(2, 2, |i, j| if i == j { m_ee[i] } else { 0.0 }),
        omega2: omega2.to_vec(),
        zeta,
    };
    slug_modal.validate()?;
    let (branches, _) = slug_modal.branches()?;
    let coefficients: Vec<f64> = branches
        .iter()
        .zip(&e)
        .map(|(b, e)| -(e + r) * b.mu / a)
        .collect();
    for (i, c) in coefficients.iter().enumerate() {
        steps.add(
            &format!("phi_B_{}", i + 1),
            &format!("plotting coefficient of branch {} in φ_B", i + 1),
            *c,
            "",
        );
    }
    let identity = (f.name, f.source, f.description);
    let modal = slug_modal.scaled(f.weight_factor);
    Ok(engine_component(
        steps,
        modal,
        f.engines,
        identity,
        Some(coefficients),
    ))
}

/// An engine component in weight-unit lb·in² (`modal`, one engine), with the branch
/// steps for `engines` identical engines at one attachment, as the memorandum prints them.
fn engine_component(
    mut steps: Steps<'_>,
    modal: ModalComponent,
    engines: usize,
    (name, source, description): (String, Option<String>, Option<String>),
    plotting_coefficients: Option<Vec<f64>>,
) -> Component {
    let all = modal.scaled(engines as f64);
    steps.add(
        "W_rr",
        &format!("rigid inertia of {engines} engine(s) in weight units"),
        all.m_rr,
        "lb*in^2",
    );
    branch_steps(&mut steps, &all, InertiaUnit::LbIn2Weight);
    Component {
        name,
        source,
        unit: InertiaUnit::LbIn2Weight,
        modal,
        derivation: steps.finish(description),
        plotting_coefficients,
        stations: Vec::new(),
        text: String::new(),
    }
}

/// Mode shapes (δ, β) with β = 1, and ω², of the two engine modes.
type EngineModes = ([(f64, f64); 2], [f64; 2]);

/// Frequencies and mode shapes (δ, β with β = 1) of the engine on a fixed gimbal block:
/// `[[m, m r], [m r, I_y]] q̈ + diag(K_δδ, K_ββ) q = 0`.
pub(super) fn atlas_engine_modes(
    m: f64,
    r: f64,
    i_y: f64,
    k_delta: f64,
    k_beta: f64,
) -> Result<EngineModes, SynthesisError> {
    let mass = Mat::from_fn(2, 2, |i, j| match (i, j) {
        (0, 0) => m,
        (1, 1) => i_y,
        _ => m * r,
    });
    let stiffness = Mat::from_fn(2, 2, |i, j| match (i, j) {
        (0, 0) => k_delta,
        (1, 1) => k_beta,
        _ => 0.0,
    });
    let eigen = tune::eigen(&stiffness, &mass)?;
    let shape = |c: usize| (eigen.shapes[(0, c)] / eigen.shapes[(1, c)], 1.0);
    Ok(([shape(0), shape(1)], [eigen.omega2[0], eigen.omega2[1]]))
}

/// Section III-B: the Centaur engine, one rocking mode β about the gimbal, with K_ββ set
/// by the rocking frequency; μ = M_re/M_ee (the text's "M_re/M_rr" is a misprint).
pub(super) fn centaur_engine(f: CentaurEngineFile) -> Result<Component, SynthesisError> {
    let mut steps = Steps::new(&f.reference);
    let omega = 2.0 * PI * f.rocking_frequency_hz;
    steps.add("omega_beta", "rocking-mode ω = 2π f", omega, "rad/s");
    steps.add(
        "K_beta",
        "gimbal spring K_ββ = ω² I_Y",
        omega * omega * f.m_ee_slug_ft2,
        "ft*lb/rad",
    );
    let slug_modal = ModalComponent {
        m_rr: f.m_rr_slug_ft2,
        m_re: vec![f.m_re_slug_ft2],
        m_ee: Mat::from_fn(1, 1, |_, _| f.m_ee_slug_ft2),
        omega2: vec![omega * omega],
        zeta: vec![f.zeta.unwrap_or(0.0)],
    };
    slug_modal.validate()?;
    let (branches, _) = slug_modal.branches()?;
    let mu = steps.add("mu", "μ = M_re / M_ee", branches[0].mu, "");
    steps.add(
        "M_re_star",
        "M*_re = μ M_re = M*_ee (per engine)",
        mu * f.m_re_slug_ft2,
        "slug*ft^2",
    );
    let coefficients = f.r_over_b.map(|ratio| vec![-ratio * mu]);
    if let Some(c) = &coefficients {
        steps.add(
            "phi_C",
            "plotting coefficient of the branch in φ_C = −μ r/b",
            c[0],
            "",
        );
    }
    let identity = (f.name, f.source, f.description);
    let modal = slug_modal.scaled(f.weight_factor);
    Ok(engine_component(
        steps,
        modal,
        f.engines,
        identity,
        coefficients,
    ))
}
