//! Tests of the response module against independent oracles: closed forms, a direct
//! time integration of the physical equations, the DFT of the impulse response, and
//! equilibrium.

use super::*;
use crate::modal;
use crate::model::{LoadOptions, Model};
use std::collections::BTreeMap;
use std::f64::consts::PI;

fn ranger() -> Model {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/specs/ranger_final.toml");
    Model::load(path, LoadOptions::default()).unwrap()
}

fn uniform_damping(zeta: f64) -> Damping {
    Damping {
        default_zeta: zeta,
        per_mode: BTreeMap::new(),
    }
}

/// Free vibration of `q̈ + 2ζω q̇ + ω² q = 0` from `(q0, v0)`, closed form per regime.
fn free_vibration(omega: f64, zeta: f64, q0: f64, v0: f64, t: f64) -> (f64, f64) {
    if zeta < 1.0 {
        let wd = omega * (1.0 - zeta * zeta).sqrt();
        let s = zeta * omega;
        let b = (v0 + s * q0) / wd;
        let e = (-s * t).exp();
        let (sn, cs) = (wd * t).sin_cos();
        let q = e * (q0 * cs + b * sn);
        let v = e * (-s * (q0 * cs + b * sn) + wd * (-q0 * sn + b * cs));
        (q, v)
    } else if zeta == 1.0 {
        let b = v0 + omega * q0;
        let e = (-omega * t).exp();
        (e * (q0 + b * t), e * (b - omega * (q0 + b * t)))
    } else {
        let root = (zeta * zeta - 1.0).sqrt();
        let (s1, s2) = (-omega * (zeta - root), -omega * (zeta + root));
        let a = (v0 - s2 * q0) / (s1 - s2);
        let b = q0 - a;
        (
            a * (s1 * t).exp() + b * (s2 * t).exp(),
            a * s1 * (s1 * t).exp() + b * s2 * (s2 * t).exp(),
        )
    }
}

/// Response from rest to `f = f0 + slope·t`, closed form (particular + free vibration).
fn linear_forcing(omega: f64, zeta: f64, f0: f64, slope: f64, t: f64) -> (f64, f64) {
    if omega == 0.0 {
        return (
            f0 * t * t / 2.0 + slope * t.powi(3) / 6.0,
            f0 * t + slope * t * t / 2.0,
        );
    }
    let k = omega * omega;
    let c = 2.0 * zeta * omega;
    // q_p = α + β t with β = slope/k, α = (f0 − c β)/k.
    let beta = slope / k;
    let alpha = (f0 - c * beta) / k;
    let (qh, vh) = free_vibration(omega, zeta, -alpha, -beta, t);
    (alpha + beta * t + qh, beta + vh)
}

fn propagate(step: &ModeStep, force: impl Fn(usize) -> f64, steps: usize) -> (f64, f64) {
    let (mut q, mut v) = (0.0, 0.0);
    for k in 0..steps {
        let (f0, f1) = (force(k), force(k + 1));
        let qn = step.a[0][0] * q + step.a[0][1] * v + step.b0[0] * f0 + step.b1[0] * f1;
        let vn = step.a[1][0] * q + step.a[1][1] * v + step.b0[1] * f0 + step.b1[1] * f1;
        (q, v) = (qn, vn);
    }
    (q, v)
}

#[test]
fn mode_step_matches_closed_forms_in_every_regime() {
    // (ω rad/s, ζ, dt s, steps): rigid, undamped, underdamped, critical, overdamped, a
    // low mode at a tiny step (ω·dt = 6e-5) and a stiff overdamped one (ω·dt = 3).
    let cases = [
        (0.0, 0.0, 1e-3, 500),
        (2.0 * PI * 50.0, 0.0, 1e-3, 500),
        (2.0 * PI * 50.0, 0.05, 1e-3, 500),
        (2.0 * PI * 50.0, 1.0, 1e-3, 500),
        (2.0 * PI * 50.0, 3.0, 1e-3, 500),
        (2.0 * PI * 1.0, 0.02, 1e-5, 20_000),
        (2.0 * PI * 500.0, 3.0, 1e-3, 50),
    ];
    for (omega, zeta, dt, steps) in cases {
        let step = ModeStep::new(omega * omega, zeta, dt);
        let t = dt * steps as f64;
        for (f0, slope) in [(1.0, 0.0), (0.0, 1.0), (2.0, -3.0)] {
            let (q, v) = propagate(&step, |k| f0 + slope * k as f64 * dt, steps);
            let (q_ref, v_ref) = linear_forcing(omega, zeta, f0, slope, t);
            // The size of a response to forcing of magnitude |f0| + |slope|·t.
            let size = if omega > 0.0 {
                2.0 / (omega * omega)
            } else {
                t * t
            };
            let q_scale = q_ref.abs().max((f0.abs() + slope.abs() * t) * size);
            let v_scale = v_ref.abs().max(q_scale * omega.max(1.0 / t));
            assert!(
                (q - q_ref).abs() <= 1e-9 * q_scale,
                "ω {omega} ζ {zeta} dt {dt} f0 {f0} slope {slope}: q {q} vs {q_ref}"
            );
            assert!(
                (v - v_ref).abs() <= 1e-9 * v_scale,
                "ω {omega} ζ {zeta} dt {dt} f0 {f0} slope {slope}: v {v} vs {v_ref}"
            );
        }
        // Free vibration from an initial displacement and velocity.
        let (mut q, mut v) = (1.0, -2.0);
        for _ in 0..steps {
            (q, v) = (
                step.a[0][0] * q + step.a[0][1] * v,
                step.a[1][0] * q + step.a[1][1] * v,
            );
        }
        let (q_ref, v_ref) = if omega == 0.0 {
            (1.0 - 2.0 * t, -2.0)
        } else {
            free_vibration(omega, zeta, 1.0, -2.0, t)
        };
        let scale = 1.0 + 2.0 * t + 2.0 / omega.max(1e-300);
        assert!(
            (q - q_ref).abs() <= 1e-10 * scale,
            "ω {omega} ζ {zeta}: q {q} vs {q_ref}"
        );
        assert!(
            (v - v_ref).abs() <= 1e-10 * scale * omega.max(1.0),
            "ω {omega} ζ {zeta}: v {v} vs {v_ref}"
        );
    }
}

