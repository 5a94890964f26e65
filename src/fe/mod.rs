//! 3D solid finite elements: shape functions, quadrature, element matrices, assembly.

pub mod assembly;
pub mod convective;
pub mod element;
pub mod node_jacobian;
pub mod quadrature;
pub mod shape;
