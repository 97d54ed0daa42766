//! Composition: parts of several shapes -> a plausible shape, by alternating hierarchy
//! inference and substructure adjustment under the learned substructure prior.
//!
//! Entry points:
//! - [`compose_sources`]: parts of several shapes ([`Source`]) and a loaded model in, the
//!   assembled input and the [`Composition`] out. What the CLI's job, the server, set
//!   evolution, scan completion and the cross-shape bench call.
//! - [`compose_assembly`]: the same for an input already assembled (and perhaps edited, as
//!   the benches do), [`compose`]: the optimisation itself on any shape with a hierarchy.
//! - [`ComposeOptions`]: every setting, with [`ComposeOptions::validate`] the one place
//!   their ranges are checked; [`Change`]: what a composition changed, and why.
//!
//! The stages: [`init`] (assembly), [`attach`] (the sources meet at their seams),
//! [`resample`] (hierarchy inference), [`optimize`] (adjustment and structural changes),
//! [`edits`] (structural edits), [`energy`] (prior plus physical terms), [`network`] (the
//! trained model as the prior), [`baseline`] (the global-autoencoder baseline), [`standin`] (geometry-only stand-in models).

pub mod attach;
pub mod baseline;
pub mod edits;
pub mod energy;
pub mod init;
pub mod network;
pub mod optimize;
pub mod resample;
pub mod standin;

use crate::error::Result;
pub use init::{assemble, Assembly, Source};
pub use optimize::{
    compose, compose_observed, Change, ComposeOptions, Composition, CompositionModel, RemovalReason,
};

/// Composes an assembled input: [`compose`] with the options completed for it (each part's
/// source, the seams to attach the sources at when [`ComposeOptions::attach`] is on, and
/// [`ComposeOptions::single_source`] when there is one source).
pub fn compose_assembly(
    model: &dyn CompositionModel,
    assembly: &Assembly,
    options: &ComposeOptions,
) -> Result<Composition> {
    compose_assembly_observed(model, assembly, options, &mut |_, _| {})
}

/// [`compose_assembly`] calling `observe` after every iteration (see [`compose_observed`]).
pub fn compose_assembly_observed(
    model: &dyn CompositionModel,
    assembly: &Assembly,
    options: &ComposeOptions,
    observe: &mut dyn FnMut(&optimize::IterationLog, &crate::structure::Shape),
) -> Result<Composition> {
    let sources = assembly.source_of.iter().max().map_or(0, |&s| s + 1);
    let options = ComposeOptions {
        single_source: options.single_source || sources <= 1,
        ..options.for_assembly(assembly)
    };
    compose_observed(model, &assembly.shape, &options, observe)
}

/// Puts the chosen parts of `sources` together ([`assemble`]) and composes them
/// ([`compose_assembly`]): the composition entry point for a model held in memory.
///
/// ```
/// use scores::compose::{compose_sources, ComposeOptions, Source};
/// use scores::model::Model;
/// use scores::structure::synthetic;
///
/// let model = Model::load(concat!(env!("CARGO_MANIFEST_DIR"), "/models/chair"))?;
/// let (a, b) = (synthetic::chair(true).to_shape("a"), synthetic::chair(false).to_shape("b"));
/// let sources = [
///     Source { parts: Some(vec![0, 1]), ..Source::whole(&a) }, // seat and back of a
///     Source { parts: Some(vec![2, 3, 4, 5]), ..Source::whole(&b) }, // legs of b
/// ];
/// let (assembly, composed) = compose_sources(&model, &sources, &ComposeOptions::default())?;
/// assert_eq!(assembly.shape.parts.len(), 6);
/// assert!(composed.log.len() >= 1 && composed.shape.parts.len() >= 5);
/// # Ok::<(), scores::Error>(())
/// ```
pub fn compose_sources(
    model: &dyn CompositionModel,
    sources: &[Source],
    options: &ComposeOptions,
) -> Result<(Assembly, Composition)> {
    let assembly = assemble(sources)?;
    let composition = compose_assembly(model, &assembly, options)?;
    Ok((assembly, composition))
}