/// Two inertias joined by one spring: I1 = 3000, I2 = 1000 lb·in² (weight), k = 2e6.
const TWO_DOF: &str = r#"
name = "two inertias"
joints = [ { id = 1, station = 0.0, inertia = 3000.0 }, { id = 2, station = 10.0, inertia = 1000.0 } ]
springs = [ { between = [1, 2], k = 2.0e6 } ]
[damping]
default_zeta = 0.02
"#;

struct TwoDof {
    model: Model,
    m1: f64,
    m2: f64,
    k: f64,
    omega: f64,
    /// Elastic shape, unit generalized mass, by hand.
    phi: [f64; 2],
}

fn two_dof() -> TwoDof {
    let model = Model::from_spec_str(TWO_DOF, "two_dof", LoadOptions::default()).unwrap();
    let (m1, m2, k): (f64, f64, f64) = (3000.0 / 386.0, 1000.0 / 386.0, 2.0e6);
    let omega = (k * (1.0 / m1 + 1.0 / m2)).sqrt();
    let c = (m2 / (m1 * (m1 + m2))).sqrt();
    TwoDof {
        model,
        m1,
        m2,
        k,
        omega,
        phi: [c, -c * m1 / m2],
    }
}

#[test]
fn two_dof_step_response_is_the_closed_form() {
    let s = two_dof();
    let modes = modal::solve(&s.model).unwrap();
    let spring = SpringRef::find(&s.model, 0, 1).unwrap();
    let outputs = [
        Output::Angle(1),
        Output::Velocity(0),
        Output::Acceleration(1),
        Output::Torque(spring),
    ];
    let dt = 1e-4;
    let plan = TransientPlan::new(
        &s.model,
        &modes,
        s.model.damping(),
        dt,
        &[0],
        &outputs,
        Truncation::none(),
    )
    .unwrap();
    let torque = 500.0;
    let history = vec![torque; 2001];
    let response = plan.run(&[&history]).unwrap();
    let total = s.m1 + s.m2;
    let zeta = 0.02;
    for k in (0..history.len()).step_by(37) {
        let t = k as f64 * dt;
        // Elastic modal coordinate per unit modal force, and its derivatives.
        let (q, v) = linear_forcing(s.omega, zeta, 1.0, 0.0, t);
        let a = 1.0 - 2.0 * zeta * s.omega * v - s.omega * s.omega * q;
        let f = torque * s.phi[0];
        let expected = [
            torque * t * t / (2.0 * total) + s.phi[1] * f * q,
            torque * t / total + s.phi[0] * f * v,
            torque / total + s.phi[1] * f * a,
            s.k * (s.phi[0] - s.phi[1]) * f * q,
        ];
        for (o, want) in expected.iter().enumerate() {
            let got = response.values[o][k];
            let scale = response.values[o]
                .iter()
                .fold(0.0f64, |m, v| m.max(v.abs()));
            assert!(
                (got - want).abs() <= 1e-9 * scale,
                "output {o} at {t} s: {got} vs {want}"
            );
        }
    }
    // Undamped, the spring torque is T·m2/(m1 + m2)·(1 − cos ωt): peak twice the static.
    let plan0 = TransientPlan::new(
        &s.model,
        &modes,
        &uniform_damping(0.0),
        dt,
        &[0],
        &outputs[3..],
        Truncation::none(),
    )
    .unwrap();
    let torque_response = plan0.run(&[&history]).unwrap();
    for k in 0..history.len() {
        let t = k as f64 * dt;
        let want = torque * s.m2 / total * (1.0 - (s.omega * t).cos());
        assert!((torque_response.values[0][k] - want).abs() <= 1e-9 * torque);
    }
}

