//! The stabilization check over model orders: a pole is *stable* when the order below
//! has a pole of nearly the same frequency, damping and amplitudes (each output's
//! amplitude and, with several outputs, the shape by its MAC); stable poles are
//! gathered order by order into clusters, and only a cluster present at enough orders
//! becomes a candidate mode. Physical modes keep their place as the order grows; the
//! poles that model the noise wander from order to order.

use faer::c64;

/// What a pole of the stabilization diagram shares with the order below.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum PoleStatus {
    /// No pole of the order below within the frequency tolerance.
    New,
    /// The frequency is repeated, the damping is not.
    Frequency,
    /// Frequency and damping are repeated, the amplitudes (or the shape) are not.
    Damping,
    /// Frequency, damping and amplitudes repeated: a stable pole.
    Stable,
}

/// Tolerances of the stabilization check.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct StabilityCriteria {
    /// Largest relative change of frequency between orders.
    pub frequency_rel: f64,
    /// Largest relative change of the damping ratio between orders (of the larger of
    /// the two, at least 0.002).
    pub damping_rel: f64,
    /// Largest relative change of each output's amplitude between orders.
    pub amplitude_rel: f64,
    /// Smallest MAC of the output shapes between orders (several outputs).
    pub min_mac: f64,
    /// Fewest orders at which a cluster must be stable to become a candidate, and at
    /// least this fraction of the orders computed.
    pub min_orders: usize,
    pub min_orders_fraction: f64,
}

impl Default for StabilityCriteria {
    fn default() -> Self {
        StabilityCriteria {
            frequency_rel: 0.01,
            damping_rel: 0.1,
            amplitude_rel: 0.3,
            min_mac: 0.9,
            min_orders: 5,
            min_orders_fraction: 0.25,
        }
    }
}

/// A pole as the diagram shows it.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct StabilizationPole {
    pub order: usize,
    pub frequency_hz: f64,
    pub damping_ratio: f64,
    pub status: PoleStatus,
}

/// A pole in physical terms, with the amplitudes the realization gives it (filled in
/// by [`add_amplitudes`] where the check needs them).
#[derive(Debug, Clone)]
pub(crate) struct PhysicalPole {
    pub order: usize,
    /// The discrete pole `z = e^{s·dt}`.
    pub z: c64,
    pub frequency_hz: f64,
    pub damping_ratio: f64,
    pub amplitudes: Vec<c64>,
}

impl PhysicalPole {
    /// The discrete pole `z` of a realization of order `order` at the step `dt_s`, its
    /// amplitudes not yet known.
    pub fn of(z: c64, order: usize, dt_s: f64) -> PhysicalPole {
        let s = z.ln() / dt_s;
        let omega = s.norm();
        PhysicalPole {
            order,
            z,
            frequency_hz: omega / std::f64::consts::TAU,
            damping_ratio: -s.re / omega,
            amplitudes: Vec::new(),
        }
    }

    /// Whether its damping ratio is that of a structural mode: in `(0, max_damping)`.
    fn is_structural(&self, max_damping: f64) -> bool {
        self.damping_ratio > 0.0 && self.damping_ratio < max_damping
    }
}

/// Stable poles that belong together across orders.
#[derive(Debug, Clone)]
pub(crate) struct Cluster {
    pub poles: Vec<PhysicalPole>,
}

impl Cluster {
    fn frequency_hz(&self) -> f64 {
        median(self.poles.iter().map(|p| p.frequency_hz).collect())
    }

    pub fn median_frequency_hz(&self) -> f64 {
        self.frequency_hz()
    }

    pub fn median_damping_ratio(&self) -> f64 {
        median(self.poles.iter().map(|p| p.damping_ratio).collect())
    }

    /// Standard deviation of (frequency, damping ratio) over the cluster's orders.
    pub fn spread(&self) -> (f64, f64) {
        let n = self.poles.len() as f64;
        let std = |values: Vec<f64>| {
            let mean = values.iter().sum::<f64>() / n;
            (values.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (n - 1.0).max(1.0)).sqrt()
        };
        (
            std(self.poles.iter().map(|p| p.frequency_hz).collect()),
            std(self.poles.iter().map(|p| p.damping_ratio).collect()),
        )
    }

    /// The pole of the highest order.
    pub fn last(&self) -> &PhysicalPole {
        self.poles.last().expect("a cluster has a pole")
    }
}

