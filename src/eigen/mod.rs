//! Eigenproblems: sparse generalized symmetric (shift-invert Lanczos, Sturm check),
//! reusable sparse symmetric factorizations, and a dense reference solver.

pub mod dense;
pub mod factor;
pub mod spmm;
pub mod lanczos;
pub mod ordering;
pub mod testproblems;

pub use dense::dense_generalized;
pub use factor::{FactorKind, Inertia, ShiftedPattern, SymFactor, SymbolicFactor, shifted_matrix};
pub use lanczos::{
    EigenOptions, EigenSolution, EigenTimings, SturmCheck, count_rigid_body_modes, hz_to_lambda, lambda_scale,
    lambda_to_hz, solve_generalized, sturm_count,
};