#[test]
fn two_dof_half_sine_response_is_the_closed_form() {
    let s = two_dof();
    let modes = modal::solve(&s.model).unwrap();
    let (amp, duration) = (800.0, 0.01);
    let dt = 1e-5;
    let history = Shape::HalfSine {
        amp,
        duration_s: duration,
    }
    .samples(dt, 0.05)
    .unwrap();
    let plan = TransientPlan::new(
        &s.model,
        &modes,
        &uniform_damping(0.0),
        dt,
        &[0],
        &[Output::Angle(1), Output::Acceleration(1)],
        Truncation::none(),
    )
    .unwrap();
    let response = plan.run(&[&history]).unwrap();
    let total = s.m1 + s.m2;
    let big = PI / duration;
    let w = s.omega;
    // Undamped elastic coordinate per unit modal amplitude, q̈ + ω² q = sin(Ω t) on [0, d].
    let forced = |t: f64| {
        let c = 1.0 / (w * w - big * big);
        (
            c * ((big * t).sin() - big / w * (w * t).sin()),
            c * big * ((big * t).cos() - (w * t).cos()),
        )
    };
    let (qd, vd) = forced(duration);
    let elastic = |t: f64| {
        if t <= duration {
            forced(t)
        } else {
            free_vibration(w, 0.0, qd, vd, t - duration)
        }
    };
    let rigid = |t: f64| {
        let a = amp / total;
        let tt = t.min(duration);
        let theta = a * (tt / big - (big * tt).sin() / (big * big));
        let rate = a * (1.0 - (big * tt).cos()) / big;
        theta + rate * (t - tt)
    };
    let angle_scale = response.values[0]
        .iter()
        .fold(0.0f64, |m, v| m.max(v.abs()));
    let accel_scale = response.values[1]
        .iter()
        .fold(0.0f64, |m, v| m.max(v.abs()));
    for k in (0..history.len()).step_by(13) {
        let t = k as f64 * dt;
        let (q, _) = elastic(t);
        let force_now = if t <= duration { (big * t).sin() } else { 0.0 };
        let modal = amp * s.phi[0];
        let angle = rigid(t) + s.phi[1] * modal * q;
        let accel = amp * force_now / total + s.phi[1] * modal * (force_now - w * w * q);
        // Tolerance: the first-order hold of a sine sampled 1000 times per half period.
        assert!(
            (response.values[0][k] - angle).abs() <= 1e-5 * angle_scale,
            "angle at {t}"
        );
        assert!(
            (response.values[1][k] - accel).abs() <= 1e-5 * accel_scale,
            "accel at {t}"
        );
    }
}

/// Direct RK4 integration of `M θ̈ + C θ̇ + K θ = T` with `C = M Φ diag(2ζω) Φᵀ M`.
struct Physical {
    mass: Vec<f64>,
    stiffness: Vec<Vec<f64>>,
    damping: Vec<Vec<f64>>,
}

impl Physical {
    fn new(model: &Model, modes: &modal::Modes, zeta: &[f64]) -> Physical {
        let n = model.len();
        let mass: Vec<f64> = model.joints().iter().map(|j| j.mass_inertia).collect();
        let mut stiffness = vec![vec![0.0; n]; n];
        for s in model.springs() {
            stiffness[s.a][s.a] += s.k;
            stiffness[s.b][s.b] += s.k;
            stiffness[s.a][s.b] -= s.k;
            stiffness[s.b][s.a] -= s.k;
        }
        let mut damping = vec![vec![0.0; n]; n];
        for (r, z) in zeta.iter().enumerate() {
            let c = 2.0 * z * modes.omega2[r].sqrt();
            for i in 0..n {
                for j in 0..n {
                    damping[i][j] +=
                        mass[i] * modes.component(r, i) * c * modes.component(r, j) * mass[j];
                }
            }
        }
        Physical {
            mass,
            stiffness,
            damping,
        }
    }

    fn acceleration(&self, theta: &[f64], rate: &[f64], torque: &[f64]) -> Vec<f64> {
        (0..theta.len())
            .map(|i| {
                let elastic: f64 = (0..theta.len())
                    .map(|j| self.stiffness[i][j] * theta[j] + self.damping[i][j] * rate[j])
                    .sum();
                (torque[i] - elastic) / self.mass[i]
            })
            .collect()
    }
}

