//! Mode tracking: which mode of a changed model is which mode of the model it came
//! from, by mass-weighted shape overlap rather than by order (a change of stiffness
//! can make two modes swap places in frequency).
//!
//! Two kinds of near-coincidence behave differently. Modes that barely couple (two
//! branches on a heavy base) *cross*: each keeps its shape and they swap order, and
//! the overlap follows each. Modes that couple *veer*: their frequencies approach and
//! part without crossing while their shapes mix and exchange. There the overlap of each
//! old mode is shared between the new ones, and following it would pair a mode with
//! the other branch of the veering; such a group keeps its frequency order instead.

use faer::Mat;

/// An overlap above this between an old mode and another old mode's new partner means
/// the two shapes mix (a veering).
pub const MIXED: f64 = 0.3;

/// Pairs the columns of `previous` (mode shapes of the model before a change, one
/// column per tracked mode) with columns of `current` (the changed model's shapes,
/// `mass` its mass matrix): `result[i]` is the column of `current` that mode `i`
/// became, with its overlap `|φ_prevᵀ M φ_cur|` (1 for an unchanged mass-normalized
/// shape). Pairs are taken greedily from the largest overlap down, so each column is
/// used once; modes whose shapes mix (an overlap above [`MIXED`] with another mode's
/// partner: a veering) keep their frequency order among themselves. `candidates`
/// limits the columns of `current` considered.
pub fn track(
    previous: &Mat<f64>,
    current: &Mat<f64>,
    mass: &Mat<f64>,
    candidates: std::ops::Range<usize>,
) -> Vec<(usize, f64)> {
    let n = previous.ncols();
    let columns: Vec<usize> = candidates.collect();
    let current = Mat::from_fn(current.nrows(), columns.len(), |i, j| {
        current[(i, columns[j])]
    });
    let overlap = previous.transpose() * (mass * &current);
    let mut pairs: Vec<(usize, usize, f64)> = (0..n)
        .flat_map(|i| (0..columns.len()).map(move |j| (i, j)))
        .map(|(i, j)| (i, j, overlap[(i, j)].abs()))
        .collect();
    pairs.sort_by(|x, y| y.2.total_cmp(&x.2).then(x.0.cmp(&y.0)).then(x.1.cmp(&y.1)));
    let mut result = vec![(usize::MAX, 0.0); n];
    let mut used = vec![false; columns.len()];
    for (i, j, o) in pairs {
        if result[i].0 == usize::MAX && !used[j] {
            result[i] = (columns[j], o);
            used[j] = true;
        }
    }
    keep_order_where_mixed(&mut result, |i, column| {
        columns
            .iter()
            .position(|&c| c == column)
            .map_or(0.0, |j| overlap[(i, j)].abs())
    });
    // With more tracked modes than candidates, the rest keep `usize::MAX` (no partner).
    result
}

/// Groups the old modes whose shapes mix with each other's partners and gives each
/// group its new columns in the group's old order (old columns are in frequency order).
fn keep_order_where_mixed(result: &mut [(usize, f64)], overlap: impl Fn(usize, usize) -> f64) {
    let n = result.len();
    let mut group: Vec<usize> = (0..n).collect();
    fn root(group: &mut [usize], mut i: usize) -> usize {
        while group[i] != i {
            group[i] = group[group[i]];
            i = group[i];
        }
        i
    }
    for i in 0..n {
        for (k, &(partner, _)) in result.iter().enumerate() {
            if i != k && partner != usize::MAX && overlap(i, partner) > MIXED {
                let (a, b) = (root(&mut group, i), root(&mut group, k));
                group[a.max(b)] = a.min(b);
            }
        }
    }
    let mut members: std::collections::BTreeMap<usize, Vec<usize>> = Default::default();
    for (i, &(partner, _)) in result.iter().enumerate() {
        if partner != usize::MAX {
            let r = root(&mut group, i);
            members.entry(r).or_default().push(i);
        }
    }
    for modes in members.values().filter(|m| m.len() > 1) {
        let mut new_columns: Vec<usize> = modes.iter().map(|&i| result[i].0).collect();
        new_columns.sort_unstable();
        for (&i, column) in modes.iter().zip(new_columns) {
            result[i] = (column, overlap(i, column));
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn swapped_columns_are_found() {
        let mass = Mat::<f64>::identity(3, 3);
        let previous = Mat::from_fn(3, 2, |i, j| if i == j + 1 { 1.0 } else { 0.0 });
        // The changed model has the two shapes in the other order, one sign flipped,
        // and a rigid column first.
        let current = Mat::from_fn(3, 3, |i, j| match (i, j) {
            (0, 0) => 1.0,
            (2, 1) => -1.0,
            (1, 2) => 0.9,
            (2, 2) => 0.1,
            _ => 0.0,
        });
        let pairs = track(&previous, &current, &mass, 1..3);
        assert_eq!(pairs[0].0, 2);
        assert_eq!(pairs[1].0, 1);
        assert!((pairs[1].1 - 1.0).abs() < 1e-15);
    }

    #[test]
    fn veering_modes_keep_their_order() {
        let mass = Mat::<f64>::identity(2, 2);
        let previous = Mat::<f64>::identity(2, 2);
        // Shapes rotated by 50°: each old mode overlaps the other new one more.
        let (c, s) = (50f64.to_radians().cos(), 50f64.to_radians().sin());
        let current = Mat::from_fn(2, 2, |i, j| match (i, j) {
            (0, 0) => c,
            (1, 0) => s,
            (0, 1) => -s,
            _ => c,
        });
        let pairs = track(&previous, &current, &mass, 0..2);
        assert_eq!((pairs[0].0, pairs[1].0), (0, 1));
        assert!((pairs[0].1 - c).abs() < 1e-15);
    }
}
