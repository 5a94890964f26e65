//! rotorcms: reduced-order rotordynamics by component mode synthesis.
//!
//! Pipeline: mesh (read or generate) -> 3D solid FE (`fe`) -> sparse eigenproblems (`eigen`)
//! -> Craig-Bampton superelements -> system model -> analyses -> plots.
//! See `docs/ARCHITECTURE.md`.

pub mod atomic_write;
pub mod cli;
pub mod complex_modes;
pub mod default_job;
pub mod eigen;
pub mod dof_partition;
pub mod error;
pub mod fe;
pub mod mesh;
pub mod modal;
pub mod plot;
pub mod reduction;

pub use error::InputError;
pub mod ema;
pub mod signal;
pub mod system;
pub mod study;
pub mod connectors;
pub mod dynamics;
pub mod updating;
pub mod diagnosis;
pub mod multibody;
pub mod report;
