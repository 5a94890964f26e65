//! The assembled machine: the system model file, its resolution into placed superelements,
//! rigid bodies and linearized connectors, and the linear analyses (modes at rest, Campbell
//! diagrams, FRFs).

pub mod balance;
pub mod chuck_events;
pub mod commands;
pub mod linear;
pub mod model;
pub mod nonlinear;
pub mod nonlinear_static;
pub mod pictures;
pub mod runup;
pub mod spec;

pub use model::SystemModel;