fn median(mut values: Vec<f64>) -> f64 {
    values.sort_by(f64::total_cmp);
    let n = values.len();
    if n == 0 {
        return f64::NAN;
    }
    if n % 2 == 1 {
        values[n / 2]
    } else {
        0.5 * (values[n / 2 - 1] + values[n / 2])
    }
}

/// The index of the pole of the order below nearest to `pole` in frequency when it
/// repeats `pole`'s frequency and damping, or the status that says which it does not
/// repeat ([`PoleStatus::New`] or [`PoleStatus::Frequency`]).
fn repeated(
    pole: &PhysicalPole,
    below: &[PhysicalPole],
    criteria: &StabilityCriteria,
) -> Result<usize, PoleStatus> {
    let Some((index, nearest)) = below.iter().enumerate().min_by(|(_, a), (_, b)| {
        (a.frequency_hz - pole.frequency_hz)
            .abs()
            .total_cmp(&(b.frequency_hz - pole.frequency_hz).abs())
    }) else {
        return Err(PoleStatus::New);
    };
    if (nearest.frequency_hz - pole.frequency_hz).abs() > criteria.frequency_rel * pole.frequency_hz
    {
        return Err(PoleStatus::New);
    }
    let zeta_scale = pole
        .damping_ratio
        .abs()
        .max(nearest.damping_ratio.abs())
        .max(0.002);
    if (nearest.damping_ratio - pole.damping_ratio).abs() > criteria.damping_rel * zeta_scale {
        return Err(PoleStatus::Frequency);
    }
    Ok(index)
}

/// The status of `pole` against the poles of the order below.
fn status(pole: &PhysicalPole, below: &[PhysicalPole], criteria: &StabilityCriteria) -> PoleStatus {
    let nearest = match repeated(pole, below, criteria) {
        Ok(index) => &below[index],
        Err(status) => return status,
    };
    let amplitudes_agree = pole
        .amplitudes
        .iter()
        .zip(&nearest.amplitudes)
        .all(|(a, b)| {
            (a.norm() - b.norm()).abs() <= criteria.amplitude_rel * a.norm().max(b.norm())
        });
    if !amplitudes_agree || mac(&pole.amplitudes, &nearest.amplitudes) < criteria.min_mac {
        return PoleStatus::Damping;
    }
    PoleStatus::Stable
}

/// The modal assurance criterion of two complex shapes.
pub(crate) fn mac(a: &[c64], b: &[c64]) -> f64 {
    let cross: c64 = a.iter().zip(b).map(|(x, y)| x * y.conj()).sum();
    let na: f64 = a.iter().map(|x| x.norm_sqr()).sum();
    let nb: f64 = b.iter().map(|x| x.norm_sqr()).sum();
    if na == 0.0 || nb == 0.0 {
        return 0.0;
    }
    cross.norm_sqr() / (na * nb)
}

/// Fills in the amplitudes of the poles whose status depends on them, from
/// `amplitudes(index of the order, pole)`: each structural pole that repeats the
/// frequency and damping of its nearest pole of the order below, and that pole. The
/// status of every other pole is decided before the amplitudes are looked at, so theirs
/// are never computed.
pub(crate) fn add_amplitudes(
    orders: &mut [(usize, Vec<PhysicalPole>)],
    criteria: &StabilityCriteria,
    max_damping: f64,
    amplitudes: impl Fn(usize, &PhysicalPole) -> Vec<c64>,
) {
    let mut needed = Vec::new();
    for index in 1..orders.len() {
        let below = &orders[index - 1].1;
        for (p, pole) in orders[index].1.iter().enumerate() {
            if !pole.is_structural(max_damping) {
                continue;
            }
            if let Ok(nearest) = repeated(pole, below, criteria) {
                needed.extend([(index, p), (index - 1, nearest)]);
            }
        }
    }
    needed.sort_unstable();
    needed.dedup();
    for (index, p) in needed {
        let found = amplitudes(index, &orders[index].1[p]);
        orders[index].1[p].amplitudes = found;
    }
}

