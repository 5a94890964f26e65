//! Test data: UFF files, modal identification (pLSCF + LSFD), correlation with a model.

pub mod uff;
pub mod identify;
pub mod correlation;
pub mod stabilization_plot;
pub mod commands;
pub mod synth;
pub mod typing;

pub use commands::{MeasuredMode, MeasuredModes, identify_command, read_measured, uff_convert_csv, uff_info};