#[test]
fn modal_transient_agrees_with_direct_integration_on_ranger() {
    let model = ranger();
    let modes = modal::solve(&model).unwrap();
    let zeta = modal_damping(&modes, model.damping()).unwrap();
    let input = model.resolve_point("gimbal_block").unwrap();
    let out = model.resolve_point("adapter_accelerometers").unwrap();
    let base = model.resolve_point("agena_adapter_base").unwrap();
    let spring = SpringRef::find(&model, base, out).unwrap();
    let outputs = [
        Output::Angle(out),
        Output::Velocity(out),
        Output::Acceleration(out),
        Output::Torque(spring),
    ];
    let dt = 1e-4;
    let forcing = Shape::HalfSine {
        amp: 1.0e4,
        duration_s: 0.02,
    }
    .samples(dt, 0.06)
    .unwrap();
    let plan = TransientPlan::new(
        &model,
        &modes,
        model.damping(),
        dt,
        &[input],
        &outputs,
        Truncation::none(),
    )
    .unwrap();
    let response = plan.run(&[&forcing]).unwrap();

    // RK4 with 20 substeps per sample; the torque is the same piecewise-linear history.
    let physical = Physical::new(&model, &modes, &zeta);
    let substeps = 20;
    let h = dt / substeps as f64;
    let omega_max = modes.omega2.iter().fold(0.0f64, |m, &w| m.max(w)).sqrt();
    assert!(
        omega_max * h < 0.5,
        "RK4 step {h} s too long for ω_max {omega_max}"
    );
    let n = model.len();
    let torque_at = |t: f64| {
        let x = t / dt;
        let k = (x.floor() as usize).min(forcing.len() - 2);
        let w = x - k as f64;
        let mut torque = vec![0.0; n];
        torque[input] = forcing[k] * (1.0 - w) + forcing[k + 1] * w;
        torque
    };
    let (mut theta, mut rate) = (vec![0.0; n], vec![0.0; n]);
    let axpy = |x: &[f64], a: f64, y: &[f64]| -> Vec<f64> {
        x.iter().zip(y).map(|(x, y)| x + a * y).collect()
    };
    let mut direct = vec![Vec::new(); 4];
    for k in 0..forcing.len() {
        let t = k as f64 * dt;
        let accel = physical.acceleration(&theta, &rate, &torque_at(t));
        direct[0].push(theta[out]);
        direct[1].push(rate[out]);
        direct[2].push(accel[out]);
        direct[3].push(spring.k * (theta[spring.a] - theta[spring.b]));
        if k + 1 == forcing.len() {
            break;
        }
        for s in 0..substeps {
            let t0 = t + s as f64 * h;
            let k1v = physical.acceleration(&theta, &rate, &torque_at(t0));
            let k1x = rate.clone();
            let (x2, v2) = (axpy(&theta, h / 2.0, &k1x), axpy(&rate, h / 2.0, &k1v));
            let k2v = physical.acceleration(&x2, &v2, &torque_at(t0 + h / 2.0));
            let (x3, v3) = (axpy(&theta, h / 2.0, &v2), axpy(&rate, h / 2.0, &k2v));
            let k3v = physical.acceleration(&x3, &v3, &torque_at(t0 + h / 2.0));
            let (x4, v4) = (axpy(&theta, h, &v3), axpy(&rate, h, &k3v));
            let k4v = physical.acceleration(&x4, &v4, &torque_at(t0 + h));
            for i in 0..n {
                theta[i] += h / 6.0 * (k1x[i] + 2.0 * v2[i] + 2.0 * v3[i] + v4[i]);
                rate[i] += h / 6.0 * (k1v[i] + 2.0 * k2v[i] + 2.0 * k3v[i] + k4v[i]);
            }
        }
    }
    for (o, name) in ["angle", "velocity", "acceleration", "torque"]
        .iter()
        .enumerate()
    {
        let scale = direct[o].iter().fold(0.0f64, |m, v| m.max(v.abs()));
        let error = response.values[o]
            .iter()
            .zip(&direct[o])
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max);
        assert!(
            error <= 1e-6 * scale,
            "{name}: error {error:e} against peak {scale:e}"
        );
    }
}

