//! The ramp-invariant SDOF filter bank and the closed-form residual peaks.

use super::Peaks;
use crate::response::ModeStep;
use rayon::prelude::*;
use std::f64::consts::PI;

/// Frequencies updated together per sample (one block of structure-of-arrays state).
const LANES: usize = 16;

/// The filter of one natural frequency: `[z, ż]_{k+1} = Φ [z, ż]_k + g₀ u_k + g₁ u_{k+1}`,
/// and the free-vibration constants of its residual.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
struct Sdof {
    phi: [[f64; 2]; 2],
    g0: [f64; 2],
    g1: [f64; 2],
    /// `ω²`, rad²/s².
    omega2: f64,
    /// `2ζω`, 1/s.
    two_sigma: f64,
    /// Decay rate `ζω`, 1/s, and damped frequency `ω√(1−ζ²)`, rad/s.
    sigma: f64,
    omega_d: f64,
}

impl Sdof {
    /// The exact first-order-hold discretization of `z̈ + 2ζωż + ω²z = −u` over `dt_s`:
    /// the modal propagator [`ModeStep`] with the forcing `f = −u`.
    fn new(frequency_hz: f64, dt_s: f64, zeta: f64) -> Sdof {
        let omega = 2.0 * PI * frequency_hz;
        let sigma = zeta * omega;
        let step = ModeStep::new(omega * omega, zeta, dt_s);
        Sdof {
            phi: step.a,
            g0: step.b0.map(|b| -b),
            g1: step.b1.map(|b| -b),
            omega2: omega * omega,
            two_sigma: 2.0 * sigma,
            sigma,
            omega_d: omega * (1.0 - zeta * zeta).sqrt(),
        }
    }

    /// Absolute acceleration `ẍ = −(2ζωż + ω²z)` of the state.
    fn absacc(&self, z: f64, v: f64) -> f64 {
        -(self.omega2 * z + self.two_sigma * v)
    }
}

/// Coefficients of `LANES` frequencies, structure-of-arrays (unused lanes are zero and
/// stay at rest).
#[derive(Debug, Clone, Default)]
struct Block {
    p00: [f64; LANES],
    p01: [f64; LANES],
    p10: [f64; LANES],
    p11: [f64; LANES],
    a0: [f64; LANES],
    a1: [f64; LANES],
    b0: [f64; LANES],
    b1: [f64; LANES],
    /// `−ω²` and `−2ζω`: `ẍ = −ω²z − 2ζωż`.
    neg_omega2: [f64; LANES],
    neg_two_sigma: [f64; LANES],
}

impl Block {
    fn new(sdofs: &[Sdof]) -> Block {
        let mut block = Block::default();
        for (j, s) in sdofs.iter().enumerate() {
            block.p00[j] = s.phi[0][0];
            block.p01[j] = s.phi[0][1];
            block.p10[j] = s.phi[1][0];
            block.p11[j] = s.phi[1][1];
            block.a0[j] = s.g0[0];
            block.a1[j] = s.g1[0];
            block.b0[j] = s.g0[1];
            block.b1[j] = s.g1[1];
            block.neg_omega2[j] = -s.omega2;
            block.neg_two_sigma[j] = -s.two_sigma;
        }
        block
    }
}

/// The state and primary extremes of a block after a run.
#[derive(Debug, Clone, Copy, Default)]
struct BlockRun {
    z: [f64; LANES],
    v: [f64; LANES],
    z_max: [f64; LANES],
    z_min: [f64; LANES],
    acc_max: [f64; LANES],
    acc_min: [f64; LANES],
}

/// The larger of `a` and `b` as a plain compare-select (vectorizes to one max
/// instruction; the inputs are finite).
#[inline(always)]
fn larger(a: f64, b: f64) -> f64 {
    if a > b {
        a
    } else {
        b
    }
}

#[inline(always)]
fn smaller(a: f64, b: f64) -> f64 {
    if a < b {
        a
    } else {
        b
    }
}

