//! Raised-cosine ramps and windows: the one place a record is faded in, rolled off or
//! tapered (the recovery's end treatments, the Tukey window, the tests' band-limited
//! extensions).

use std::f64::consts::PI;

/// The raised-cosine rise `0.5·(1 − cos πu)`: 0 at `u = 0`, 1 at `u = 1` (clamped
/// outside), with zero slope at both ends.
pub fn rise(u: f64) -> f64 {
    0.5 * (1.0 - (PI * u.clamp(0.0, 1.0)).cos())
}

/// The raised-cosine fall `0.5·(1 + cos πu)` = `1 − rise(u)`: 1 at `u = 0`, 0 at `u = 1`.
pub fn fall(u: f64) -> f64 {
    0.5 * (1.0 + (PI * u.clamp(0.0, 1.0)).cos())
}

/// Fades `x` in over its first `len` samples: sample `n < len` is scaled by
/// `rise(n / len)` (the first is 0).
pub fn fade_in(x: &mut [f64], len: usize) {
    for (n, v) in x.iter_mut().enumerate().take(len) {
        *v *= rise(n as f64 / len as f64);
    }
}

/// Rolls `x` off between samples `from` and `to`: samples before `from` are kept,
/// sample `j` in `from..to` is scaled by `fall((j − from) / (to − from))`, those from
/// `to` on are zero.
pub fn roll_off(x: &mut [f64], from: usize, to: usize) {
    for (j, v) in x.iter_mut().enumerate().skip(from) {
        *v = if j >= to {
            0.0
        } else {
            *v * fall((j - from) as f64 / (to - from) as f64)
        };
    }
}

/// A Tukey (tapered cosine) window: flat, with raised-cosine tapers over `fraction / 2`
/// of the length at each end (`fraction` 0 is rectangular, 1 is Hann).
pub fn tukey(len: usize, fraction: f64) -> Vec<f64> {
    let fraction = fraction.clamp(0.0, 1.0);
    let taper = ((fraction * (len.saturating_sub(1)) as f64) / 2.0).floor() as usize;
    (0..len)
        .map(|n| {
            let from_edge = n.min(len - 1 - n);
            if taper == 0 || from_edge >= taper {
                1.0
            } else {
                rise(from_edge as f64 / taper as f64)
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tukey_window() {
        let w = tukey(11, 0.4);
        assert_eq!(w[0], 0.0);
        assert_eq!(w[5], 1.0);
        assert!((w[1] - w[9]).abs() < 1e-15);
        assert!(tukey(8, 0.0).iter().all(|&v| v == 1.0));
        // Oracle: the Hann window 0.5(1 − cos 2πn/(N−1)) at fraction 1.
        let hann = tukey(9, 1.0);
        for (n, v) in hann.iter().enumerate() {
            let want = 0.5 * (1.0 - (2.0 * PI * n as f64 / 8.0).cos());
            assert!((v - want).abs() < 1e-15, "{n}: {v} vs {want}");
        }
    }

    #[test]
    fn ramps_are_complementary_and_bounded() {
        for k in 0..=20 {
            let u = k as f64 / 20.0;
            assert!((rise(u) + fall(u) - 1.0).abs() < 1e-15);
            assert!((rise(u) - fall(1.0 - u)).abs() < 1e-15);
        }
        assert_eq!((rise(-1.0), rise(2.0)), (0.0, 1.0));
        let mut x = vec![2.0; 10];
        fade_in(&mut x, 4);
        assert_eq!(x[0], 0.0);
        assert!((x[2] - 1.0).abs() < 1e-15 && x[4] == 2.0);
        roll_off(&mut x, 6, 8);
        assert_eq!((x[5], x[6], x[8], x[9]), (2.0, 2.0, 0.0, 0.0));
        assert!((x[7] - 1.0).abs() < 1e-15);
    }
}
