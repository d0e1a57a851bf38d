//! Datasets on disk: the model, atomic saves, schema validation, loaders and the plantcentroids
//! layout (DESIGN §3).

pub mod io;
pub mod model;

pub use model::*;
