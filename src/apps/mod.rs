//! Applications built on composition: set evolution by crossover, scan completion.

pub mod evolve;
pub mod scan;