#[test]
fn frf_is_the_dft_of_the_impulse_response() {
    let model = ranger();
    let modes = modal::solve(&model).unwrap();
    let damping = uniform_damping(0.05);
    let input = model.resolve_point("41").unwrap();
    let out = model.resolve_point("43").unwrap();
    let spring = SpringRef::find(&model, model.resolve_point("5").unwrap(), out).unwrap();
    let outputs = [
        Output::Acceleration(out),
        Output::Torque(spring),
        Output::Acceleration(input),
    ];
    let dt = 2.5e-5;
    let samples = 200_001; // 5 s: the slowest mode decays by e^-20
    let mut impulse = vec![0.0; samples];
    impulse[1] = 1.0 / dt; // a unit-area triangle centred on t = dt
    let plan = TransientPlan::new(
        &model,
        &modes,
        &damping,
        dt,
        &[input],
        &outputs,
        Truncation::none(),
    )
    .unwrap();
    let response = plan.run(&[&impulse]).unwrap();
    let freqs = [
        0.0, 5.0, 12.57, 20.0, 34.56, 45.0, 55.27, 67.54, 80.0, 100.0, 150.0,
    ];
    // The pole factors of one output's FRF serve every output of the model (the
    // factored sum is checked against the DFT below, and against `eval`).
    let factors = Frf::new(&model, &modes, input, outputs[1], &damping)
        .unwrap()
        .pole_factors(&freqs);
    let other_damping = Frf::new(&model, &modes, input, outputs[0], &uniform_damping(0.04));
    assert!(Frf::eval_factored(&[other_damping.unwrap()], &factors).is_none());
    let frfs: Vec<Frf> = outputs
        .iter()
        .map(|o| Frf::new(&model, &modes, input, *o, &damping).unwrap())
        .collect();
    let factored = Frf::eval_factored(&frfs, &factors).unwrap();
    for (o, output) in outputs.iter().enumerate() {
        let frf = &frfs[o];
        let exact = frf.eval_many(&freqs).unwrap();
        let largest = exact.iter().fold(0.0f64, |m, v| m.max(v.norm()));
        for (a, b) in factored[o].iter().zip(&exact) {
            assert!(
                (a - b).norm() <= 1e-12 * largest,
                "factored {a} against {b}"
            );
        }
        for (&f, h) in freqs.iter().zip(&exact) {
            let w = 2.0 * PI * f;
            let dft: faer::c64 = response.values[o]
                .iter()
                .enumerate()
                .map(|(k, &y)| faer::c64::from_polar(y * dt, -w * k as f64 * dt))
                .sum();
            // The triangle's transform: e^{-iω dt} sinc²(ω dt / 2).
            let x = w * dt / 2.0;
            let sinc2 = if x == 0.0 { 1.0 } else { (x.sin() / x).powi(2) };
            let estimate = dft * faer::c64::from_polar(1.0 / sinc2, w * dt);
            let error = (estimate - h).norm();
            assert!(
                error <= 1e-4 * largest,
                "{} at {f} Hz: DFT {estimate} vs FRF {h} (error {error:e}, peak {largest:e})",
                output.quantity()
            );
        }
    }
}

#[test]
fn internal_torques_balance_applied_torque_minus_inertia_loads() {
    let model = ranger();
    let modes = modal::solve(&model).unwrap();
    let input = model.resolve_point("gimbal_block").unwrap();
    let springs: Vec<SpringRef> = model
        .springs()
        .iter()
        .map(|s| SpringRef {
            a: s.a,
            b: s.b,
            k: s.k,
        })
        .collect();
    let mut outputs: Vec<Output> = (0..model.len()).map(Output::Acceleration).collect();
    outputs.extend(springs.iter().map(|&s| Output::Torque(s)));
    let dt = 1e-4;
    let forcing = Shape::Beco(BecoTorque::default()).samples(dt, 0.3).unwrap();
    // Undamped: modal damping is a distributed torque `C θ̇` that no spring carries.
    let plan = TransientPlan::new(
        &model,
        &modes,
        &uniform_damping(0.0),
        dt,
        &[input],
        &outputs,
        Truncation::none(),
    )
    .unwrap();
    let response = plan.run(&[&forcing]).unwrap();
    let level = BecoTorque::default().level_in_lb;
    for k in (0..forcing.len()).step_by(7) {
        for j in 0..model.len() {
            // I θ̈ = T_applied + Σ spring torques acting on the joint (+ at b, − at a).
            let applied = if j == input { forcing[k] } else { 0.0 };
            let internal: f64 = springs
                .iter()
                .enumerate()
                .map(|(s, spring)| {
                    let torque = response.values[model.len() + s][k];
                    if spring.b == j {
                        torque
                    } else if spring.a == j {
                        -torque
                    } else {
                        0.0
                    }
                })
                .sum();
            let inertia = model.joints()[j].mass_inertia * response.values[j][k];
            assert!(
                (applied + internal - inertia).abs() <= 1e-8 * level,
                "joint {} at sample {k}: {applied} + {internal} vs {inertia}",
                model.joints()[j].id
            );
        }
    }
}

