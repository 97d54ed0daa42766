//! Applications built on composition.

pub mod evolve;