/// The recursion of one block over the whole signal, from rest. Every sample updates
/// all `LANES` states in a loop the compiler vectorizes. The products are fused
/// (`mul_add`, one FMA instruction under [`pulp`]'s dispatch on CPUs that have it), and
/// the input terms are summed apart from the state so that the chain carried from sample
/// to sample is two FMAs long.
#[inline(always)]
fn run_block(c: &Block, u: &[f64]) -> BlockRun {
    let mut r = BlockRun::default();
    for pair in u.windows(2) {
        let (u0, u1) = (pair[0], pair[1]);
        for j in 0..LANES {
            let z_in = c.a0[j].mul_add(u0, c.a1[j] * u1);
            let v_in = c.b0[j].mul_add(u0, c.b1[j] * u1);
            let z = c.p00[j].mul_add(r.z[j], c.p01[j].mul_add(r.v[j], z_in));
            let v = c.p10[j].mul_add(r.z[j], c.p11[j].mul_add(r.v[j], v_in));
            let acc = c.neg_omega2[j].mul_add(z, c.neg_two_sigma[j] * v);
            r.z[j] = z;
            r.v[j] = v;
            r.z_max[j] = larger(z, r.z_max[j]);
            r.z_min[j] = smaller(z, r.z_min[j]);
            r.acc_max[j] = larger(acc, r.acc_max[j]);
            r.acc_min[j] = smaller(acc, r.acc_min[j]);
        }
    }
    r
}