#[test]
fn static_correction_restores_what_truncation_drops() {
    let model = ranger();
    let modes = modal::solve(&model).unwrap();
    let input = model.resolve_point("gimbal_block").unwrap();
    let out = model.resolve_point("adapter_accelerometers").unwrap();
    let spring = SpringRef::find(&model, model.resolve_point("5").unwrap(), out).unwrap();
    let outputs = [Output::Angle(out), Output::Torque(spring)];
    let dt = 1e-4;
    // A slow ramp: the dropped (high) modes respond quasi-statically.
    let forcing = Shape::Ramp {
        amp: 1.0e4,
        rise_s: 0.2,
    }
    .samples(dt, 0.4)
    .unwrap();
    let run = |truncation| {
        TransientPlan::new(
            &model,
            &modes,
            model.damping(),
            dt,
            &[input],
            &outputs,
            truncation,
        )
        .unwrap()
    };
    let full = run(Truncation::none()).run(&[&forcing]).unwrap();
    let keep = ModeSelection::Count(3);
    let corrected_plan = run(Truncation {
        keep,
        static_correction: true,
    });
    let bare_plan = run(Truncation {
        keep,
        static_correction: false,
    });
    let corrected = corrected_plan.run(&[&forcing]).unwrap();
    let bare = bare_plan.run(&[&forcing]).unwrap();
    let report = corrected_plan.truncation_report();
    assert_eq!(report.kept_elastic, 3);
    assert_eq!(report.total_elastic, modes.len() - 1);
    assert!(report.lowest_dropped_hz.unwrap() > report.highest_kept_hz.unwrap());
    let torque_share = report.outputs[1].dropped_static_share.unwrap();
    // The spring's elastic static torque is a small difference of large modal terms:
    // the dropped modes carry more than all of it (the kept ones overshoot).
    assert!(
        torque_share > 0.1 && torque_share.is_finite(),
        "{torque_share}"
    );
    let with = corrected.peak_difference(&full);
    let without = bare.peak_difference(&full);
    for o in 0..2 {
        let scale = full.values[o].iter().fold(0.0f64, |m, v| m.max(v.abs()));
        // What is left is the dynamic response of the dropped modes to the ramp's kinks.
        assert!(
            with[o] < 0.05 * without[o],
            "output {o}: {} vs {}",
            with[o],
            without[o]
        );
        assert!(
            with[o] < 0.1 * scale,
            "output {o}: {} against {scale}",
            with[o]
        );
    }
    // Truncating by frequency keeps the same modes.
    let by_frequency = run(Truncation {
        keep: ModeSelection::UpToHz(
            0.5 * (report.highest_kept_hz.unwrap() + report.lowest_dropped_hz.unwrap()),
        ),
        static_correction: true,
    });
    assert_eq!(by_frequency.mode_count(), corrected_plan.mode_count());
}

#[test]
fn a_uniform_initial_spin_stays_rigid() {
    let model = ranger();
    let modes = modal::solve(&model).unwrap();
    let out = model.resolve_point("43").unwrap();
    let spring = SpringRef::find(&model, model.resolve_point("5").unwrap(), out).unwrap();
    let outputs = [
        Output::Angle(out),
        Output::Acceleration(out),
        Output::Torque(spring),
    ];
    let dt = 1e-4;
    let plan = TransientPlan::new(
        &model,
        &modes,
        model.damping(),
        dt,
        &[out],
        &outputs,
        Truncation::none(),
    )
    .unwrap();
    let initial = InitialConditions {
        angle_rad: vec![0.01; model.len()],
        velocity_rad_s: vec![0.5; model.len()],
    };
    let response = plan.run_from(&[&vec![0.0; 1001]], &initial).unwrap();
    for k in 0..response.len() {
        let t = response.time_s(k);
        assert!((response.values[0][k] - (0.01 + 0.5 * t)).abs() < 1e-12);
        // The projection leaves rounding (~1e-18) in the elastic coordinates; ω² up to 1e9.
        assert!(
            response.values[1][k].abs() < 1e-6,
            "{}",
            response.values[1][k]
        );
        assert!(
            response.values[2][k].abs() < 1e-3,
            "{}",
            response.values[2][k]
        );
    }
    assert!(matches!(
        plan.run_from(
            &[&[0.0]],
            &InitialConditions {
                angle_rad: vec![0.0],
                velocity_rad_s: vec![]
            }
        ),
        Err(ResponseError::InitialLength { .. })
    ));
}

#[test]
fn frf_rigid_body_terms() {
    let s = two_dof();
    let modes = modal::solve(&s.model).unwrap();
    let total = s.m1 + s.m2;
    let accel = Frf::new(
        &s.model,
        &modes,
        0,
        Output::Acceleration(1),
        &uniform_damping(0.0),
    )
    .unwrap();
    assert!((accel.eval(0.0).re - 1.0 / total).abs() < 1e-12 / total);
    let angle = Frf::new(&s.model, &modes, 0, Output::Angle(1), &uniform_damping(0.0)).unwrap();
    assert!(!angle.is_finite_at_zero());
    assert!(matches!(
        angle.eval_many(&[0.0, 1.0]),
        Err(ResponseError::ZeroFrequency { .. })
    ));
    // Undamped two-DOF angle FRF by hand: −1/(M ω²) + φ1 φ2 / (ω_e² − ω²).
    let f = 7.0;
    let w2 = (2.0 * PI * f).powi(2);
    let want = -1.0 / (total * w2) + s.phi[0] * s.phi[1] / (s.omega * s.omega - w2);
    assert!((angle.eval(f).re - want).abs() < 1e-9 * want.abs());
    let spring = SpringRef::find(&s.model, 0, 1).unwrap();
    let torque = Frf::new(
        &s.model,
        &modes,
        0,
        Output::Torque(spring),
        &uniform_damping(0.0),
    )
    .unwrap();
    assert!(
        (torque.eval(0.0).re - s.m2 / total).abs() < 1e-9,
        "static torque share"
    );
}

