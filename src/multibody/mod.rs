//! Floating-frame multibody formulation: flexible superelement bodies with large rotations.
