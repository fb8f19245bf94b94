//! Base parameters: the combinations of standard parameters a regressor can identify.
//!
//! Stack the regressor over many states into W (rows: states, columns: standard parameters),
//! normalise each column to unit length (so the units of the parameters do not decide), and
//! take columns in a stated order of preference, keeping a column when it raises the rank of
//! the kept set, judged by nalgebra's QR with column pivoting: |R_ii| > `rel_tol`·|R_00|.
//! Each column left out is an exact combination of the kept ones, W_dep = W_ind·K (by least
//! squares; the fit's residual is reported), so `W·p = W_ind·(p_ind + K·p_dep)`: the base
//! parameters are β = p_ind + K·p_dep, one per kept column.

use nalgebra::{DMatrix, DVector};

use fourbar_core::regressor::{STANDARD, STANDARD_PARAMETERS};

/// Relative tolerance of the rank decision on the column-normalised stacked regressor.
pub const RANK_TOLERANCE: f64 = 1e-9;

/// The identifiable combinations of the standard parameters of a stacked regressor.
#[derive(Clone, Debug, PartialEq)]
pub struct BaseParameters {
    /// Standard-parameter indices (into [`STANDARD`]) whose columns define the base
    /// parameters, in order: base parameter j is `independent[j]` plus its share of the
    /// dependent ones.
    pub independent: Vec<usize>,
    /// Standard-parameter indices whose columns are combinations of the independent ones (and
    /// that the data cannot identify on their own).
    pub dependent: Vec<usize>,
    /// K (independent × dependent): β = p_ind + K·p_dep.
    pub combination: DMatrix<f64>,
    /// Largest |W_dep − W_ind·K| over the stacked regressor, relative to the largest column
    /// norm: round-off when the dependencies are exact.
    pub dependency_residual: f64,
}

/// A regrouping coefficient below this, in units of the columns' norms, is round-off and set
/// to 0 (and so left out of [`BaseParameters::describe`]).
const NEGLIGIBLE_COEFFICIENT: f64 = 1e-9;

impl BaseParameters {
    /// The base parameters of the stacked regressor `w` (rows: states, columns: the
    /// standard parameters), preferring the standard parameters in `preference` order as the
    /// representatives of their groups; parameters not in `preference` are left out of the
    /// identification altogether (neither independent nor dependent).
    ///
    /// Returns `None` if `w` has no rows or a non-finite entry.
    #[must_use]
    pub fn from_regressor(w: &DMatrix<f64>, preference: &[usize]) -> Option<Self> {
        if w.nrows() == 0 || w.iter().any(|v| !v.is_finite()) {
            return None;
        }
        let normalised = |cols: &[usize]| {
            let mut m = DMatrix::zeros(w.nrows(), cols.len());
            for (j, &c) in cols.iter().enumerate() {
                let col = w.column(c);
                let norm = col.norm();
                if norm > 0.0 {
                    m.set_column(j, &(col / norm));
                }
            }
            m
        };
        let mut independent: Vec<usize> = Vec::new();
        let mut dependent: Vec<usize> = Vec::new();
        for &c in preference {
            let mut trial = independent.clone();
            trial.push(c);
            if rank(&normalised(&trial)) == trial.len() {
                independent = trial;
            } else {
                dependent.push(c);
            }
        }
        let w_ind = select(w, &independent);
        let w_dep = select(w, &dependent);
        let combination = if dependent.is_empty() || independent.is_empty() {
            DMatrix::zeros(independent.len(), dependent.len())
        } else {
            w_ind
                .clone()
                .svd(true, true)
                .solve(&w_dep, f64::EPSILON)
                .ok()?
        };
        // Entries that are round-off (below 1e-9 in units of the columns' norms) are exactly
        // zero: a friction column shares nothing with an inertial one.
        let mut combination = combination;
        for (d, &dc) in dependent.iter().enumerate() {
            for (j, &ic) in independent.iter().enumerate() {
                let dimensionless = combination[(j, d)] * w.column(ic).norm()
                    / w.column(dc).norm().max(f64::MIN_POSITIVE);
                if dimensionless.abs() < NEGLIGIBLE_COEFFICIENT {
                    combination[(j, d)] = 0.0;
                }
            }
        }
        let max_norm = (0..w.ncols())
            .map(|c| w.column(c).norm())
            .fold(0.0, f64::max);
        let dependency_residual = if dependent.is_empty() || max_norm == 0.0 {
            0.0
        } else {
            (&w_ind * &combination - &w_dep).amax() / max_norm
        };
        Some(Self {
            independent,
            dependent,
            combination,
            dependency_residual,
        })
    }

    /// Number of base parameters.
    #[must_use]
    pub fn len(&self) -> usize {
        self.independent.len()
    }

    /// Whether there are no base parameters (a regressor that excites nothing).
    #[must_use]
    pub fn is_empty(&self) -> bool {
        self.independent.is_empty()
    }

    /// The base parameters β = p_ind + K·p_dep of a standard parameter vector.
    #[must_use]
    pub fn of_standard(&self, standard: &[f64; STANDARD_PARAMETERS]) -> Vec<f64> {
        (0..self.len())
            .map(|j| {
                let own = standard[self.independent[j]];
                let shared: f64 = self
                    .dependent
                    .iter()
                    .enumerate()
                    .map(|(d, &s)| self.combination[(j, d)] * standard[s])
                    .sum();
                own + shared
            })
            .collect()
    }

