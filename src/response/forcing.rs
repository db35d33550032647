//! Forcing: built-in torque shapes, the BECO torque model, and torque histories read
//! from CSV.

use super::{ResponseError, MAX_SAMPLES};
use crate::units::{System, TorqueUnit};
use std::f64::consts::PI;

/// The BECO torque model of the synthetic flight records: the change of the roll torque
/// at the gimbal block from its steady pre-cutoff value, as the booster thrust decays
/// with chamber-pressure pulsation.
///
/// With `τ = t − onset_s`, the thrust fraction left is `r(τ) = 1 − τ/decay_s` during the
/// decay (1 before, 0 after), the pulsation is
/// `p(τ) = pulsation_fraction · e^{−τ/pulsation_decay_s} · sin(2π·pulsation_hz·τ + phase_rad)`,
/// and the torque is `T = level_in_lb · r · (1 + p)`. [`BecoTorque::sample`] returns the
/// change `T − level_in_lb`, the part that excites the vehicle from its steady state:
/// zero before the onset, `−level_in_lb` once the thrust is gone.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct BecoTorque {
    /// Time at which the thrust decay begins (the cutoff signal), s.
    pub onset_s: f64,
    /// Steady roll torque before cutoff, in·lb (the amount lost at cutoff).
    pub level_in_lb: f64,
    /// Duration of the thrust decay from full to none, s.
    pub decay_s: f64,
    /// Frequency of the chamber-pressure pulsation during the decay, Hz.
    pub pulsation_hz: f64,
    /// Amplitude of the pulsation as a fraction of the torque left.
    pub pulsation_fraction: f64,
    /// Time constant of the pulsation's exponential decay, s.
    pub pulsation_decay_s: f64,
    /// Phase of the pulsation at the onset, rad.
    pub phase_rad: f64,
}

impl Default for BecoTorque {
    /// A 10,000 in·lb roll torque lost over 0.1 s from t = 0.05 s, with a 68 Hz pulsation
    /// of 30 % decaying in 0.05 s (the Ranger V response was dominated by 65–70 Hz).
    fn default() -> Self {
        BecoTorque {
            onset_s: 0.05,
            level_in_lb: 10_000.0,
            decay_s: 0.1,
            pulsation_hz: 68.0,
            pulsation_fraction: 0.3,
            pulsation_decay_s: 0.05,
            phase_rad: 0.0,
        }
    }
}

impl BecoTorque {
    /// The torque without its pulsation: the step as a ramp between its end values
    /// (zero, then `−level_in_lb` after the decay). What is left of the torque once
    /// this is taken out is its dynamic part.
    pub fn ramp(&self) -> BecoTorque {
        BecoTorque {
            pulsation_fraction: 0.0,
            ..*self
        }
    }

    /// The torque change at time `t_s`, in·lb (see the type's docs).
    pub fn sample(&self, t_s: f64) -> f64 {
        let tau = t_s - self.onset_s;
        if tau < 0.0 {
            return 0.0;
        }
        let left = if self.decay_s > 0.0 {
            (1.0 - tau / self.decay_s).max(0.0)
        } else {
            0.0
        };
        let pulsation = self.pulsation_fraction
            * (-tau / self.pulsation_decay_s).exp()
            * (2.0 * PI * self.pulsation_hz * tau + self.phase_rad).sin();
        self.level_in_lb * (left * (1.0 + pulsation) - 1.0)
    }
}

/// A built-in torque shape, applied from t = 0.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Shape {
    /// `amp` from t = 0 on (`step:AMP`); the first sample carries the full amplitude, so
    /// the piecewise-linear history is exactly the step.
    Step { amp: f64 },
    /// A linear rise to `amp` over `rise_s`, then constant (`ramp:AMP:RISE_S`).
    Ramp { amp: f64, rise_s: f64 },
    /// `amp·sin(π t / duration_s)` for `t ≤ duration_s`, then 0 (`halfsine:AMP:DURATION_S`).
    HalfSine { amp: f64, duration_s: f64 },
    /// `amp·e^{−ζ 2π f t}·sin(2π f t)` (`decaysine:AMP:FREQ_HZ:ZETA`).
    DecaySine {
        amp: f64,
        frequency_hz: f64,
        zeta: f64,
    },
    /// The BECO torque model with its default parameters (`beco`).
    Beco(BecoTorque),
}

