//! Component files: cantilever modal data as matrices, raw modal-survey data, and the
//! physical data of the Atlas and Centaur engine models, each turned into a
//! [`ModalComponent`] with the steps of its derivation.

use super::derive::{self, Derivation};
use super::{ModalComponent, SynthesisError};
use crate::model::{line_column, problem_from_toml, JointId, ModelError, Problem};
use crate::units::InertiaUnit;
use faer::Mat;
use serde::Deserialize;
use std::collections::BTreeMap;
use std::f64::consts::PI;

/// A component read from a file, in the inertia unit it declares.
#[derive(Debug, Clone)]
pub struct Component {
    pub name: String,
    pub source: Option<String>,
    /// Unit of `modal.m_rr`, `m_re`, `m_ee` (weight units are divided by the model's g).
    pub unit: InertiaUnit,
    pub modal: ModalComponent,
    /// The steps from the file's data to `modal` and to branches, with the
    /// memorandum's values beside them where the file gives them.
    pub derivation: Derivation,
    /// Coefficients of the effective angle for plotting (φ_B, φ_C): the attachment's
    /// rotation plus Σ c_i (branch_i − attachment).
    pub plotting_coefficients: Option<Vec<f64>>,
    /// Surveyed stations and their shapes relative to the attachment (α = θ − θ_b),
    /// for drawing the component's participation in a vehicle mode.
    pub stations: Vec<SurveyPoint>,
    /// The file's text, so results can carry what produced them.
    pub text: String,
}

/// A surveyed station: its label, station, and rotation relative to the attachment in
/// each surveyed mode.
#[derive(Debug, Clone, PartialEq)]
pub struct SurveyPoint {
    pub label: String,
    pub station: f64,
    pub alpha: Vec<f64>,
}

