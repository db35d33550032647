//! Craig-Bampton (Hurty) component mode synthesis: a model split at one joint into the
//! substructures that hang from it, each kept as its static constraint mode plus N
//! fixed-interface normal modes, assembled and solved. It is how the memorandum's JPL
//! Modal Combination Program obtained the free-free modes (20 modes per substructure);
//! here it shows what a truncated synthesis costs against the direct solution.

use super::SynthesisError;
use crate::modal::{self, Assembly, Modes};
use crate::model::Model;
use faer::prelude::*;
use faer::{Mat, Side};

/// The reduction of a model at one boundary joint.
#[derive(Debug, Clone)]
pub struct CraigBampton {
    /// Physical degrees of freedom = `transform` × (boundary rotation, modal coordinates).
    pub transform: Mat<f64>,
    pub reduced: Assembly,
    /// Fixed-interface modes kept per substructure (fewer where a substructure has
    /// fewer degrees of freedom with mass).
    pub kept: Vec<usize>,
}

/// Builds the Craig-Bampton reduction of `assembly` at degree of freedom `boundary`,
/// keeping `keep` fixed-interface modes of each substructure.
pub fn reduce(
    assembly: &Assembly,
    boundary: usize,
    keep: usize,
) -> Result<CraigBampton, SynthesisError> {
    let n = assembly.k.nrows();
    if assembly.rigid.ncols() != 1 {
        return Err(SynthesisError::Lengths(format!(
            "component mode synthesis needs a connected model; this one has {} parts",
            assembly.rigid.ncols()
        )));
    }
    let substructures = substructures(assembly, boundary);
    let mut columns: Vec<Vec<f64>> = Vec::new();
    let mut boundary_column = vec![0.0; n];
    boundary_column[boundary] = 1.0;
    let mut kept = Vec::new();
    let mut modal_columns = Vec::new();
    for dofs in &substructures {
        let pick = |m: &Mat<f64>, rows: &[usize], cols: &[usize]| {
            Mat::from_fn(rows.len(), cols.len(), |i, j| m[(rows[i], cols[j])])
        };
        let k_ii = pick(&assembly.k, dofs, dofs);
        let k_ib = pick(&assembly.k, dofs, &[boundary]);
        let constraint = k_ii
            .llt(Side::Lower)
            .map_err(|_| {
                SynthesisError::Eigen(
                    "a substructure's fixed-interface stiffness is singular".into(),
                )
            })?
            .solve(&k_ib);
        for (row, &i) in dofs.iter().enumerate() {
            boundary_column[i] = -constraint[(row, 0)];
        }
        let fixed = Assembly {
            k: k_ii,
            m: pick(&assembly.m, dofs, dofs),
            rigid: Mat::zeros(dofs.len(), 0),
            dof_names: dofs
                .iter()
                .map(|&i| assembly.dof_names[i].clone())
                .collect(),
            joint_count: dofs.len(),
        };
        let eigen = modal::solve_assembly(&fixed, "substructure")
            .map_err(|e| SynthesisError::Eigen(e.to_string()))?;
        let count = keep.min(eigen.omega2.len());
        for r in 0..count {
            let mut column = vec![0.0; n];
            for (row, &i) in dofs.iter().enumerate() {
                column[i] = eigen.shapes[(row, r)];
            }
            modal_columns.push(column);
        }
        kept.push(count);
    }
    columns.push(boundary_column);
    columns.extend(modal_columns);
    let transform = Mat::from_fn(n, columns.len(), |i, c| columns[c][i]);
    let k = transform.transpose() * &assembly.k * &transform;
    let m = transform.transpose() * &assembly.m * &transform;
    let size = columns.len();
    let symmetric = |a: Mat<f64>| Mat::from_fn(size, size, |i, j| 0.5 * (a[(i, j)] + a[(j, i)]));
    let mut rigid = Mat::zeros(size, 1);
    rigid[(0, 0)] = 1.0;
    let reduced = Assembly {
        k: symmetric(k),
        m: symmetric(m),
        rigid,
        dof_names: (0..size)
            .map(|c| {
                if c == 0 {
                    "boundary".to_string()
                } else {
                    format!("q{c}")
                }
            })
            .collect(),
        joint_count: size,
    };
    Ok(CraigBampton {
        transform,
        reduced,
        kept,
    })
}

/// Degrees of freedom of each part that hangs from `boundary` (connected through
/// stiffness or mass once the boundary is removed).
fn substructures(assembly: &Assembly, boundary: usize) -> Vec<Vec<usize>> {
    let n = assembly.k.nrows();
    let edges = (0..n)
        .flat_map(|i| (0..n).map(move |j| (i, j)))
        .filter(|&(i, j)| {
            i < j
                && i != boundary
                && j != boundary
                && (assembly.k[(i, j)] != 0.0 || assembly.m[(i, j)] != 0.0)
        });
    crate::model::components(n, edges)
        .into_iter()
        .filter(|part| part != &[boundary])
        .collect()
}

/// Free-free modes of `model` by Craig-Bampton synthesis at joint index `split`.
pub fn solve(
    model: &Model,
    split: usize,
    keep: usize,
) -> Result<(Modes, CraigBampton), SynthesisError> {
    let assembly = Assembly::of(model);
    let reduction = reduce(&assembly, split, keep)?;
    let eigen = modal::solve_assembly(&reduction.reduced, model.origin())
        .map_err(|e| SynthesisError::Eigen(e.to_string()))?;
    let mut shapes = &reduction.transform * &eigen.shapes;
    modal::apply_sign_rule(&mut shapes, model.len());
    let modes = Modes::new(model, modal::Eigen { shapes, ..eigen }, assembly.dof_names);
    Ok((modes, reduction))
}
