//! Floating-frame multibody formulation: flexible superelement bodies with large rotations.
//!
//! * [`FloatingBody`]: a Craig-Bampton superelement in a floating frame (free, or with a
//!   prescribed frame rotation), exact inertia from the rotating invariants, optional
//!   centrifugal stress stiffening; a [`crate::dynamics::DynamicProblem`] for the Lie-group
//!   generalized-alpha integrator. Equations in docs/MULTIBODY.md.

mod floating_body;

pub use floating_body::{AngleLaw, FloatingBody, FrameMotion, RotationLaw};
