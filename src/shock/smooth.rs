//! Straight-line smoothing of a spectrum on log-log axes, as test specs are written.
//!
//! ## The algorithm
//!
//! With `x = log10 f` and `y = 20·log10(level)` (dB), the spec is a continuous
//! piecewise-linear `s(x)` whose breakpoints lie at grid frequencies. It must satisfy
//! `s ≥ y` at every grid point; the envelope being taken as linear in log-log between
//! grid points too, `s` then lies at or above it everywhere on the grid's span. Among such
//! lines with at most [`SmoothingOptions::max_segments`] segments, the one of least
//! excess area `∫(s − y) dx` (dB·decade, exact by the trapezoid rule since both are linear
//! between grid points) is found by dynamic programming over the breakpoints: a
//! breakpoint is a grid index `j` and a level `y_j + l·step`, `0 ≤ l·step ≤ max_lift_db`;
//! a segment between two breakpoints is allowed when the line lies at or above every
//! grid point between them. The optimum is exact over these discrete levels (within one
//! `step` of the continuous optimum); of equally good lines the one with fewest segments
//! is kept, so an envelope that is itself straight lines with breakpoints on the grid
//! comes back exactly. Work is `O(segments · N² · L)` for `N` frequencies and `L`
//! levels (see `Grid::extend`).

use super::ShockError;

/// Options of [`smooth`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SmoothingOptions {
    /// Most straight-line segments.
    pub max_segments: usize,
    /// Highest a breakpoint may lie above the envelope, dB.
    pub max_lift_db: f64,
    /// Spacing of the candidate breakpoint levels, dB.
    pub step_db: f64,
}

impl Default for SmoothingOptions {
    /// 6 segments, breakpoints up to 10 dB above the envelope in steps of 0.1 dB.
    fn default() -> Self {
        SmoothingOptions {
            max_segments: 6,
            max_lift_db: 10.0,
            step_db: 0.1,
        }
    }
}

/// Most candidate levels per breakpoint (`max_lift_db / step_db + 1`).
pub const MAX_LEVELS: usize = 1001;

/// A corner of a straight-line spec.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct Breakpoint {
    pub frequency_hz: f64,
    /// In the unit of the spectrum smoothed.
    pub level: f64,
}

/// A spec of straight lines on log-log axes: `level` is linear in `log f` between
/// breakpoints, constant in slope beyond the end ones.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct LogLogLine {
    /// At least one, by increasing frequency.
    pub breakpoints: Vec<Breakpoint>,
    /// Area between the line and the spectrum it was fitted to, dB·decade.
    pub excess_db_decade: f64,
}

impl LogLogLine {
    /// The level at `frequency_hz` (log-log interpolation; extrapolated along the end
    /// segments; a single breakpoint is a constant).
    pub fn eval(&self, frequency_hz: f64) -> f64 {
        let b = &self.breakpoints;
        if b.len() == 1 {
            return b[0].level;
        }
        let i = b
            .windows(2)
            .position(|w| frequency_hz <= w[1].frequency_hz)
            .unwrap_or(b.len() - 2);
        let (p, q) = (b[i], b[i + 1]);
        let u = (frequency_hz / p.frequency_hz).ln() / (q.frequency_hz / p.frequency_hz).ln();
        p.level * (q.level / p.level).powf(u)
    }

    /// A line through breakpoints given by hand: at least two, at increasing positive
    /// frequencies, positive finite levels.
    pub fn from_breakpoints(breakpoints: Vec<Breakpoint>) -> Result<LogLogLine, ShockError> {
        let freq: Vec<f64> = breakpoints.iter().map(|b| b.frequency_hz).collect();
        let level: Vec<f64> = breakpoints.iter().map(|b| b.level).collect();
        check_spectrum(&freq, &level)?;
        if breakpoints.len() < 2 {
            return Err(ShockError::BadBreakpoint {
                frequency_hz: freq[0],
                problem: "a spec needs at least two breakpoints".into(),
            });
        }
        Ok(LogLogLine {
            breakpoints,
            excess_db_decade: 0.0,
        })
    }

