//! The Cholesky factorisation `A = L Lᵀ` of a small symmetric positive-definite matrix, sized
//! at compile time so that every loop unrolls (issue 11: nalgebra's generic factorisation and
//! solves were a tenth of a control tick).

// The triangular loops index two arrays by the same counters: written as the formulas are.
#![allow(clippy::needless_range_loop)]

use nalgebra::{SMatrix, SVector};

/// `A = L Lᵀ` of a symmetric positive-definite `N×N` matrix, `L` lower triangular with a
/// positive diagonal. Built by [`SpdFactor::new`]; solves `A x = b` in `N²` multiply-adds.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SpdFactor<const N: usize> {
    /// `L` by rows: `l[i][j]` for `j < i` (the rest is unused).
    l: [[f64; N]; N],
    /// `1 / Lᵢᵢ`.
    inv_diag: [f64; N],
}

impl<const N: usize> SpdFactor<N> {
    /// Factors `a` from its lower triangle (Cholesky–Banachiewicz, row by row:
    /// `Lᵢⱼ = (Aᵢⱼ − Σₖ<ⱼ LᵢₖLⱼₖ)/Lⱼⱼ`, `Lᵢᵢ = √(Aᵢᵢ − Σₖ<ᵢ Lᵢₖ²)`). `None` when a pivot is not
    /// positive and finite: `a` is not positive definite, or holds a NaN or an infinity.
    pub fn new(a: &SMatrix<f64, N, N>) -> Option<Self> {
        let mut l = [[0.0; N]; N];
        let mut inv_diag = [0.0; N];
        for i in 0..N {
            for j in 0..i {
                let mut sum = a[(i, j)];
                for k in 0..j {
                    sum -= l[i][k] * l[j][k];
                }
                l[i][j] = sum * inv_diag[j];
            }
            let mut pivot = a[(i, i)];
            for k in 0..i {
                pivot -= l[i][k] * l[i][k];
            }
            if !(pivot > 0.0 && pivot.is_finite()) {
                return None;
            }
            let d = pivot.sqrt();
            l[i][i] = d;
            inv_diag[i] = 1.0 / d;
        }
        Some(Self { l, inv_diag })
    }

    /// `x = A⁻¹ b`: `L y = b` forward, then `Lᵀ x = y` backward.
    pub fn solve(&self, b: &SVector<f64, N>) -> SVector<f64, N> {
        let mut x = [0.0; N];
        for i in 0..N {
            let mut sum = b[i];
            for k in 0..i {
                sum -= self.l[i][k] * x[k];
            }
            x[i] = sum * self.inv_diag[i];
        }
        for i in (0..N).rev() {
            let mut sum = x[i];
            for k in i + 1..N {
                sum -= self.l[k][i] * x[k];
            }
            x[i] = sum * self.inv_diag[i];
        }
        SVector::from(x)
    }

    /// `y = L⁻¹ b`, the forward half of [`Self::solve`].
    pub fn forward(&self, b: &SVector<f64, N>) -> SVector<f64, N> {
        let mut y = [0.0; N];
        for i in 0..N {
            let mut sum = b[i];
            for k in 0..i {
                sum -= self.l[i][k] * y[k];
            }
            y[i] = sum * self.inv_diag[i];
        }
        SVector::from(y)
    }

    /// `x = L⁻ᵀ y`, the backward half of [`Self::solve`].
    pub fn backward(&self, y: &SVector<f64, N>) -> SVector<f64, N> {
        let mut x: [f64; N] = (*y).into();
        for i in (0..N).rev() {
            let mut sum = x[i];
            for k in i + 1..N {
                sum -= self.l[k][i] * x[k];
            }
            x[i] = sum * self.inv_diag[i];
        }
        SVector::from(x)
    }

    /// `Y = L⁻¹ B`, column by column's forward substitution on all `M` columns at once.
    pub fn forward_matrix<const M: usize>(&self, b: &SMatrix<f64, N, M>) -> SMatrix<f64, N, M> {
        let y = self.forward_rows(b);
        SMatrix::from_fn(|i, c| y[i][c])
    }

    /// `X = A⁻¹ B`: the substitutions of [`Self::solve`] on all `M` columns at once, row by row
    /// (the columns' operations are independent: the same bits as column by column).
    pub fn solve_matrix<const M: usize>(&self, b: &SMatrix<f64, N, M>) -> SMatrix<f64, N, M> {
        let mut x = self.forward_rows(b);
        for i in (0..N).rev() {
            let mut row = x[i];
            for k in i + 1..N {
                let l = self.l[k][i];
                for c in 0..M {
                    row[c] -= l * x[k][c];
                }
            }
            for v in row.iter_mut() {
                *v *= self.inv_diag[i];
            }
            x[i] = row;
        }
        SMatrix::from_fn(|i, c| x[i][c])
    }