/// [`run_block`] compiled for the widest SIMD the CPU has: AVX-512 when present (pulp,
/// as faer uses it, stops at AVX2 unless its `x86-v4` feature is on), else pulp's
/// dispatch (AVX2 and FMA, or plain SSE2).
fn run_block_widest(block: &Block, u: &[f64]) -> BlockRun {
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx512f") && std::arch::is_x86_feature_detected!("fma")
    {
        // SAFETY: the CPU has just been found to support both features.
        return unsafe { run_block_avx512(block, u) };
    }
    pulp::Arch::new().dispatch(|| run_block(block, u))
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f,fma")]
fn run_block_avx512(block: &Block, u: &[f64]) -> BlockRun {
    run_block(block, u)
}

/// Primary and residual extremes of relative displacement and absolute acceleration.
#[derive(Debug, Clone, Default)]
pub(super) struct RawSpectra {
    pub absacc_primary: Peaks,
    pub absacc_residual: Peaks,
    pub reldisp_primary: Peaks,
    pub reldisp_residual: Peaks,
}

/// The filters of a set of frequencies, in blocks.
#[derive(Debug, Clone)]
pub(super) struct Bank {
    sdofs: Vec<Sdof>,
    blocks: Vec<Block>,
}

impl Bank {
    pub fn new(frequency_hz: &[f64], dt_s: f64, zeta: f64) -> Bank {
        let sdofs: Vec<Sdof> = frequency_hz
            .iter()
            .map(|&f| Sdof::new(f, dt_s, zeta))
            .collect();
        let blocks = sdofs.chunks(LANES).map(Block::new).collect();
        Bank { sdofs, blocks }
    }

    /// Runs every block on `u` (blocks in parallel, each with the widest SIMD the CPU
    /// has) and gathers the extremes per frequency.
    pub fn run(&self, u: &[f64]) -> RawSpectra {
        let runs: Vec<BlockRun> = self
            .blocks
            .par_iter()
            .map(|block| run_block_widest(block, u))
            .collect();
        let mut out = RawSpectra::default();
        for (i, sdof) in self.sdofs.iter().enumerate() {
            let r = &runs[i / LANES];
            let j = i % LANES;
            let (z, v) = (r.z[j], r.v[j]);
            push(&mut out.reldisp_primary, r.z_max[j], r.z_min[j]);
            push(&mut out.absacc_primary, r.acc_max[j], r.acc_min[j]);
            // Free vibration: z̈ = −ω²z − 2ζωż, so ẍ's derivative is −ω²ż − 2ζω·ẍ.
            let acc = sdof.absacc(z, v);
            let acc_rate = -sdof.omega2 * v - sdof.two_sigma * acc;
            let (hi, lo) = free_extremes(z, v, sdof.sigma, sdof.omega_d);
            push(&mut out.reldisp_residual, hi, lo);
            let (hi, lo) = free_extremes(acc, acc_rate, sdof.sigma, sdof.omega_d);
            push(&mut out.absacc_residual, hi, lo);
        }
        out
    }
}

/// Appends a largest value and a smallest value as positive and negative peaks.
fn push(peaks: &mut Peaks, largest: f64, smallest: f64) {
    peaks.positive.push(largest.max(0.0));
    peaks.negative.push((-smallest).max(0.0));
}

/// The largest and smallest values over `t ≥ 0` of the damped free vibration
/// `x(t) = e^{−σt}(x₀ cos ω_d t + c sin ω_d t)`, `c = (ẋ₀ + σx₀)/ω_d`, from `x(0) = x₀`,
/// `ẋ(0) = ẋ₀`.
///
/// Writing `x = R e^{−σt} cos(θ)`, `θ = ω_d t − φ`, the extremes are where
/// `tan θ = −σ/ω_d`, `θ = −β + nπ` (`β = atan(σ/ω_d)`), with value
/// `(−1)ⁿ R cos β e^{−σt}`: maxima for even `n`, minima for odd. Later peaks are smaller,
/// so the first of each kind at `t ≥ 0`, together with `x₀`, gives the extremes.
pub(super) fn free_extremes(x0: f64, rate0: f64, sigma: f64, omega_d: f64) -> (f64, f64) {
    let c = (rate0 + sigma * x0) / omega_d;
    let amplitude = x0.hypot(c);
    if amplitude == 0.0 {
        return (0.0, 0.0);
    }
    let phase = c.atan2(x0);
    let beta = (sigma / omega_d).atan();
    let first = ((beta - phase) / PI).ceil();
    let peak = |n: f64| {
        let t = (-beta + n * PI + phase) / omega_d;
        let sign = if n.rem_euclid(2.0) == 0.0 { 1.0 } else { -1.0 };
        sign * amplitude * beta.cos() * (-sigma * t.max(0.0)).exp()
    };
    let (a, b) = (peak(first), peak(first + 1.0));
    let (maximum, minimum) = if a > b { (a, b) } else { (b, a) };
    (maximum.max(x0), minimum.min(x0))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn free_extremes_match_a_dense_evaluation() {
        let (sigma, omega_d) = (3.0, 40.0);
        for &(x0, rate0) in &[
            (1.0, 0.0),
            (0.0, 1.0),
            (-0.3, 25.0),
            (2.0, -90.0),
            (0.0, -5.0),
        ] {
            let c = (rate0 + sigma * x0) / omega_d;
            let x =
                |t: f64| (-sigma * t).exp() * (x0 * (omega_d * t).cos() + c * (omega_d * t).sin());
            let (mut hi, mut lo) = (f64::MIN, f64::MAX);
            for k in 0..200_000 {
                let v = x(k as f64 * 1e-6);
                hi = hi.max(v);
                lo = lo.min(v);
            }
            let (max, min) = free_extremes(x0, rate0, sigma, omega_d);
            assert!((max - hi).abs() < 1e-8, "{x0} {rate0}: {max} vs {hi}");
            assert!((min - lo).abs() < 1e-8, "{x0} {rate0}: {min} vs {lo}");
        }
    }

    #[test]
    fn coefficients_of_an_undamped_step() {
        // For a constant input the recursion must reproduce the exact step response
        // z = −(1 − cos ωt)/ω² at every sample.
        let (f, dt) = (7.0, 1e-3);
        let s = Sdof::new(f, dt, 0.0);
        let w = 2.0 * PI * f;
        let (mut z, mut v) = (0.0, 0.0);
        for k in 1..=500 {
            let zn = s.phi[0][0] * z + s.phi[0][1] * v + s.g0[0] + s.g1[0];
            v = s.phi[1][0] * z + s.phi[1][1] * v + s.g0[1] + s.g1[1];
            z = zn;
            let t = k as f64 * dt;
            assert!((z + (1.0 - (w * t).cos()) / (w * w)).abs() < 1e-14);
        }
    }
}