#[test]
fn grids() {
    assert_eq!(
        parse_grid_hz("0:1:0.25").unwrap(),
        vec![0.0, 0.25, 0.5, 0.75, 1.0]
    );
    assert_eq!(parse_grid_hz("0:0.3:0.1").unwrap().len(), 4);
    for bad in ["1:0:0.1", "0:1", "0:1:0", "a:1:0.1", "-1:1:0.1"] {
        assert!(
            matches!(parse_grid_hz(bad), Err(ResponseError::BadGrid { .. })),
            "{bad}"
        );
    }
    assert!(matches!(
        parse_grid_hz("0:1e9:1e-3"),
        Err(ResponseError::BadGrid { .. })
    ));
    assert!(matches!(
        fft_grid_hz(usize::MAX, 1.0),
        Err(ResponseError::TooManySamples { .. })
    ));
    assert!(matches!(
        Shape::Step { amp: 1.0 }.samples(1e-9, 1e9),
        Err(ResponseError::TooManySamples { .. })
    ));
    let grid = fft_grid_hz(8, 0.125).unwrap();
    assert_eq!(grid, vec![0.0, 1.0, 2.0, 3.0, 4.0]);
}

#[test]
fn shapes_and_the_beco_torque() {
    assert_eq!(Shape::parse("step:2.5").unwrap(), Shape::Step { amp: 2.5 });
    assert_eq!(
        Shape::parse("halfsine:1:0.01").unwrap(),
        Shape::HalfSine {
            amp: 1.0,
            duration_s: 0.01
        }
    );
    assert!(Shape::parse("decaysine:1:68:0").is_ok());
    for bad in ["step", "ramp:1:-1", "square:1", "halfsine:1:nan", "beco:3"] {
        assert!(
            matches!(Shape::parse(bad), Err(ResponseError::BadShape { .. })),
            "{bad}"
        );
    }
    let ramp = Shape::parse("ramp:4:0.2").unwrap();
    assert_eq!(ramp.sample(0.1), 2.0);
    assert_eq!(ramp.sample(1.0), 4.0);
    let samples = Shape::parse("step:1").unwrap().samples(0.01, 0.1).unwrap();
    assert_eq!(samples.len(), 11);
    let beco = BecoTorque::default();
    assert_eq!(beco.sample(beco.onset_s - 1e-3), 0.0);
    assert!(
        beco.sample(beco.onset_s).abs() < 1e-9,
        "continuous at onset with phase 0"
    );
    assert_eq!(
        beco.sample(beco.onset_s + beco.decay_s + 0.01),
        -beco.level_in_lb
    );
    // Mid-decay: half the thrust left, times the pulsation.
    let tau = beco.decay_s / 2.0;
    let p = beco.pulsation_fraction
        * (-tau / beco.pulsation_decay_s).exp()
        * (2.0 * PI * beco.pulsation_hz * tau).sin();
    let want = beco.level_in_lb * (0.5 * (1.0 + p) - 1.0);
    assert!((beco.sample(beco.onset_s + tau) - want).abs() < 1e-9);
}

#[test]
fn csv_time_histories_and_their_errors() {
    let good = "# a comment\ntime_s,torque\n0.5,1\n0.5001,2\n0.5002,3\n";
    let history = TimeHistory::from_csv_str(good, "good.csv").unwrap();
    assert_eq!(history.start_s, 0.5);
    assert!((history.dt_s - 1e-4).abs() < 1e-15);
    assert_eq!(history.columns, vec![vec![1.0, 2.0, 3.0]]);
    let windows = "\u{feff}time_s,torque\r\n0,1\r\n0.1,2\r\n";
    assert_eq!(
        TimeHistory::from_csv_str(windows, "w.csv").unwrap().columns,
        vec![vec![1.0, 2.0]]
    );
    let cases = [
        ("", "line 1", "empty"),
        ("t,torque\n0,1\n", "line 1", "must be `time_s`"),
        ("time_s\n0\n1\n", "line 1", "no torque column"),
        (
            "time_s,a\n0,1\n0.1,2\n0.05,3\n",
            "line 4",
            "time must increase",
        ),
        (
            "time_s,a\n0,1\n0.1,2\n0.3,3\n",
            "line 4",
            "uniformly sampled",
        ),
        ("time_s,a\n0,1\n0.1,NaN\n", "line 3", "must be finite"),
        ("time_s,a\n0,1\n0.1,x\n", "line 3", "not a number"),
        ("time_s,a\n0,1\n0.1,2,3\n", "line 3", "3 field(s)"),
        ("time_s,a\n0,1\n", "line 2", "at least 2"),
    ];
    for (text, line, problem) in cases {
        let message = TimeHistory::from_csv_str(text, "bad.csv")
            .unwrap_err()
            .to_string();
        assert!(
            message.starts_with(&format!("bad.csv, {line}:")),
            "{message}"
        );
        assert!(message.contains(problem), "{message}");
    }
}

