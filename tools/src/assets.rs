//! The shipped environment map and model (CC0, `renderer/assets/LICENSE.md`), built into the
//! binary: `arlight render` with no arguments works wherever the binary is, not only in a checkout.

use anyhow::Context as _;
use anyhow::Result;
use renderer::envmap::{Equirect, EquirectFile};
use renderer::model::{self, Model};
use std::path::{Path, PathBuf};

const COURTYARD_HDR: &[u8] = include_bytes!("../../renderer/assets/courtyard.hdr");
const BUNNY_GLB: &[u8] = include_bytes!("../../renderer/assets/pmndrs_bunny.glb");

/// What `--env` defaults to, as messages and reports name it.
pub const DEFAULT_ENV_NAME: &str = "courtyard.hdr (built in)";
/// What `--model` defaults to, as messages and reports name it.
pub const DEFAULT_MODEL_NAME: &str = "pmndrs_bunny.glb (built in)";

/// The map at `path`, or the built-in courtyard, at its own size.
pub fn environment(path: Option<&Path>) -> Result<Equirect> {
    environment_file_header(path)?.decode(1)
}

/// The map at `path`, or the built-in courtyard, its header read: sizes can be chosen before it
/// is decoded ([`reduced`]).
pub fn environment_file_header(path: Option<&Path>) -> Result<EquirectFile<'static>> {
    match path {
        Some(p) => EquirectFile::open(p),
        None => EquirectFile::from_bytes(COURTYARD_HDR, DEFAULT_ENV_NAME, "hdr"),
    }
}

/// `file` decoded reduced `k`x, and the words that say so ("used as it is", "reduced 2x on load
/// to 4096x2048").
pub fn reduced(file: &EquirectFile, k: usize) -> Result<(Equirect, String)> {
    let eq = file.decode(k)?;
    let words = if k > 1 {
        format!("reduced {k}x on load to {}x{}", eq.width, eq.height)
    } else {
        "used as it is".to_string()
    };
    Ok((eq, words))
}

/// The model at `path`, or the built-in bunny. What the file has that is not drawn (optional
/// extensions, animations, points and lines) is said on stderr, one line each.
pub fn model(path: Option<&Path>) -> Result<Model> {
    let model = match path {
        Some(p) => model::load_model(p)?,
        None => model::load_model_from_slice(BUNNY_GLB, DEFAULT_MODEL_NAME, None)?,
    };
    for note in &model.notes {
        eprintln!("{}: note: {note}", model.name);
    }
    Ok(model)
}

/// `path`, or a file holding the built-in courtyard (written once into the temp folder), for what
/// takes a file name: the evaluations name their outputs after it, cmgen reads it.
pub fn environment_file(path: Option<&Path>) -> Result<PathBuf> {
    built_in_file(path, "courtyard.hdr", COURTYARD_HDR)
}

/// `path`, or a file holding the built-in bunny, as `environment_file`.
pub fn model_file(path: Option<&Path>) -> Result<PathBuf> {
    built_in_file(path, "pmndrs_bunny.glb", BUNNY_GLB)
}

fn built_in_file(path: Option<&Path>, name: &str, bytes: &[u8]) -> Result<PathBuf> {
    if let Some(p) = path {
        return Ok(p.to_path_buf());
    }
    let dir = std::env::temp_dir().join("arlight-built-in");
    let file = dir.join(name);
    let current = std::fs::metadata(&file).is_ok_and(|m| m.len() == bytes.len() as u64);
    if !current {
        std::fs::create_dir_all(&dir).with_context(|| format!("creating {}", dir.display()))?;
        // Written beside and renamed, so a concurrent run never reads half a file.
        let part = dir.join(format!("{name}.{}", std::process::id()));
        std::fs::write(&part, bytes).with_context(|| format!("writing {}", part.display()))?;
        std::fs::rename(&part, &file).with_context(|| format!("writing {}", file.display()))?;
    }
    Ok(file)
}
