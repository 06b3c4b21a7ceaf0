//! Biped models. Each is an immutable, validated model built once from its parameters; every
//! algorithm is a method `model.algorithm(state, inputs)` that neither allocates nor fails.

pub mod compass;
pub mod foot_roll;
pub mod kneed;
