//! Time integration of second-order systems `M(q) q'' + f_int(q, q', t) = f_ext(t)`.
//!
//! * [`GenAlpha`]: generalized-alpha parameters from the spectral radius at infinity
//!   `rho_inf` (Chung & Hulbert 1993).
//! * [`DynamicProblem`]: what a model provides (residual, tangent, configuration update on a
//!   Lie group if the configuration is not a vector space, energy/momentum if it can).
//! * [`Integrator`]: Arnold & Bruls (2007) generalized-alpha (default; works on Lie groups,
//!   Bruls, Cardona & Arnold 2012) or the classical Chung-Hulbert form, with (modified) Newton,
//!   factorization reuse, step cutting and a failure report that keeps the results so far.
//! * [`RigidBody`]: a rigid body with large rotations on SO(3) (free, or about a fixed point),
//!   used for the heavy-top benchmark.
//! * [`LinearSystem`]: constant M, C, K with a force history.

mod integrator;
mod linear;
mod params;
mod problem;
mod rigid;
pub mod so3;

pub use integrator::{
    Failure, Formulation, History, Integrator, NewtonOptions, Options, RunResult, State, Stats,
    Status,
};
pub use linear::LinearSystem;
pub use params::GenAlpha;
pub use problem::{DynamicProblem, Energy, IterCoefs, worst_index};
pub use rigid::{AngularVelocity, RigidBody, Support};
