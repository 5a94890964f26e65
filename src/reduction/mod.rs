//! Craig-Bampton superelements: interface couplings, the reduction itself, rotating-body
//! invariants, the superelement file format and its cache.

pub mod cache;
pub mod command;
pub mod coupling;
pub mod craig_bampton;
pub mod dense;
pub mod lazy_matrix;
pub mod pinned_interior;
pub mod recipe;
pub mod rotating;
