//! The models shipped with `scores`, compiled into the library (so an installed binary or a
//! Python wheel composes without the checkout): [`SHIPPED`], [`find`], and
//! [`Model::load_shipped`](super::Model::load_shipped) / [`Model::open`](super::Model::open).

use crate::error::Error;

/// A model inside the library: its files' contents and what it is.
#[derive(Debug, Clone, Copy)]
pub struct ShippedModel {
    /// The name that `--model` and [`Model::open`](super::Model::open) take.
    pub name: &'static str,
    /// The category of shapes it was trained on.
    pub category: &'static str,
    /// Its training data and the data's licence.
    pub trained_on: &'static str,
    /// `config.json` (with the weights' SHA-256, checked on loading).
    pub config: &'static str,
    /// `model.safetensors`.
    pub weights: &'static [u8],
    /// `eval.json`: its test-split metrics (`scores train --stage eval`).
    pub eval: &'static str,
}

macro_rules! shipped {
    ($name:literal, $category:literal, $trained_on:literal) => {
        ShippedModel {
            name: $name,
            category: $category,
            trained_on: $trained_on,
            config: include_str!(concat!(
                env!("CARGO_MANIFEST_DIR"),
                "/models/",
                $name,
                "/config.json"
            )),
            weights: include_bytes!(concat!(
                env!("CARGO_MANIFEST_DIR"),
                "/models/",
                $name,
                "/model.safetensors"
            )),
            eval: include_str!(concat!(
                env!("CARGO_MANIFEST_DIR"),
                "/models/",
                $name,
                "/eval.json"
            )),
        }
    };
}

/// Every shipped model (`models/NAME` in the repository).
pub const SHIPPED: &[ShippedModel] = &[
    shipped!(
        "chair",
        "chair",
        "GRASS chairs (box hierarchies of ShapeNet chairs from the GRASS release; ShapeNet terms: non-commercial research and education)"
    ),
    shipped!(
        "partnet-chair",
        "chair",
        "ShapeAssembly programs of PartNet chairs (PartNet, built on ShapeNet; ShapeNet terms: non-commercial research and education)"
    ),
    shipped!(
        "partnet-table",
        "table",
        "ShapeAssembly programs of PartNet tables (PartNet, built on ShapeNet; ShapeNet terms: non-commercial research and education)"
    ),
    shipped!(
        "partnet-storage",
        "storage",
        "ShapeAssembly programs of PartNet storage furniture (PartNet, built on ShapeNet; ShapeNet terms: non-commercial research and education)"
    ),
];

/// The shipped model called `name`.
pub fn find(name: &str) -> Option<&'static ShippedModel> {
    SHIPPED.iter().find(|m| m.name == name)
}

/// "a shipped model (chair, partnet-chair, ...)", for messages.
pub fn names_for_message() -> String {
    let names: Vec<&str> = SHIPPED.iter().map(|m| m.name).collect();
    format!("the name of a shipped model ({})", names.join(", "))
}

/// The error for a name that is no shipped model.
pub fn unknown(name: &str) -> Error {
    Error::invalid(
        format!("model {name:?}"),
        format!("is not {}", names_for_message()),
    )
}
