//! Meshes: the model, readers (`inp`, `gmsh`), writers (`vtu`, `inp`), part generators
//! and quality checks.

pub mod faces;
pub mod generators;
pub mod gmsh;
pub mod inp;
pub mod load;
pub mod model;
pub mod quality;
pub mod refine;
pub mod transform;
pub mod vtu;

pub use model::*;