    /// The same line with its end breakpoints moved out to `fmin_hz` and `fmax_hz` along
    /// its end segments (the line is unchanged; only where it is said to end).
    pub fn extended_to(&self, fmin_hz: f64, fmax_hz: f64) -> LogLogLine {
        let mut line = self.clone();
        let (first, last) = self.band_hz();
        let end = line.breakpoints.len() - 1;
        if fmin_hz < first {
            line.breakpoints[0] = Breakpoint {
                frequency_hz: fmin_hz,
                level: self.eval(fmin_hz),
            };
        }
        if fmax_hz > last {
            line.breakpoints[end] = Breakpoint {
                frequency_hz: fmax_hz,
                level: self.eval(fmax_hz),
            };
        }
        line
    }

    /// The first and last breakpoint frequencies.
    pub fn band_hz(&self) -> (f64, f64) {
        let b = &self.breakpoints;
        (b[0].frequency_hz, b[b.len() - 1].frequency_hz)
    }

    /// Slope of each segment, dB per octave.
    pub fn slopes_db_per_octave(&self) -> Vec<f64> {
        self.breakpoints
            .windows(2)
            .map(|w| {
                20.0 * (w[1].level / w[0].level).log10()
                    / (w[1].frequency_hz / w[0].frequency_hz).log2()
            })
            .collect()
    }
}

/// The least-excess straight-line spec at or above `level` (at `frequency_hz`, increasing),
/// with at most `options.max_segments` segments (see the module docs).
pub fn smooth(
    frequency_hz: &[f64],
    level: &[f64],
    options: &SmoothingOptions,
) -> Result<LogLogLine, ShockError> {
    check(frequency_hz, level, options)?;
    let x: Vec<f64> = frequency_hz.iter().map(|f| f.log10()).collect();
    let y: Vec<f64> = level.iter().map(|v| 20.0 * v.log10()).collect();
    if x.len() == 1 {
        return Ok(LogLogLine {
            breakpoints: vec![Breakpoint {
                frequency_hz: frequency_hz[0],
                level: level[0],
            }],
            excess_db_decade: 0.0,
        });
    }
    let levels = (options.max_lift_db / options.step_db).floor() as usize + 1;
    let grid = Grid {
        x: &x,
        y: &y,
        step: options.step_db,
        levels,
        integral: prefix_integral(&x, &y),
    };
    let table = grid.solve(options.max_segments.min(x.len() - 1));
    let (segments, end_level, excess) =
        table.best_end().ok_or(ShockError::SmoothingInfeasible {
            segments: options.max_segments,
            max_lift_db: options.max_lift_db,
        })?;
    let knots = table.trace(segments, end_level);
    Ok(LogLogLine {
        breakpoints: knots
            .iter()
            .map(|&(j, l)| Breakpoint {
                frequency_hz: frequency_hz[j],
                level: 10f64.powf(grid.value(j, l) / 20.0),
            })
            .collect(),
        excess_db_decade: excess,
    })
}