#[derive(Debug, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
enum ComponentFile {
    Modal(ModalFile),
    Survey(SurveyFile),
    AtlasEngine(AtlasEngineFile),
    CentaurEngine(CentaurEngineFile),
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct ModalFile {
    name: String,
    #[serde(default)]
    source: Option<String>,
    #[serde(default)]
    description: Option<String>,
    #[serde(default = "default_unit")]
    inertia_unit: String,
    m_rr: f64,
    modes: Vec<ModalModeFile>,
    /// A measured, full generalized mass matrix (replaces the per-mode `m_ee`).
    #[serde(default)]
    m_ee_matrix: Option<Vec<Vec<f64>>>,
    #[serde(default)]
    reference: BTreeMap<String, f64>,
    /// Read by `notes_of` for every kind; declared so that the file may carry it.
    #[serde(default, rename = "notes")]
    _notes: BTreeMap<String, String>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct ModalModeFile {
    frequency_hz: f64,
    m_re: f64,
    #[serde(default)]
    m_ee: Option<f64>,
    #[serde(default)]
    zeta: f64,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct SurveyFile {
    pub name: String,
    #[serde(default)]
    pub source: Option<String>,
    #[serde(default)]
    pub description: Option<String>,
    #[serde(default = "default_unit")]
    pub inertia_unit: String,
    /// Station of the attachment (the separation plane): its measured rotation is the
    /// apparent base rotation removed from the shapes.
    pub attachment_station: f64,
    pub frequencies_hz: Vec<f64>,
    #[serde(default)]
    pub zeta: Vec<f64>,
    pub stations: Vec<SurveyStation>,
    /// The adapter extraction of Section II-A-3, where the survey was made on an adapter.
    #[serde(default)]
    pub adapter: Option<AdapterFile>,
    #[serde(default)]
    pub reference: BTreeMap<String, f64>,
    /// Read by `notes_of` for every kind; declared so that the file may carry it.
    #[serde(default, rename = "notes")]
    pub _notes: BTreeMap<String, String>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct SurveyStation {
    pub label: String,
    pub station: f64,
    #[serde(default)]
    pub weight: Option<f64>,
    pub izz: f64,
    /// Measured rotation in each surveyed mode, rad.
    pub shapes: Vec<f64>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct AdapterFile {
    /// Measured first torsion frequency of spacecraft on adapter, Hz.
    pub measured_frequency_hz: f64,
    /// Ratio of the base rotation to the accelerometer station's rotation in that mode.
    pub accelerometer_ratio: f64,
    /// Gravitational acceleration, in/s² (Eq. 2).
    #[serde(default = "default_g")]
    pub g: f64,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct AtlasEngineFile {
    pub name: String,
    #[serde(default)]
    pub source: Option<String>,
    #[serde(default)]
    pub description: Option<String>,
    /// Engine mass, slug.
    pub mass_slug: f64,
    /// CG offset below the gimbal axis, ft.
    pub cg_offset_ft: f64,
    /// Gimbal radius from the roll axis, ft.
    pub gimbal_radius_ft: f64,
    /// Pitching inertia about the gimbal, I_y = m r² + I_oy, slug·ft².
    pub pitch_inertia_slug_ft2: f64,
    /// Centroidal rolling inertia I_oz, slug·ft².
    pub roll_inertia_slug_ft2: f64,
    /// Tangential spring rate of the gimbal block, lb/ft.
    pub k_delta_lb_ft: f64,
    /// Gimbal rotational spring, lb·ft/rad.
    pub k_beta_lb_ft_rad: f64,
    /// Weight-unit lb·in² per slug·ft² (144 × 32.2, as the memorandum converts).
    /// Identical engines at the attachment, for the branch steps of the derivation
    /// (the memorandum prints them for both engines); the component is one engine.
    #[serde(default = "one")]
    pub engines: usize,
    #[serde(default = "default_weight_factor")]
    pub weight_factor: f64,
    #[serde(default)]
    pub zeta: Vec<f64>,
    #[serde(default)]
    pub reference: BTreeMap<String, f64>,
    /// Read by `notes_of` for every kind; declared so that the file may carry it.
    #[serde(default, rename = "notes")]
    pub _notes: BTreeMap<String, String>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct CentaurEngineFile {
    pub name: String,
    #[serde(default)]
    pub source: Option<String>,
    #[serde(default)]
    pub description: Option<String>,
    /// M_rr = m b² + I_oz, slug·ft².
    pub m_rr_slug_ft2: f64,
    /// M_re = −m b r, slug·ft².
    pub m_re_slug_ft2: f64,
    /// M_ee = I_Y = m r² + I_oY, slug·ft².
    pub m_ee_slug_ft2: f64,
    /// Rocking-mode frequency that sets K_ββ = ω² I_Y, Hz.
    pub rocking_frequency_hz: f64,
    /// CG offset over gimbal radius, r/b, for the plotting angle φ_C.
    #[serde(default)]
    pub r_over_b: Option<f64>,
    /// Identical engines at the attachment, for the branch steps of the derivation
    /// (the memorandum prints them for both engines); the component is one engine.
    #[serde(default = "one")]
    pub engines: usize,
    #[serde(default = "default_weight_factor")]
    pub weight_factor: f64,
    #[serde(default)]
    pub zeta: Option<f64>,
    #[serde(default)]
    pub reference: BTreeMap<String, f64>,
    /// Read by `notes_of` for every kind; declared so that the file may carry it.
    #[serde(default, rename = "notes")]
    pub _notes: BTreeMap<String, String>,
}

/// The file's `[notes]` (why a step differs from the memorandum), whatever its kind.
fn notes_of(text: &str) -> BTreeMap<String, String> {
    toml::from_str::<toml::Table>(text)
        .ok()
        .and_then(|table| table.get("notes").cloned())
        .and_then(|notes| notes.try_into().ok())
        .unwrap_or_default()
}

fn one() -> usize {
    1
}

fn default_unit() -> String {
    "lb*in^2".to_string()
}

fn default_g() -> f64 {
    crate::units::G_IN_S2
}

/// 1 slug·ft² in weight-unit lb·in²: 144 in²/ft² × 32.2 ft/s² (the memorandum's 4,637).
fn default_weight_factor() -> f64 {
    144.0 * 32.2
}

impl Component {
    /// Parses and derives component text; `origin` names it in errors.
    pub fn from_str(text: &str, origin: &str) -> Result<Component, ModelError> {
        let invalid = |offset: usize, problem: Problem| {
            let (line, column) = line_column(text, offset);
            ModelError::Invalid {
                path: origin.to_string(),
                line,
                column,
                problem,
            }
        };
        let file: ComponentFile = toml::from_str(text).map_err(|e| {
            invalid(
                e.span().map_or(0, |s| s.start),
                problem_from_toml(e.message()),
            )
        })?;
        let mut component = match file {
            ComponentFile::Modal(f) => from_modal(f),
            ComponentFile::Survey(f) => derive::survey(f),
            ComponentFile::AtlasEngine(f) => derive::atlas_engine(f),
            ComponentFile::CentaurEngine(f) => derive::centaur_engine(f),
        }
        .map_err(|e| invalid(0, Problem::BadComponent(e.to_string())))?;
        component
            .modal
            .validate()
            .map_err(|e| invalid(0, Problem::BadComponent(e.to_string())))?;
        component.derivation = component.derivation.with_notes(&notes_of(text));
        component.text = text.to_string();
        Ok(component)
    }
}

fn from_modal(f: ModalFile) -> Result<Component, SynthesisError> {
    let unit = parse_unit(&f.inertia_unit)?;
    let n = f.modes.len();
    let m_ee = match &f.m_ee_matrix {
        Some(rows) => {
            if rows.len() != n || rows.iter().any(|r| r.len() != n) {
                return Err(SynthesisError::Lengths(format!(
                    "m_ee_matrix must be {n} × {n}, one row and column per mode"
                )));
            }
            Mat::from_fn(n, n, |i, j| rows[i][j])
        }
        None => {
            let diagonal: Result<Vec<f64>, _> = f
                .modes
                .iter()
                .enumerate()
                .map(|(i, m)| {
                    m.m_ee.ok_or_else(|| {
                        SynthesisError::Lengths(format!(
                            "mode {} has no m_ee (give it, or m_ee_matrix)",
                            i + 1
                        ))
                    })
                })
                .collect();
            let diagonal = diagonal?;
            Mat::from_fn(n, n, |i, j| if i == j { diagonal[i] } else { 0.0 })
        }
    };
    let modal = ModalComponent {
        m_rr: f.m_rr,
        m_re: f.modes.iter().map(|m| m.m_re).collect(),
        m_ee,
        omega2: f
            .modes
            .iter()
            .map(|m| (2.0 * PI * m.frequency_hz).powi(2))
            .collect(),
        zeta: f.modes.iter().map(|m| m.zeta).collect(),
    };
    let derivation = derive::branches_derivation(&modal, unit, &f.reference, f.description);
    Ok(Component {
        name: f.name,
        source: f.source,
        unit,
        modal,
        derivation,
        plotting_coefficients: None,
        stations: Vec::new(),
        text: String::new(),
    })
}

pub(super) fn parse_unit(text: &str) -> Result<InertiaUnit, SynthesisError> {
    InertiaUnit::parse(text).ok_or_else(|| SynthesisError::Unit(text.to_string()))
}

impl Component {
    /// The effective angle of an engine for plotting (φ_B of II-B, φ_C of III-B): the
    /// attachment's rotation plus Σ c_i (branch_i − attachment).
    pub fn effective_angle(&self, attachment: f64, branches: &[f64]) -> Option<f64> {
        let c = self.plotting_coefficients.as_ref()?;
        (c.len() == branches.len()).then(|| {
            attachment
                + c.iter()
                    .zip(branches)
                    .map(|(c, b)| c * (b - attachment))
                    .sum::<f64>()
        })
    }

    /// The rotation of each surveyed station in a vehicle mode (Section II-A-3):
    /// `φ_k = φ_att + Σ_r μ_r (φ_branch,r − φ_att) α_k,r`, from the mode's rotations at
    /// the attachment and at the component's branch joints.
    pub fn participation(&self, attachment: f64, branches: &[f64]) -> Option<Vec<(f64, f64)>> {
        let (equivalent, _) = self.modal.branches().ok()?;
        if equivalent.len() != branches.len() || !self.modal.is_diagonal() {
            return None;
        }
        Some(
            self.stations
                .iter()
                .map(|s| {
                    let elastic: f64 = equivalent
                        .iter()
                        .zip(branches)
                        .zip(&s.alpha)
                        .map(|((b, phi), alpha)| b.mu * (phi - attachment) * alpha)
                        .sum();
                    (s.station, attachment + elastic)
                })
                .collect(),
        )
    }

    /// The equivalent branches of `count` identical components at joint `attach`, as a
    /// spec fragment: one joint and one spring per branch, and the residual inertia
    /// to add to the attachment joint (weight units are written as such).
    pub fn branch_fragment(
        &self,
        attach: JointId,
        branch_ids: &[JointId],
        count: usize,
    ) -> Result<String, SynthesisError> {
        let modal = self.modal.scaled(count as f64);
        let (branches, residual) = modal.branches()?;
        if branch_ids.len() != branches.len() {
            return Err(SynthesisError::Lengths(format!(
                "{} branch ids for {} branches",
                branch_ids.len(),
                branches.len()
            )));
        }
        let unit = super::derive::unit_label(self.unit);
        let (stiffness_note, mass_factor) = if self.unit.is_weight() {
            (
                "k = omega^2 W / g with g = 386 in/s^2",
                1.0 / crate::units::G_IN_S2,
            )
        } else {
            ("k = omega^2 J", 1.0)
        };
        let mut out = format!(
            "# Equivalent branches of {count} x {} attached at joint {attach} ({}).\n\
             # Inertias in {unit}; {stiffness_note}.\n\
             # Add {residual:.6e} {unit} (Delta M) to the inertia of joint {attach}.\n\
             joints = [\n",
            self.name,
            self.source.as_deref().unwrap_or("beco derive"),
        );
        for (b, id) in branches.iter().zip(branch_ids) {
            out += &format!(
                "  {{ id = {id}, station = 0.0, inertia = {:.6e}, label = \"{} mode {} branch, mu = {:.5}\" }},\n",
                b.inertia, self.name, b.mode, b.mu
            );
        }
        out += "]\nsprings = [\n";
        for (b, id) in branches.iter().zip(branch_ids) {
            out += &format!(
                "  {{ between = [{attach}, {id}], k = {:.6e} }},\n",
                b.stiffness(mass_factor)
            );
        }
        out += "]\n";
        Ok(out)
    }
}