    /// The base regressor row: the independent columns of a standard row.
    #[must_use]
    pub fn row(&self, standard_row: &[f64; STANDARD_PARAMETERS]) -> Vec<f64> {
        self.independent.iter().map(|&c| standard_row[c]).collect()
    }

    /// A standard parameter vector with these base parameters: the dependent (unidentifiable)
    /// standard parameters and those left out fixed to `reference` (e.g. the CAD values), the
    /// independent ones solved from β = p_ind + K·p_dep.
    #[must_use]
    pub fn standard_from_base(
        &self,
        base: &[f64],
        reference: &[f64; STANDARD_PARAMETERS],
    ) -> [f64; STANDARD_PARAMETERS] {
        let mut p = *reference;
        for (j, &c) in self.independent.iter().enumerate() {
            let shared: f64 = self
                .dependent
                .iter()
                .enumerate()
                .map(|(d, &s)| self.combination[(j, d)] * reference[s])
                .sum();
            p[c] = base[j] - shared;
        }
        p
    }

    /// Base parameter `j` in words: `J1 + 16·Jr + 0.0047·m2 + 0.36·J3`.
    #[must_use]
    pub fn describe(&self, j: usize) -> String {
        let mut s = STANDARD[self.independent[j]].name.to_owned();
        for (d, &c) in self.dependent.iter().enumerate() {
            let k = self.combination[(j, d)];
            if k != 0.0 {
                let sign = if k < 0.0 { '−' } else { '+' };
                s.push_str(&format!(" {sign} {:.6}·{}", k.abs(), STANDARD[c].name));
            }
        }
        s
    }
}

/// The numerical rank of `m` by QR with column pivoting, relative to its largest |R_ii|.
fn rank(m: &DMatrix<f64>) -> usize {
    if m.ncols() == 0 || m.nrows() == 0 {
        return 0;
    }
    let r = m.clone().col_piv_qr().r();
    let diag: Vec<f64> = (0..r.nrows().min(r.ncols()))
        .map(|i| r[(i, i)].abs())
        .collect();
    let largest = diag.iter().copied().fold(0.0, f64::max);
    if largest == 0.0 {
        return 0;
    }
    diag.iter()
        .filter(|&&d| d > RANK_TOLERANCE * largest)
        .count()
}

/// The columns `cols` of `w`.
fn select(w: &DMatrix<f64>, cols: &[usize]) -> DMatrix<f64> {
    DMatrix::from_fn(w.nrows(), cols.len(), |i, j| w[(i, cols[j])])
}

/// Solves the (weighted) least-squares problem min ‖A·x − b‖ by SVD; `None` if rank-deficient.
pub(crate) fn least_squares(a: &DMatrix<f64>, b: &DVector<f64>) -> Option<DVector<f64>> {
    a.clone().svd(true, true).solve(b, f64::EPSILON).ok()
}

#[cfg(test)]
mod tests {
    use fourbar_core::RobotParams;
    use fourbar_core::regressor::standard_parameters;

    use crate::identify::structural_base;

    #[test]
    fn the_thesis_robot_has_five_base_parameters_with_the_analytic_regroupings() {
        // Expected from the kinetic energy alone: J1, Jr, m2 share the column θ̈1 with factors
        // 1, n², d1²; a point mass at C is the same on the coupler (m, m·d2, m·d2²) as on
        // link 3 (m·d3²), so J3 regroups onto J1, m2x, I2B with d1²/d3², d2/d3², d2²/d3².
        let p = RobotParams::THESIS;
        let base = structural_base(&p).unwrap();
        assert_eq!(base.independent, vec![7, 8, 0, 3, 5]);
        assert_eq!(base.dependent, vec![6, 1, 2]);
        assert!(
            base.dependency_residual < 1e-12,
            "{}",
            base.dependency_residual
        );
        let d3_sq = p.d3_m * p.d3_m;
        let expected = [
            // rows: b, tc, J1, m2x, I2B; columns: J3, Jr, m2
            [0.0, 0.0, 0.0],
            [0.0, 0.0, 0.0],
            [p.d1_m * p.d1_m / d3_sq, 16.0, p.d1_m * p.d1_m],
            [p.d2_m / d3_sq, 0.0, 0.0],
            [p.d2_m * p.d2_m / d3_sq, 0.0, 0.0],
        ];
        for (j, row) in expected.iter().enumerate() {
            for (d, &k) in row.iter().enumerate() {
                let got = base.combination[(j, d)];
                assert!(
                    (got - k).abs() <= 1e-9 * k.abs().max(1.0),
                    "K[{j}][{d}] = {got}, expected {k}"
                );
            }
        }
    }

    #[test]
    fn standard_from_base_keeps_the_base_and_the_reference_outside_it() {
        let p = RobotParams::THESIS;
        let base = structural_base(&p).unwrap();
        let reference = standard_parameters(&p);
        let other = standard_parameters(&RobotParams {
            m2_kg: 0.2,
            i3_kgm2: 3e-4,
            rotor_inertia_kgm2: 1e-6,
            viscous_nms_per_rad: 0.01,
            ..p
        });
        let beta = base.of_standard(&other);
        let back = base.standard_from_base(&beta, &reference);
        for (a, b) in base.of_standard(&back).iter().zip(&beta) {
            assert!((a - b).abs() <= 1e-14 * b.abs().max(1e-12), "{a} vs {b}");
        }
        for &d in &base.dependent {
            assert_eq!(back[d], reference[d]);
        }
    }
}