impl Shape {
    /// Parses `step:AMP`, `ramp:AMP:RISE_S`, `halfsine:AMP:DURATION_S`,
    /// `decaysine:AMP:FREQ_HZ:ZETA` or `beco`.
    pub fn parse(text: &str) -> Result<Shape, ResponseError> {
        let bad = |problem: String| ResponseError::BadShape {
            text: text.to_string(),
            problem,
        };
        let mut parts = text.trim().split(':').map(str::trim);
        let kind = parts.next().unwrap_or_default().to_ascii_lowercase();
        let args: Vec<&str> = parts.collect();
        let (names, usage): (&[&str], &str) = match kind.as_str() {
            "step" => (&["AMP"], "step:AMP"),
            "ramp" => (&["AMP", "RISE_S"], "ramp:AMP:RISE_S"),
            "halfsine" => (&["AMP", "DURATION_S"], "halfsine:AMP:DURATION_S"),
            "decaysine" => (&["AMP", "FREQ_HZ", "ZETA"], "decaysine:AMP:FREQ_HZ:ZETA"),
            "beco" => (&[], "beco"),
            _ => {
                return Err(bad(
                    "not a CSV file or a known shape; shapes are step:AMP, ramp:AMP:RISE_S, \
                     halfsine:AMP:DURATION_S, decaysine:AMP:FREQ_HZ:ZETA, beco"
                        .into(),
                ))
            }
        };
        if args.len() != names.len() {
            return Err(bad(format!("write it as {usage}")));
        }
        let mut values = Vec::with_capacity(args.len());
        for (arg, name) in args.iter().zip(names) {
            let value = arg
                .parse::<f64>()
                .ok()
                .filter(|v| v.is_finite())
                .ok_or_else(|| bad(format!("{name} `{arg}` is not a finite number")))?;
            if *name != "AMP" && value <= 0.0 && !(*name == "ZETA" && value == 0.0) {
                return Err(bad(format!("{name} must be positive, not {value}")));
            }
            values.push(value);
        }
        Ok(match kind.as_str() {
            "step" => Shape::Step { amp: values[0] },
            "ramp" => Shape::Ramp {
                amp: values[0],
                rise_s: values[1],
            },
            "halfsine" => Shape::HalfSine {
                amp: values[0],
                duration_s: values[1],
            },
            "decaysine" => Shape::DecaySine {
                amp: values[0],
                frequency_hz: values[1],
                zeta: values[2],
            },
            _ => Shape::Beco(BecoTorque::default()),
        })
    }

    /// The torque at `t_s` (0 before t = 0).
    pub fn sample(&self, t_s: f64) -> f64 {
        if t_s < 0.0 {
            return 0.0;
        }
        match *self {
            Shape::Step { amp } => amp,
            Shape::Ramp { amp, rise_s } => amp * (t_s / rise_s).min(1.0),
            Shape::HalfSine { amp, duration_s } if t_s <= duration_s => {
                amp * (PI * t_s / duration_s).sin()
            }
            Shape::HalfSine { .. } => 0.0,
            Shape::DecaySine {
                amp,
                frequency_hz,
                zeta,
            } => {
                let w = 2.0 * PI * frequency_hz;
                amp * (-zeta * w * t_s).exp() * (w * t_s).sin()
            }
            Shape::Beco(beco) => beco.sample(t_s),
        }
    }

    /// Samples at `k·dt_s` for `k = 0 ..= duration_s/dt_s` (rounded).
    pub fn samples(&self, dt_s: f64, duration_s: f64) -> Result<Vec<f64>, ResponseError> {
        if !(dt_s.is_finite() && dt_s > 0.0) {
            return Err(ResponseError::BadTimeStep { dt_s });
        }
        if !(duration_s.is_finite() && duration_s >= 0.0) {
            return Err(ResponseError::BadDuration { duration_s });
        }
        let steps = (duration_s / dt_s).round();
        if steps >= MAX_SAMPLES as f64 {
            return Err(ResponseError::TooManySamples {
                what: "the torque history",
                count: steps + 1.0,
                limit: MAX_SAMPLES,
            });
        }
        let steps = steps as usize;
        Ok((0..=steps).map(|k| self.sample(k as f64 * dt_s)).collect())
    }
}

/// A uniformly sampled torque history: `time_s`, then one column per input (read from CSV
/// by `TimeHistory::load` in the loading layer, `crate::io`).
#[derive(Debug, Clone, PartialEq)]
pub struct TimeHistory {
    /// Time of the first sample, s.
    pub start_s: f64,
    pub dt_s: f64,
    /// Column names after `time_s`.
    pub names: Vec<String>,
    /// One history per column.
    pub columns: Vec<Vec<f64>>,
}

impl TimeHistory {
    /// The columns named `names`, in that order; an unknown name is refused with the
    /// columns there are (`origin` names the history).
    pub fn select(mut self, names: &[String], origin: &str) -> Result<TimeHistory, ResponseError> {
        let mut columns = Vec::with_capacity(names.len());
        for name in names {
            let at =
                self.names
                    .iter()
                    .position(|n| n == name)
                    .ok_or_else(|| ResponseError::Csv {
                        path: origin.to_string(),
                        line: 1,
                        problem: format!(
                            "no column `{name}`; the columns after `time_s` are {}",
                            self.names.join(", ")
                        ),
                    })?;
            columns.push(std::mem::take(&mut self.columns[at]));
        }
        self.names = names.to_vec();
        self.columns = columns;
        Ok(self)
    }

    /// Checks that no column's name states a torque unit (`_in_lb`, `_ft_lb`, `_n_m`)
    /// other than `system`'s, in which the history acts: a column `torque_41_n_m` on an
    /// inch-pound model would be 8.85 times too weak. A name that states no unit is
    /// taken in `system`'s. `origin` names the history in the error.
    pub fn check_torque_units(&self, system: System, origin: &str) -> Result<(), ResponseError> {
        let expected = TorqueUnit::of(system);
        let stated = |name: &String| Some((name.clone(), TorqueUnit::of_name(name)?));
        match self
            .names
            .iter()
            .filter_map(stated)
            .find(|(_, unit)| *unit != expected)
        {
            None => Ok(()),
            Some((column, unit)) => Err(ResponseError::TorqueUnit {
                path: origin.to_string(),
                column,
                unit: unit.label(),
                expected: expected.label(),
            }),
        }
    }

    /// Checks that the history has one column per input; `origin` names it in the error.
    pub fn check_columns(&self, expected: usize, origin: &str) -> Result<(), ResponseError> {
        if self.columns.len() == expected {
            return Ok(());
        }
        Err(ResponseError::ColumnCount {
            path: origin.to_string(),
            found: self.columns.len(),
            names: self.names.join(", "),
            expected,
        })
    }
}