/// The least-excess straight-line spec at or above `level` (at `frequency_hz`, increasing,
/// the envelope taken as linear in log-log between its points) with its breakpoints at
/// the frequencies `knots_hz` (increasing, at least two, within the envelope's span;
/// the first and last are the spec's ends). The levels are found as in [`smooth`], by
/// dynamic programming over candidate levels `envelope(f_k) + l·step` at each knot.
pub fn smooth_through(
    frequency_hz: &[f64],
    level: &[f64],
    knots_hz: &[f64],
    options: &SmoothingOptions,
) -> Result<LogLogLine, ShockError> {
    check(frequency_hz, level, options)?;
    check_knots(frequency_hz, knots_hz)?;
    let x: Vec<f64> = frequency_hz.iter().map(|f| f.log10()).collect();
    let y: Vec<f64> = level.iter().map(|v| 20.0 * v.log10()).collect();
    let kx: Vec<f64> = knots_hz.iter().map(|f| f.log10()).collect();
    let base: Vec<f64> = kx.iter().map(|&k| interpolate(&x, &y, k)).collect();
    let levels = (options.max_lift_db / options.step_db).floor() as usize + 1;
    let value = |k: usize, l: usize| base[k] + l as f64 * options.step_db;
    let m = kx.len();
    let mut cost = vec![vec![f64::INFINITY; levels]; m];
    let mut parent = vec![vec![0usize; levels]; m];
    cost[0].fill(0.0);
    for k in 0..m - 1 {
        let dx = kx[k + 1] - kx[k];
        let inside: Vec<(f64, f64)> = x
            .iter()
            .zip(&y)
            .filter(|(xj, _)| **xj > kx[k] && **xj < kx[k + 1])
            .map(|(xj, yj)| ((xj - kx[k]) / dx, *yj))
            .collect();
        for la in 0..levels {
            if cost[k][la].is_infinite() {
                continue;
            }
            let va = value(k, la);
            // The end level the segment needs to stay above the points between.
            let need = inside
                .iter()
                .map(|(t, yj)| (yj - va * (1.0 - t)) / t)
                .fold(f64::NEG_INFINITY, f64::max);
            for lb in 0..levels {
                let vb = value(k + 1, lb);
                if vb < need - 1e-9 {
                    continue;
                }
                let c = cost[k][la] + 0.5 * (va + vb) * dx;
                if c < cost[k + 1][lb] {
                    cost[k + 1][lb] = c;
                    parent[k + 1][lb] = la;
                }
            }
        }
    }
    let (end, area) = cost[m - 1]
        .iter()
        .copied()
        .enumerate()
        .min_by(|a, b| a.1.total_cmp(&b.1))
        .filter(|(_, c)| c.is_finite())
        .ok_or(ShockError::SmoothingInfeasible {
            segments: m - 1,
            max_lift_db: options.max_lift_db,
        })?;
    let mut chosen = vec![end; m];
    for k in (1..m).rev() {
        chosen[k - 1] = parent[k][chosen[k]];
    }
    Ok(LogLogLine {
        breakpoints: (0..m)
            .map(|k| Breakpoint {
                frequency_hz: knots_hz[k],
                level: 10f64.powf(value(k, chosen[k]) / 20.0),
            })
            .collect(),
        excess_db_decade: (area - integral_between(&x, &y, kx[0], kx[m - 1])).max(0.0),
    })
}

fn check_knots(frequency_hz: &[f64], knots_hz: &[f64]) -> Result<(), ShockError> {
    let (lo, hi) = (frequency_hz[0], frequency_hz[frequency_hz.len() - 1]);
    let bad = |frequency_hz: f64, problem: &str| ShockError::BadBreakpoint {
        frequency_hz,
        problem: problem.into(),
    };
    if knots_hz.len() < 2 {
        return Err(bad(
            knots_hz.first().copied().unwrap_or(f64::NAN),
            "a spec needs at least two breakpoints",
        ));
    }
    for (i, &f) in knots_hz.iter().enumerate() {
        if !(f.is_finite() && f >= lo * (1.0 - 1e-9) && f <= hi * (1.0 + 1e-9)) {
            return Err(bad(
                f,
                &format!("outside the envelope's frequencies, {lo} to {hi} Hz"),
            ));
        }
        if i > 0 && f <= knots_hz[i - 1] {
            return Err(bad(f, "breakpoints must increase"));
        }
    }
    Ok(())
}

/// `y` at `x0`, linear between the points (and along the end segments beyond them).
fn interpolate(x: &[f64], y: &[f64], x0: f64) -> f64 {
    if x.len() == 1 {
        return y[0];
    }
    let i = x.windows(2).position(|w| x0 <= w[1]).unwrap_or(x.len() - 2);
    y[i] + (y[i + 1] - y[i]) * (x0 - x[i]) / (x[i + 1] - x[i])
}

/// `∫ y dx` from `a` to `b` (within the points), `y` linear between them.
fn integral_between(x: &[f64], y: &[f64], a: f64, b: f64) -> f64 {
    let mut points: Vec<(f64, f64)> = vec![(a, interpolate(x, y, a))];
    points.extend(
        x.iter()
            .zip(y)
            .filter(|(xj, _)| **xj > a && **xj < b)
            .map(|(xj, yj)| (*xj, *yj)),
    );
    points.push((b, interpolate(x, y, b)));
    points
        .windows(2)
        .map(|w| 0.5 * (w[0].1 + w[1].1) * (w[1].0 - w[0].0))
        .sum()
}