#[test]
fn bad_inputs_to_a_plan_are_errors() {
    let s = two_dof();
    let modes = modal::solve(&s.model).unwrap();
    assert!(matches!(
        TransientPlan::new(
            &s.model,
            &modes,
            s.model.damping(),
            0.0,
            &[0],
            &[Output::Angle(1)],
            Truncation::none()
        ),
        Err(ResponseError::BadTimeStep { .. })
    ));
    assert!(matches!(
        TransientPlan::new(
            &s.model,
            &modes,
            &uniform_damping(-0.1),
            1e-3,
            &[0],
            &[Output::Angle(1)],
            Truncation::none()
        ),
        Err(ResponseError::BadDamping { .. })
    ));
    let plan = TransientPlan::new(
        &s.model,
        &modes,
        s.model.damping(),
        1e-3,
        &[0],
        &[Output::Angle(1)],
        Truncation::none(),
    )
    .unwrap();
    assert!(matches!(
        plan.run(&[]),
        Err(ResponseError::InputCount { .. })
    ));
    assert!(matches!(
        plan.run(&[&[1.0, f64::NAN]]),
        Err(ResponseError::NonFiniteTorque { index: 1, .. })
    ));
    assert!(matches!(
        SpringRef::find(&ranger(), 0, 5),
        Err(ResponseError::UnknownSpring { .. })
    ));
    assert!(SpringRef::split_name("5-43").is_ok());
    assert!(SpringRef::split_name("43").is_err());
}

#[test]
fn per_mode_damping_reaches_the_frf_and_the_transient() {
    // Three inertias in a chain: two elastic modes; the spec damps mode 2 apart.
    let spec = r#"
name = "three inertias"
joints = [ { id = 1, station = 0.0, inertia = 3000.0 }, { id = 2, station = 1.0, inertia = 1000.0 },
           { id = 3, station = 2.0, inertia = 2000.0 } ]
springs = [ { between = [1, 2], k = 2.0e6 }, { between = [2, 3], k = 5.0e6 } ]
[damping]
default_zeta = 0.01
modes = [ { mode = 2, zeta = 0.2 } ]
"#;
    let model = Model::from_spec_str(spec, "three", LoadOptions::default()).unwrap();
    let modes = modal::solve(&model).unwrap();
    assert_eq!(
        modal_damping(&modes, model.damping()).unwrap(),
        vec![0.0, 0.01, 0.2]
    );
    let frf = Frf::new(&model, &modes, 0, Output::Angle(2), model.damping()).unwrap();
    let f = 30.0;
    let w = 2.0 * PI * f;
    let mut want = faer::c64::new(
        -modes.component(0, 0) * modes.component(0, 2) / (w * w),
        0.0,
    );
    for (r, zeta) in [(1, 0.01), (2, 0.2)] {
        let wr = modes.omega2[r].sqrt();
        let g = modes.component(r, 0) * modes.component(r, 2);
        want += faer::c64::new(g, 0.0) / faer::c64::new(wr * wr - w * w, 2.0 * zeta * wr * w);
    }
    assert!((frf.eval(f) - want).norm() < 1e-12 * want.norm());
    // The transient damps mode 2 at 0.2 as well: its free decay per period is e^{-2πζ/√(1-ζ²)}.
    let step = ModeStep::new(modes.omega2[2], 0.2, 1e-5);
    let period_steps = (2.0 * PI / modes.omega2[2].sqrt() / 1e-5).round() as usize;
    let (mut q, mut v) = (1.0, 0.0);
    for _ in 0..period_steps {
        (q, v) = (
            step.a[0][0] * q + step.a[0][1] * v,
            step.a[1][0] * q + step.a[1][1] * v,
        );
    }
    let (q_ref, _) = free_vibration(
        modes.omega2[2].sqrt(),
        0.2,
        1.0,
        0.0,
        period_steps as f64 * 1e-5,
    );
    assert!((q - q_ref).abs() < 1e-10, "{q} vs {q_ref}");
}
