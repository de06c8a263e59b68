//! arlight: image-based lighting and sphere-occlusion shadows for mobile AR, on Vulkan.
//!
//! One module per stage, in pipeline order:
//! - `environment`: an HDR map becomes the environment cube map and its MIP chain (compute);
//! - `convolve`: diffuse irradiance and GGX-prefiltered glossy reflection from that cube (compute);
//! - `forward`: the single tile-friendly render pass (background, object, tone mapping, resolve).
//!
//! Around them: `context` and `gpu` (the Vulkan plumbing), `envmap` and `model` (loading HDR maps
//! and glTF files), `reference` (the float64 ground truth every GPU stage is tested against) and
//! `render` (headless runs of the whole pipeline).

/// The ash version the renderer's handles come from, for callers that record commands.
pub use ash;

pub mod capture;
pub mod context;
pub mod convolve;
pub mod directions;
pub mod environment;
pub mod envmap;
pub mod forward;
pub mod frame;
pub mod gpu;
pub mod hugin;
pub mod model;
pub mod reference;
pub mod render;
pub mod sh;
pub mod shadow_reference;
pub mod shadows;
pub mod spheres;
pub mod swapchain;
pub mod virtual_phone;

/// Every stage in `shaders-glsl/`, compiled and reflected by build.rs: a `gpu::Shader` each (its
/// SPIR-V, bindings, push-constant size, local size), and `config`, the constants GLSL and Rust
/// share.
pub mod shaders {
    use crate::gpu::{Binding, Shader};
    include!(concat!(env!("OUT_DIR"), "/shaders.rs"));
}

/// The environment map `arlight render` uses when none is given (CC0, see assets/LICENSE.md).
pub fn default_environment_path() -> std::path::PathBuf {
    std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/courtyard.hdr")
}

/// The model `arlight render` uses when none is given (CC0, see assets/LICENSE.md).
pub fn default_model_path() -> std::path::PathBuf {
    std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/pmndrs_bunny.glb")
}