/// The spectrum's points within `[fmin_hz, fmax_hz]`, with points at `fmin_hz` and
/// `fmax_hz` themselves (log-log interpolated) where they fall between points; `None`
/// when the band does not overlap the spectrum.
pub fn band_of(
    frequency_hz: &[f64],
    level: &[f64],
    fmin_hz: f64,
    fmax_hz: f64,
) -> Option<(Vec<f64>, Vec<f64>)> {
    let (lo, hi) = (
        fmin_hz.max(frequency_hz[0]),
        fmax_hz.min(frequency_hz[frequency_hz.len() - 1]),
    );
    if !(lo < hi || (lo == hi && frequency_hz.len() == 1)) {
        return None;
    }
    let x: Vec<f64> = frequency_hz.iter().map(|f| f.log10()).collect();
    let y: Vec<f64> = level.iter().map(|v| v.log10()).collect();
    let at = |f: f64| 10f64.powf(interpolate(&x, &y, f.log10()));
    let close = |a: f64, b: f64| (a / b - 1.0).abs() <= 1e-9;
    let mut f_out = Vec::new();
    let mut l_out = Vec::new();
    if !frequency_hz.iter().any(|&f| close(f, lo)) {
        f_out.push(lo);
        l_out.push(at(lo));
    }
    for (&f, &l) in frequency_hz.iter().zip(level) {
        if f >= lo * (1.0 - 1e-9) && f <= hi * (1.0 + 1e-9) {
            f_out.push(f);
            l_out.push(l);
        }
    }
    if !frequency_hz.iter().any(|&f| close(f, hi)) {
        f_out.push(hi);
        l_out.push(at(hi));
    }
    Some((f_out, l_out))
}

/// A spectrum to smooth or synthesize: increasing positive frequencies, one finite
/// positive level each.
pub(crate) fn check_spectrum(frequency_hz: &[f64], level: &[f64]) -> Result<(), ShockError> {
    if frequency_hz.is_empty() {
        return Err(ShockError::NoFrequencies);
    }
    if level.len() != frequency_hz.len() {
        return Err(ShockError::FlightLength {
            flight: 0,
            len: level.len(),
            expected: frequency_hz.len(),
        });
    }
    if let Some(&bad) = frequency_hz.iter().find(|f| !(f.is_finite() && **f > 0.0)) {
        return Err(ShockError::BadFrequency { frequency_hz: bad });
    }
    if let Some(i) = frequency_hz.windows(2).position(|w| w[1] <= w[0]) {
        return Err(ShockError::UnsortedFrequencies {
            index: i + 1,
            frequency_hz: frequency_hz[i + 1],
        });
    }
    if let Some((index, &value)) = level
        .iter()
        .enumerate()
        .find(|(_, v)| !(v.is_finite() && **v > 0.0))
    {
        return Err(ShockError::BadFlightLevel {
            flight: 0,
            index,
            value,
        });
    }
    Ok(())
}

fn check(
    frequency_hz: &[f64],
    level: &[f64],
    options: &SmoothingOptions,
) -> Result<(), ShockError> {
    check_spectrum(frequency_hz, level)?;
    options.check()
}

impl SmoothingOptions {
    /// At least one segment, a positive step, and at most [`MAX_LEVELS`] lift levels.
    pub fn check(&self) -> Result<(), ShockError> {
        let levels = self.max_lift_db / self.step_db;
        let levels_ok = self.step_db > 0.0
            && self.max_lift_db >= 0.0
            && levels.is_finite()
            && levels < MAX_LEVELS as f64;
        if self.max_segments == 0 || !levels_ok {
            return Err(ShockError::BadSmoothing {
                max_segments: self.max_segments,
                max_lift_db: self.max_lift_db,
                step_db: self.step_db,
            });
        }
        Ok(())
    }
}

/// `integral[j] = ∫_{x_0}^{x_j} y dx` (trapezoids).
fn prefix_integral(x: &[f64], y: &[f64]) -> Vec<f64> {
    let mut integral = vec![0.0; x.len()];
    for j in 1..x.len() {
        integral[j] = integral[j - 1] + 0.5 * (y[j - 1] + y[j]) * (x[j] - x[j - 1]);
    }
    integral
}