    /// The rows of `L⁻¹ B`, each holding the `M` columns' entries.
    fn forward_rows<const M: usize>(&self, b: &SMatrix<f64, N, M>) -> [[f64; M]; N] {
        let mut y = [[0.0; M]; N];
        for i in 0..N {
            let mut row = [0.0; M];
            for (c, v) in row.iter_mut().enumerate() {
                *v = b[(i, c)];
            }
            for k in 0..i {
                let l = self.l[i][k];
                for c in 0..M {
                    row[c] -= l * y[k][c];
                }
            }
            for v in row.iter_mut() {
                *v *= self.inv_diag[i];
            }
            y[i] = row;
        }
        y
    }

    /// `L` as a matrix (zero above the diagonal).
    pub fn l(&self) -> SMatrix<f64, N, N> {
        SMatrix::from_fn(|i, j| if j <= i { self.l[i][j] } else { 0.0 })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Cholesky, Matrix6, SMatrix, Vector6};
    use proptest::prelude::*;

    fn spd<const N: usize>(seed: &[f64]) -> SMatrix<f64, N, N> {
        let b = SMatrix::<f64, N, N>::from_fn(|i, j| seed[(i * N + j) % seed.len()]);
        b * b.transpose() + SMatrix::<f64, N, N>::identity() * 0.1
    }

    #[test]
    fn the_factor_multiplies_back_and_is_nalgebras() {
        let a: SMatrix<f64, 7, 7> = spd(&[0.3, -1.2, 0.8, 2.1, -0.4, 0.9, 1.7, -0.6, 0.05, 1.1]);
        let f = SpdFactor::new(&a).unwrap();
        let l = f.l();
        assert!((l * l.transpose() - a).amax() < 1e-13 * a.amax());
        let reference = Cholesky::new(a).unwrap().l();
        assert!((l - reference).amax() < 1e-13);
    }

    #[test]
    fn not_positive_definite_or_not_finite_is_refused() {
        let mut a = Matrix6::<f64>::identity();
        a[(3, 3)] = -1.0;
        assert!(SpdFactor::new(&a).is_none());
        let mut a = Matrix6::<f64>::identity();
        a[(4, 4)] = 0.0;
        assert!(SpdFactor::new(&a).is_none());
        let mut a = Matrix6::<f64>::identity();
        a[(5, 2)] = f64::NAN;
        assert!(SpdFactor::new(&a).is_none());
        let mut a = Matrix6::<f64>::identity();
        a[(1, 1)] = f64::INFINITY;
        assert!(SpdFactor::new(&a).is_none());
        // Rank one, in integers: the second pivot is exactly zero.
        let v = Vector6::new(1.0, 2.0, 3.0, 4.0, 5.0, 6.0);
        assert!(SpdFactor::new(&(v * v.transpose())).is_none());
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(64))]
        #[test]
        fn solve_inverts_the_matrix(seed in proptest::collection::vec(-2.0..2.0f64, 13),
                                    rhs in proptest::collection::vec(-5.0..5.0f64, 6)) {
            let a: Matrix6<f64> = spd(&seed);
            let b = Vector6::from_column_slice(&rhs);
            let f = SpdFactor::new(&a).unwrap();
            let x = f.solve(&b);
            prop_assert!((a * x - b).amax() < 1e-9 * (1.0 + b.amax()) * a.amax());
            let xs = f.solve_matrix(&Matrix6::from_columns(&[b, b * 2.0, -b, b, b, b]));
            // The halves compose to the solve, to the bit; L y = b.
            prop_assert_eq!(f.backward(&f.forward(&b)), x);
            prop_assert!((f.l() * f.forward(&b) - b).amax() < 1e-9 * (1.0 + b.amax()) * a.amax());
            let m = Matrix6::from_columns(&[b, b * 2.0, -b, b, b, b]);
            prop_assert_eq!(f.forward_matrix(&m).column(0).into_owned(), f.forward(&b));
            // Column by column, the same operations: the same bits.
            prop_assert_eq!(xs.column(0).into_owned(), x);
            prop_assert_eq!(xs.column(2).into_owned(), -x);
            prop_assert!((xs.column(1) - x * 2.0).amax() < 1e-12 * (1.0 + x.amax()));
        }
    }
}
