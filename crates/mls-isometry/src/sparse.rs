//! A symmetric sparse matrix stored as its lower triangle in CSC form.

use faer::sparse::SymbolicSparseColMat;
use nalgebra::Vector3;

/// Symmetric `n × n` matrix, lower triangle in compressed columns, rows
/// ascending within each column, diagonal stored in every column.
#[derive(Debug, Clone)]
pub(crate) struct LowerCsc {
    pub n: usize,
    pub col_ptr: Vec<usize>,
    pub row_idx: Vec<usize>,
    pub values: Vec<f64>,
}

impl LowerCsc {
    /// From `(row, col, value)` triplets of the full symmetric matrix (both
    /// triangles or only one; entries above the diagonal are mirrored);
    /// duplicates are summed. The diagonal is always stored.
    pub fn from_triplets(n: usize, mut triplets: Vec<(usize, usize, f64)>) -> Self {
        for t in &mut triplets {
            if t.0 < t.1 {
                *t = (t.1, t.0, t.2);
            }
        }
        triplets.extend((0..n).map(|i| (i, i, 0.0)));
        triplets.sort_unstable_by_key(|&(r, c, _)| (c, r));
        let mut col_ptr = vec![0; n + 1];
        let mut row_idx = Vec::with_capacity(triplets.len());
        let mut values: Vec<f64> = Vec::with_capacity(triplets.len());
        let mut last = None;
        for (r, c, v) in triplets {
            if last == Some((r, c)) {
                *values.last_mut().expect("a previous entry") += v;
            } else {
                row_idx.push(r);
                values.push(v);
                col_ptr[c + 1] = row_idx.len();
                last = Some((r, c));
            }
        }
        for c in 0..n {
            col_ptr[c + 1] = col_ptr[c + 1].max(col_ptr[c]);
        }
        Self {
            n,
            col_ptr,
            row_idx,
            values,
        }
    }

    /// The faer structure.
    pub fn symbolic(&self) -> SymbolicSparseColMat<usize> {
        SymbolicSparseColMat::new_checked(
            self.n,
            self.n,
            self.col_ptr.clone(),
            None,
            self.row_idx.clone(),
        )
    }

    /// `A y`, applied to each coordinate of `y`.
    pub fn mul(&self, y: &[Vector3<f64>]) -> Vec<Vector3<f64>> {
        let mut out = vec![Vector3::zeros(); self.n];
        for c in 0..self.n {
            for k in self.col_ptr[c]..self.col_ptr[c + 1] {
                let (r, v) = (self.row_idx[k], self.values[k]);
                out[r] += y[c] * v;
                if r != c {
                    out[c] += y[r] * v;
                }
            }
        }
        out
    }
}