/// The envelope and the candidate breakpoint levels.
struct Grid<'a> {
    x: &'a [f64],
    y: &'a [f64],
    step: f64,
    levels: usize,
    integral: Vec<f64>,
}

/// Least excess to reach each breakpoint with each number of segments, and the
/// breakpoint before it.
struct Table {
    points: usize,
    levels: usize,
    /// `cost[s][j·levels + l]`, `s` segments.
    cost: Vec<Vec<f64>>,
    parent: Vec<Vec<(u32, u32)>>,
}

impl Grid<'_> {
    fn value(&self, j: usize, l: usize) -> f64 {
        self.y[j] + l as f64 * self.step
    }

    fn solve(&self, max_segments: usize) -> Table {
        let (n, levels) = (self.x.len(), self.levels);
        let mut table = Table {
            points: n,
            levels,
            cost: vec![vec![f64::INFINITY; n * levels]; max_segments + 1],
            parent: vec![vec![(0, 0); n * levels]; max_segments + 1],
        };
        table.cost[0][..levels].fill(0.0);
        for s in 1..=max_segments {
            for a in 0..n - 1 {
                self.extend(&mut table, s, a);
            }
        }
        table
    }

    /// Every segment from a breakpoint at `a` reached with `s − 1` segments. For an end
    /// `b`, `need[la]` is the lowest end level a line from level `la` at `a` may have and
    /// stay above the grid points between; it decreases as `la` rises, so the breakpoints
    /// at `a` that can reach level `lb` at `b` are those from some `la*(lb)` up, `la*`
    /// falling as `lb` rises: one sweep with a suffix minimum over `la` per `(a, b)`.
    fn extend(&self, table: &mut Table, s: usize, a: usize) {
        let (x, levels) = (self.x, self.levels);
        let start = &table.cost[s - 1][a * levels..(a + 1) * levels];
        if start.iter().all(|c| c.is_infinite()) {
            return;
        }
        let start = start.to_vec();
        let mut min_slope = vec![f64::NEG_INFINITY; levels];
        let mut best = vec![(f64::INFINITY, 0usize); levels + 1];
        for b in a + 1..x.len() {
            let dx = x[b] - x[a];
            let envelope = self.integral[b] - self.integral[a];
            for la in (0..levels).rev() {
                let here = start[la] + 0.5 * self.value(a, la) * dx;
                best[la] = if here < best[la + 1].0 {
                    (here, la)
                } else {
                    best[la + 1]
                };
            }
            let need = |la: usize| self.value(a, la) + min_slope[la] * dx;
            let mut la_star = levels;
            for lb in 0..levels {
                let vb = self.value(b, lb);
                while la_star > 0 && need(la_star - 1) <= vb + 1e-9 {
                    la_star -= 1;
                }
                let (cost, la) = best[la_star];
                let cost = cost + 0.5 * vb * dx - envelope;
                let slot = b * levels + lb;
                if cost < table.cost[s][slot] {
                    table.cost[s][slot] = cost;
                    table.parent[s][slot] = (a as u32, la as u32);
                }
            }
            for (la, slope) in min_slope.iter_mut().enumerate() {
                *slope = slope.max((self.y[b] - self.value(a, la)) / dx);
            }
        }
    }
}

impl Table {
    /// `(segments, level, excess)` of the best line to the last point: the fewest
    /// segments among those within a rounding tolerance of the least excess.
    fn best_end(&self) -> Option<(usize, usize, f64)> {
        let last = (self.points - 1) * self.levels;
        let best_of = |s: usize| {
            (0..self.levels)
                .map(|l| (l, self.cost[s][last + l]))
                .min_by(|a, b| a.1.total_cmp(&b.1))
                .filter(|(_, c)| c.is_finite())
        };
        let least = (1..self.cost.len())
            .filter_map(best_of)
            .map(|(_, c)| c)
            .fold(f64::INFINITY, f64::min);
        if !least.is_finite() {
            return None;
        }
        let tolerance = 1e-9 * (1.0 + least.abs());
        (1..self.cost.len()).find_map(|s| {
            best_of(s)
                .filter(|(_, c)| *c <= least + tolerance)
                .map(|(l, c)| (s, l, c.max(0.0)))
        })
    }

