//! The shipped environment map and model (CC0, `renderer/assets/LICENSE.md`), built into the
//! binary: `arlight render` with no arguments works wherever the binary is, not only in a checkout.

use anyhow::Result;
use renderer::envmap::{self, Equirect};
use renderer::model::{self, Model};
use std::path::Path;

const COURTYARD_HDR: &[u8] = include_bytes!("../../renderer/assets/courtyard.hdr");
const BUNNY_GLB: &[u8] = include_bytes!("../../renderer/assets/pmndrs_bunny.glb");

/// What `--env` defaults to, as messages and reports name it.
pub const DEFAULT_ENV_NAME: &str = "courtyard.hdr (built in)";
/// What `--model` defaults to, as messages and reports name it.
pub const DEFAULT_MODEL_NAME: &str = "pmndrs_bunny.glb (built in)";

/// The map at `path`, or the built-in courtyard.
pub fn environment(path: Option<&Path>) -> Result<Equirect> {
    match path {
        Some(p) => envmap::load_equirect(p),
        None => envmap::decode_equirect(COURTYARD_HDR, DEFAULT_ENV_NAME, "hdr"),
    }
}

/// The model at `path`, or the built-in bunny.
pub fn model(path: Option<&Path>) -> Result<Model> {
    match path {
        Some(p) => model::load_model(p),
        None => model::load_model_from_slice(BUNNY_GLB, DEFAULT_MODEL_NAME, None),
    }
}
