//! `[update]`: what `beco update` wrote into a spec it updated: where it came from
//! (spec, records with their SHA-256, date, beco version) and the posterior of the
//! updated parameters about the values the spec now holds — a 1σ (log-normal, percent)
//! per parameter and their correlation. A Monte Carlo on an updated spec samples this
//! posterior rather than the `[uncertainty]` prior it started from.

use super::{spec, DampingScope, Located, Model, Parameter, Problem};
use std::ops::Range;

/// A record an update used, with the SHA-256 of its bytes.
#[derive(Debug, Clone, PartialEq, Eq, serde::Serialize)]
pub struct RecordHash {
    pub path: String,
    pub sha256: String,
}

/// One updated parameter of a spec.
#[derive(Debug, Clone, PartialEq)]
pub struct PosteriorParameter {
    pub parameter: Parameter,
    /// The value before the update and now, in the spec's unit.
    pub before: f64,
    pub after: f64,
    pub prior_sigma_pct: f64,
    /// Posterior 1σ of `ln(value / after)`, percent.
    pub sigma_pct: f64,
    /// Whether the data narrowed it (as the update judged).
    pub seen: Option<bool>,
}

/// The `[update]` table, validated.
#[derive(Debug, Clone, PartialEq)]
pub struct Posterior {
    pub by: Option<String>,
    pub date: Option<String>,
    pub from_spec: Option<String>,
    pub from_spec_sha256: Option<String>,
    pub records: Vec<RecordHash>,
    /// How damping was updated: `uniform`, `per-mode` or `none`.
    pub damping: Option<String>,
    pub chi2_before: Option<f64>,
    pub chi2_after: Option<f64>,
    pub data_count: Option<usize>,
    pub variance_scale: Option<f64>,
    pub parameters: Vec<PosteriorParameter>,
    /// Posterior correlation, one row per parameter.
    pub correlation: Vec<Vec<f64>>,
}

impl Posterior {
    /// The posterior covariance of `ln(value / after)`.
    pub fn covariance(&self) -> Vec<Vec<f64>> {
        let sigma: Vec<f64> = self
            .parameters
            .iter()
            .map(|p| p.sigma_pct / 100.0)
            .collect();
        self.correlation
            .iter()
            .enumerate()
            .map(|(i, row)| {
                row.iter()
                    .enumerate()
                    .map(|(j, c)| c * sigma[i] * sigma[j])
                    .collect()
            })
            .collect()
    }
}

/// Values are written with ten significant digits; a spec value that differs from the
/// `after` of its parameter by more than this was edited after the update.
const SAME_VALUE: f64 = 1e-8;

pub(super) fn build(raw: &spec::UpdateSpec, model: &Model) -> Result<Posterior, Located> {
    let bad = |span: Range<usize>, message: String| (span, Problem::BadUpdate(message));
    let mut parameters: Vec<PosteriorParameter> = Vec::with_capacity(raw.parameters.len());
    for entry in &raw.parameters {
        let p = entry.get_ref();
        let parameter = which(p, model).map_err(|m| bad(entry.span(), m))?;
        if parameters.iter().any(|q| q.parameter == parameter) {
            return Err(bad(
                entry.span(),
                format!("{} is listed twice", parameter.name(model)),
            ));
        }
        let sigma_pct = *p.sigma_pct.get_ref();
        if !(sigma_pct.is_finite() && sigma_pct > 0.0) {
            return Err(bad(
                p.sigma_pct.span(),
                format!("sigma_pct {sigma_pct}: it must be finite and positive"),
            ));
        }
        let after = *p.after.get_ref();
        let now = parameter.value(model);
        let same = (after - now).abs() <= SAME_VALUE * now.abs().max(f64::MIN_POSITIVE);
        if !same {
            return Err(bad(
                p.after.span(),
                format!(
                    "{} was updated to {after:e} but the spec holds {now:e}: the posterior no longer describes the model (restore the value, or remove [update])",
                    parameter.name(model)
                ),
            ));
        }
        parameters.push(PosteriorParameter {
            parameter,
            before: p.before,
            after,
            prior_sigma_pct: p.prior_sigma_pct,
            sigma_pct,
            seen: p.seen,
        });
    }
    let n = parameters.len();
    let correlation = match &raw.correlation {
        None => (0..n)
            .map(|i| (0..n).map(|j| f64::from(u8::from(i == j))).collect())
            .collect(),
        Some(c) => {
            let rows = c.get_ref();
            let square = rows.len() == n && rows.iter().all(|r| r.len() == n);
            let valid = square
                && (0..n).all(|i| {
                    (rows[i][i] - 1.0).abs() <= 1e-9
                        && (0..n).all(|j| {
                            rows[i][j].is_finite()
                                && rows[i][j].abs() <= 1.0 + 1e-9
                                && (rows[i][j] - rows[j][i]).abs() <= 1e-9
                        })
                });
            if !valid {
                return Err(bad(
                    c.span(),
                    format!(
                        "correlation must be a symmetric {n}×{n} matrix with a unit diagonal and entries in [-1, 1]"
                    ),
                ));
            }
            rows.clone()
        }
    };
    Ok(Posterior {
        by: raw.by.clone(),
        date: raw.date.clone(),
        from_spec: raw.from_spec.clone(),
        from_spec_sha256: raw.from_spec_sha256.clone(),
        records: raw
            .records
            .iter()
            .map(|r| RecordHash {
                path: r.path.clone(),
                sha256: r.sha256.clone(),
            })
            .collect(),
        damping: raw.damping.clone(),
        chi2_before: raw.chi2_before,
        chi2_after: raw.chi2_after,
        data_count: raw.data_count,
        variance_scale: raw.variance_scale,
        parameters,
        correlation,
    })
}

/// The parameter an entry names (exactly one of its keys).
fn which(p: &spec::PosteriorParameterSpec, model: &Model) -> Result<Parameter, String> {
    let given = [
        p.spring.is_some(),
        p.inertia.is_some(),
        p.damping.is_some(),
        p.damping_mode.is_some(),
    ];
    if given.iter().filter(|&&g| g).count() != 1 {
        return Err(
            "a parameter names exactly one of spring = [A, B], inertia = JOINT, damping = \"uniform\", damping_mode = N".into(),
        );
    }
    if let Some(between) = &p.spring {
        let [a, b] = *between.get_ref();
        let index = |id| {
            model
                .joint_index(id)
                .ok_or_else(|| format!("spring {a}-{b}: joint {id} is not in the model"))
        };
        let (ia, ib) = (index(a)?, index(b)?);
        return model
            .springs
            .iter()
            .position(|s| (s.a, s.b) == (ia, ib) || (s.a, s.b) == (ib, ia))
            .map(Parameter::Stiffness)
            .ok_or_else(|| format!("the spec has no spring between joints {a} and {b}"));
    }
    if let Some(joint) = &p.inertia {
        let id = *joint.get_ref();
        return model
            .joint_index(id)
            .map(Parameter::Inertia)
            .ok_or_else(|| format!("joint {id} is not in the model"));
    }
    if let Some(scope) = &p.damping {
        return match DampingScope::parse(scope.get_ref()) {
            Some(DampingScope::Uniform) => Ok(Parameter::DampingUniform),
            _ => Err(format!(
                "damping = \"{}\": only \"uniform\" (one factor); a single mode is damping_mode = N",
                scope.get_ref()
            )),
        };
    }
    match p.damping_mode.as_ref().map(|m| *m.get_ref()) {
        Some(e) if e >= 1 => Ok(Parameter::DampingMode(e)),
        _ => Err("damping_mode is a 1-based elastic mode index".into()),
    }
}