    /// The breakpoints `(index, level)` of the line ending at `(last, level)`.
    fn trace(&self, segments: usize, level: usize) -> Vec<(usize, usize)> {
        let mut knots = vec![(self.points - 1, level)];
        for s in (1..=segments).rev() {
            let (j, l) = knots[knots.len() - 1];
            let (a, la) = self.parent[s][j * self.levels + l];
            knots.push((a as usize, la as usize));
        }
        knots.reverse();
        knots
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_flat_spectrum_is_one_segment() {
        let f = [10.0, 20.0, 40.0, 80.0];
        let line = smooth(&f, &[2.0; 4], &SmoothingOptions::default()).unwrap();
        assert_eq!(line.breakpoints.len(), 2);
        assert!((line.eval(30.0) - 2.0).abs() < 1e-12);
        assert!(line.excess_db_decade < 1e-9);
    }

    /// Least excess by brute force: every segment between every pair of breakpoint
    /// candidates, checked point by point.
    #[allow(clippy::needless_range_loop)] // indices are the breakpoints
    fn brute_force(x: &[f64], y: &[f64], step: f64, levels: usize, segments: usize) -> f64 {
        let v = |j: usize, l: usize| y[j] + l as f64 * step;
        let integral = prefix_integral(x, y);
        let mut cost = vec![vec![f64::INFINITY; levels]; x.len()];
        cost[0].fill(0.0);
        let mut best = f64::INFINITY;
        for _ in 0..segments {
            let mut next = vec![vec![f64::INFINITY; levels]; x.len()];
            for a in 0..x.len() {
                for b in a + 1..x.len() {
                    for la in 0..levels {
                        for lb in 0..levels {
                            let (va, vb) = (v(a, la), v(b, lb));
                            let above = (a + 1..b).all(|i| {
                                va + (vb - va) * (x[i] - x[a]) / (x[b] - x[a]) >= y[i] - 1e-9
                            });
                            let area =
                                0.5 * (va + vb) * (x[b] - x[a]) - (integral[b] - integral[a]);
                            if above {
                                next[b][lb] = next[b][lb].min(cost[a][la] + area);
                            }
                        }
                    }
                }
            }
            cost = next;
            best = cost[x.len() - 1].iter().copied().fold(best, f64::min);
        }
        best
    }

    #[test]
    fn the_sweep_finds_the_brute_force_optimum() {
        let f: Vec<f64> = (0..12).map(|k| 10.0 * 1.3f64.powi(k)).collect();
        let level: Vec<f64> = (0..12)
            .map(|k| 1.0 + 0.8 * (k as f64 * 1.7).sin().abs() + 0.1 * k as f64)
            .collect();
        for segments in [1, 2, 3, 5] {
            let options = SmoothingOptions {
                max_segments: segments,
                max_lift_db: 6.0,
                step_db: 0.5,
            };
            let x: Vec<f64> = f.iter().map(|v| v.log10()).collect();
            let y: Vec<f64> = level.iter().map(|v| 20.0 * v.log10()).collect();
            let want = brute_force(&x, &y, 0.5, 13, segments);
            match smooth(&f, &level, &options) {
                Ok(line) => assert!(
                    (line.excess_db_decade - want).abs() < 1e-9,
                    "{segments}: {} against {want}",
                    line.excess_db_decade
                ),
                Err(e) => assert!(want.is_infinite(), "{segments}: {e}"),
            }
        }
    }

    #[test]
    fn bad_grids_are_refused() {
        let o = SmoothingOptions::default();
        assert!(matches!(
            smooth(&[10.0, 5.0], &[1.0, 1.0], &o),
            Err(ShockError::UnsortedFrequencies { index: 1, .. })
        ));
        assert!(matches!(
            smooth(&[10.0, 20.0], &[1.0, 0.0], &o),
            Err(ShockError::BadFlightLevel { index: 1, .. })
        ));
        let none = SmoothingOptions {
            max_segments: 0,
            ..o
        };
        assert!(matches!(
            smooth(&[10.0, 20.0], &[1.0, 1.0], &none),
            Err(ShockError::BadSmoothing { .. })
        ));
    }
}
