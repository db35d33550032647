//! A torque history carried to another vehicle: applied at its gimbal block, the
//! angular acceleration at its field joint (where the shaker drives the qualification
//! test article) and the torque in every spring at that joint (the adapter and the
//! spacecraft branches), by the modal transient from rest.

use super::{PipelineError, PlanCache};
use crate::modal::{self, Modes};
use crate::model::{JointId, Model};
use crate::response::{Output, SpringRef, TransientPlan, Truncation};
use crate::units::System;
use std::sync::Arc;

/// The target vehicle's response to one torque history.
#[derive(Debug, Clone)]
pub struct Carried {
    pub dt_s: f64,
    /// Angular acceleration at the field joint, rad/s², from t = 0 (the torque's first
    /// sample).
    pub accel_rad_s2: Vec<f64>,
    /// Torque in each spring at the field joint: column name (`torque_26_16_in_lb`)
    /// and history, in the target's torque unit.
    pub spring_torques: Vec<(String, Vec<f64>)>,
    /// The target's unit system (the springs' torque unit).
    pub units: System,
}

impl Carried {
    /// Largest |angular acceleration| at the field joint, rad/s².
    pub fn accel_peak_rad_s2(&self) -> f64 {
        self.accel_rad_s2.iter().fold(0.0, |a, v| a.max(v.abs()))
    }
}

/// Carries torques to one target: modes once, a transient plan per sampling step.
pub struct Carrier {
    model: Model,
    modes: Modes,
    input: usize,
    field: usize,
    /// The field joint's acceleration, then the torque of each spring at it.
    outputs: Vec<Output>,
    plans: PlanCache<u64, TransientPlan>,
}

impl Carrier {
    /// The target `model` with torques at `input` (point name or joint id) and the
    /// response at `field_joint`.
    pub fn new(model: &Model, input: &str, field_joint: &str) -> Result<Carrier, PipelineError> {
        let input = model.resolve_point(input)?;
        let field = model.resolve_point(field_joint)?;
        Carrier::with_modes(model, modal::solve(model)?, input, field)
    }

    /// The same carrier (input and field joint) on another model of the same vehicle
    /// (same joints and springs; other values), whose modes are `modes`: a sample of a
    /// Monte Carlo.
    pub fn with_model(&self, model: &Model, modes: Modes) -> Result<Carrier, PipelineError> {
        let same = model.joints().len() == self.model.joints().len()
            && model
                .joints()
                .iter()
                .zip(self.model.joints())
                .all(|(a, b)| a.id == b.id)
            && model.springs().len() == self.model.springs().len();
        if !same {
            return Err(PipelineError::Record {
                record: model.origin().to_string(),
                problem: format!(
                    "not a model of the vehicle of {} (its joints or springs differ)",
                    self.model.origin()
                ),
            });
        }
        Carrier::with_modes(model, modes, self.input, self.field)
    }

    fn with_modes(
        model: &Model,
        modes: Modes,
        input: usize,
        field: usize,
    ) -> Result<Carrier, PipelineError> {
        let mut outputs = vec![Output::Acceleration(field)];
        for spring in model
            .springs()
            .iter()
            .filter(|s| s.a == field || s.b == field)
        {
            outputs.push(Output::Torque(SpringRef::find(model, spring.a, spring.b)?));
        }
        Ok(Carrier {
            model: model.clone(),
            modes,
            input,
            field,
            outputs,
            plans: PlanCache::default(),
        })
    }

    pub fn model(&self) -> &Model {
        &self.model
    }

    /// Joint id of the field joint.
    pub fn field_joint(&self) -> JointId {
        self.model.joints()[self.field].id
    }

    /// Joint id where the torque is applied.
    pub fn input_joint(&self) -> JointId {
        self.model.joints()[self.input].id
    }

    /// The response to `torque` in `unit`'s torque unit (samples every `dt_s` from
    /// rest, linear between), converted to the target's unit first.
    pub fn carry(&self, torque: &[f64], unit: System, dt_s: f64) -> Result<Carried, PipelineError> {
        let plan = self.plan(dt_s)?;
        let factor = unit.torque_factor_to(self.model.units().system);
        let converted: Vec<f64>;
        let torque = if factor == 1.0 {
            torque
        } else {
            converted = torque.iter().map(|t| t * factor).collect();
            &converted
        };
        let mut response = plan.run(&[torque])?;
        let accel_rad_s2 = std::mem::take(&mut response.values[0]);
        let spring_torques = self.outputs[1..]
            .iter()
            .zip(response.values.drain(1..))
            .map(|(output, values)| (output.column_name(&self.model), values))
            .collect();
        Ok(Carried {
            dt_s,
            accel_rad_s2,
            spring_torques,
            units: self.model.units().system,
        })
    }

    fn plan(&self, dt_s: f64) -> Result<Arc<TransientPlan>, PipelineError> {
        self.plans.get_or_make(dt_s.to_bits(), || {
            TransientPlan::new(
                &self.model,
                &self.modes,
                self.model.damping(),
                dt_s,
                &[self.input],
                &self.outputs,
                Truncation::none(),
            )
            .map_err(PipelineError::from)
        })
    }
}
