//! The exact first-order-hold propagator of one damped oscillator, shared by the modal
//! transient ([`super::TransientPlan`]) and the SRS filters ([`crate::shock::SrsPlan`]).
//!
//! `q̈ + 2ζω q̇ + ω² q = f(t)` with `f` linear between samples: the state `[q, q̇]` is
//! propagated exactly over a step by `x_{k+1} = A x_k + b0 f_k + b1 f_{k+1}`. The
//! coefficients come from the exponential of the 4×4 matrix of the system augmented with
//! the forcing and its increment, computed by scaling and squaring of a balanced matrix:
//! one formulation, exact for the rigid-body mode (ω = 0) and for under-, critically and
//! over-damped modes alike, and free of the cancellation that closed forms of the load
//! terms suffer when ω·dt is small.

/// Exact one-step propagator of `q̈ + 2ζω q̇ + ω² q = f(t)` for `f` linear over the step:
/// `[q, q̇]_{k+1} = a · [q, q̇]_k + b0 · f_k + b1 · f_{k+1}`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ModeStep {
    pub a: [[f64; 2]; 2],
    pub b0: [f64; 2],
    pub b1: [f64; 2],
}

impl ModeStep {
    /// The propagator over `dt_s` of a mode with `omega2` = ω² (rad²/s², 0 for a
    /// rigid-body mode) and damping ratio `zeta`.
    pub fn new(omega2: f64, zeta: f64, dt_s: f64) -> ModeStep {
        let h = dt_s;
        let two_zeta_omega_h = 2.0 * zeta * omega2.sqrt() * h;
        // State z = [q/h, q̇, f·h, Δf·h] with Δf = f_{k+1} − f_k: z' h = X z, balanced so
        // that every entry is O(1) for ω·h ≲ 1.
        let x = [
            [0.0, 1.0, 0.0, 0.0],
            [-omega2 * h * h, -two_zeta_omega_h, 1.0, 0.0],
            [0.0, 0.0, 0.0, 1.0],
            [0.0; 4],
        ];
        let e = expm4(x);
        // Back to z = [q, q̇, f, Δf]: E_ij · D_j / D_i with D = diag(1/h, 1, h, h).
        let d = [1.0 / h, 1.0, h, h];
        let p = |i: usize, j: usize| e[i][j] * d[j] / d[i];
        ModeStep {
            a: [[p(0, 0), p(0, 1)], [p(1, 0), p(1, 1)]],
            b0: [p(0, 2) - p(0, 3), p(1, 2) - p(1, 3)],
            b1: [p(0, 3), p(1, 3)],
        }
    }

    /// The state `[q, q̇]` one step on, the force `f0` at its start and `f1` at its end.
    pub fn advance(&self, state: [f64; 2], f0: f64, f1: f64) -> [f64; 2] {
        [
            self.a[0][0] * state[0] + self.a[0][1] * state[1] + self.b0[0] * f0 + self.b1[0] * f1,
            self.a[1][0] * state[0] + self.a[1][1] * state[1] + self.b0[1] * f0 + self.b1[1] * f1,
        ]
    }
}

/// `exp(x)` of a 4×4 matrix by scaling and squaring of a Taylor series.
fn expm4(x: [[f64; 4]; 4]) -> [[f64; 4]; 4] {
    let norm = x
        .iter()
        .map(|row| row.iter().map(|v| v.abs()).sum::<f64>())
        .fold(0.0, f64::max);
    let squarings = if norm > 0.25 {
        (norm / 0.25).log2().ceil() as i32
    } else {
        0
    };
    let scale = 0.5f64.powi(squarings);
    let scaled = x.map(|row| row.map(|v| v * scale));
    let mut sum = identity4();
    let mut term = identity4();
    // ‖scaled‖ ≤ 0.25: the 16th term is below 1e-27 of the first.
    for j in 1..=16 {
        term = mul4(&term, &scaled).map(|row| row.map(|v| v / j as f64));
        sum = add4(&sum, &term);
    }
    for _ in 0..squarings {
        sum = mul4(&sum, &sum);
    }
    sum
}

fn identity4() -> [[f64; 4]; 4] {
    let mut m = [[0.0; 4]; 4];
    for (i, row) in m.iter_mut().enumerate() {
        row[i] = 1.0;
    }
    m
}

fn mul4(a: &[[f64; 4]; 4], b: &[[f64; 4]; 4]) -> [[f64; 4]; 4] {
    let mut c = [[0.0; 4]; 4];
    for i in 0..4 {
        for j in 0..4 {
            c[i][j] = (0..4).map(|k| a[i][k] * b[k][j]).sum();
        }
    }
    c
}

fn add4(a: &[[f64; 4]; 4], b: &[[f64; 4]; 4]) -> [[f64; 4]; 4] {
    let mut c = *a;
    for (row, brow) in c.iter_mut().zip(b) {
        for (v, w) in row.iter_mut().zip(brow) {
            *v += w;
        }
    }
    c
}