/// The diagram (every pole of every order, with its status) and the clusters of
/// stable poles present at enough orders, by frequency. Poles with a damping ratio
/// outside `(0, max_damping)` are shown but never stable.
pub(crate) fn stabilize(
    orders: &[(usize, Vec<PhysicalPole>)],
    criteria: &StabilityCriteria,
    max_damping: f64,
) -> (Vec<StabilizationPole>, Vec<Cluster>) {
    let mut diagram = Vec::new();
    let mut clusters: Vec<Cluster> = Vec::new();
    let empty = Vec::new();
    for (index, (order, poles)) in orders.iter().enumerate() {
        let below = if index > 0 {
            &orders[index - 1].1
        } else {
            &empty
        };
        for pole in poles {
            let status = if pole.is_structural(max_damping) {
                status(pole, below, criteria)
            } else {
                PoleStatus::New
            };
            diagram.push(StabilizationPole {
                order: *order,
                frequency_hz: pole.frequency_hz,
                damping_ratio: pole.damping_ratio,
                status,
            });
            if status == PoleStatus::Stable {
                join(&mut clusters, pole, criteria.frequency_rel);
            }
        }
    }
    let needed = criteria
        .min_orders
        .max((criteria.min_orders_fraction * orders.len() as f64).ceil() as usize);
    clusters.retain(|c| c.poles.len() >= needed);
    clusters.sort_by(|a, b| a.frequency_hz().total_cmp(&b.frequency_hz()));
    (diagram, clusters)
}

/// Puts a stable pole into the nearest cluster (by median frequency, within the
/// tolerance) that has no pole of this order yet, or starts a new one.
fn join(clusters: &mut Vec<Cluster>, pole: &PhysicalPole, frequency_rel: f64) {
    let order = pole.order;
    let target = clusters
        .iter_mut()
        .filter(|c| c.last().order != order)
        .map(|c| {
            let distance = (c.frequency_hz() - pole.frequency_hz).abs();
            (distance, c)
        })
        .filter(|(d, _)| *d <= frequency_rel * pole.frequency_hz)
        .min_by(|a, b| a.0.total_cmp(&b.0));
    let pole = pole.clone();
    match target {
        Some((_, cluster)) => cluster.poles.push(pole),
        None => clusters.push(Cluster { poles: vec![pole] }),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn pole(order: usize, f: f64, zeta: f64, amplitude: f64) -> PhysicalPole {
        PhysicalPole {
            order,
            z: c64::new(0.0, 0.0),
            frequency_hz: f,
            damping_ratio: zeta,
            amplitudes: vec![c64::new(amplitude, 0.0)],
        }
    }

    #[test]
    fn a_repeated_pole_is_stable_and_a_wandering_one_is_not() {
        let orders: Vec<(usize, Vec<PhysicalPole>)> = (1..=10)
            .map(|n| {
                let wander = 30.0 + 7.0 * (n as f64 * 1.7).sin();
                (
                    2 * n,
                    vec![
                        pole(2 * n, 12.0 + 1e-4 * n as f64, 0.02, 1.0),
                        pole(2 * n, wander, 0.05, 0.1),
                    ],
                )
            })
            .collect();
        let (diagram, clusters) = stabilize(&orders, &StabilityCriteria::default(), 0.2);
        assert_eq!(diagram.len(), 20);
        assert_eq!(clusters.len(), 1);
        assert_eq!(clusters[0].poles.len(), 9);
        assert!((clusters[0].median_frequency_hz() - 12.0005).abs() < 1e-3);
    }

    #[test]
    fn statuses_follow_the_first_criterion_broken() {
        let criteria = StabilityCriteria::default();
        let below = [pole(2, 10.0, 0.02, 1.0)];
        assert_eq!(
            status(&pole(4, 10.5, 0.02, 1.0), &below, &criteria),
            PoleStatus::New
        );
        assert_eq!(
            status(&pole(4, 10.05, 0.03, 1.0), &below, &criteria),
            PoleStatus::Frequency
        );
        assert_eq!(
            status(&pole(4, 10.05, 0.0201, 2.0), &below, &criteria),
            PoleStatus::Damping
        );
        assert_eq!(
            status(&pole(4, 10.05, 0.0201, 1.1), &below, &criteria),
            PoleStatus::Stable
        );
    }

    #[test]
    fn mac_of_shapes() {
        let a = [c64::new(1.0, 0.0), c64::new(2.0, 0.0)];
        let b = [c64::new(0.0, 2.0), c64::new(0.0, 4.0)];
        assert!((mac(&a, &b) - 1.0).abs() < 1e-12);
        let c = [c64::new(2.0, 0.0), c64::new(-1.0, 0.0)];
        assert!(mac(&a, &c) < 1e-12);
    }
}
