//! glTF 2.0 loader (CPU only): one flat, placed, triangle-list mesh per file.
//!
//! Every mesh of the scene is baked into world space (node hierarchy applied), concatenated into
//! one vertex and one index buffer, and split into [`Primitive`] draw ranges, one per glTF
//! primitive, each with a metallic-roughness [`Material`]. The result is then placed for AR (see
//! [`DEFAULT_OBJECT_HEIGHT`]).
//!
//! Section numbers cite the glTF 2.0 specification (Khronos, version 2.0.1).
//!
//! Robustness: the `gltf` crate trusts its input in places (its accessor reader hits `unreachable!` on
//! a float index buffer and guards strides only with debug assertions, its importer unwraps
//! percent-decoding), so this module checks every accessor, buffer view, image and URI itself before
//! handing it over. Any failure is an `anyhow` error whose message starts with the file's name.

use anyhow::{anyhow, bail, ensure, Context, Result};
use glam::{Mat3, Mat4, Vec3};
use gltf::accessor::{DataType, Dimensions};
use gltf::mesh::{Mode, Semantic};
use std::collections::HashMap;
use std::path::Path;

/// One vertex as the GPU reads it (48 bytes, no padding).
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Vertex {
    pub position: [f32; 3],
    pub normal: [f32; 3],
    /// TEXCOORD_0, or zeros when the primitive has none.
    pub uv: [f32; 2],
    /// xyz = tangent, w = ±1 handedness (bitangent = cross(normal, tangent.xyz) · w, §3.7.2.1).
    /// All zeros when the file has no tangents: the shader then derives a frame from screen-space
    /// derivatives.
    pub tangent: [f32; 4],
}

/// A decoded image, always RGBA8, rows top to bottom.
#[derive(Clone, Debug)]
pub struct Texture {
    pub width: u32,
    pub height: u32,
    pub rgba8: Vec<u8>,
    /// true for colour data (base colour, emissive: sRGB per §3.9.2 and §3.9.3), false for data
    /// textures (metallic-roughness, normal, occlusion: linear).
    pub srgb: bool,
    pub name: String,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum AlphaMode {
    Opaque,
    Mask,
    Blend,
}

/// The core glTF metallic-roughness material (§3.9). Texture fields index `Model::textures`.
#[derive(Clone, Debug)]
pub struct Material {
    pub name: String,
    pub base_color_factor: [f32; 4],
    pub metallic_factor: f32,
    pub roughness_factor: f32,
    pub emissive_factor: [f32; 3],
    pub normal_scale: f32,
    pub occlusion_strength: f32,
    pub alpha_mode: AlphaMode,
    pub alpha_cutoff: f32,
    pub double_sided: bool,
    pub base_color_texture: Option<usize>,
    pub metallic_roughness_texture: Option<usize>,
    pub normal_texture: Option<usize>,
    pub occlusion_texture: Option<usize>,
    pub emissive_texture: Option<usize>,
}

impl Default for Material {
    /// The schema defaults of `material` and `pbrMetallicRoughness`; also §3.9.6's "default
    /// material", drawn for primitives that name none.
    fn default() -> Self {
        Material {
            name: "default".to_owned(),
            base_color_factor: [1.0; 4],
            metallic_factor: 1.0,
            roughness_factor: 1.0,
            emissive_factor: [0.0; 3],
            normal_scale: 1.0,
            occlusion_strength: 1.0,
            alpha_mode: AlphaMode::Opaque,
            alpha_cutoff: 0.5,
            double_sided: false,
            base_color_texture: None,
            metallic_roughness_texture: None,
            normal_texture: None,
            occlusion_texture: None,
            emissive_texture: None,
        }
    }
}

/// A draw range of `Model::indices` (a triangle list) with one material (index into `Model::materials`).
#[derive(Clone, Copy, Debug)]
pub struct Primitive {
    pub first_index: u32,
    pub index_count: u32,
    pub material: usize,
}

#[derive(Clone, Debug)]
pub struct Model {
    pub name: String,
    pub vertices: Vec<Vertex>,
    /// Triangle list; front faces are counter-clockwise (§3.7.2.1), also under mirroring nodes.
    pub indices: Vec<u32>,
    pub primitives: Vec<Primitive>,
    pub materials: Vec<Material>,
    pub textures: Vec<Texture>,
    /// Axis-aligned bounds after placement: min y = 0, centred on x = z = 0.
    pub bounds_min: [f32; 3],
    pub bounds_max: [f32; 3],
    pub triangle_count: usize,
    /// Primitives not drawn because their mode is points or lines.
    pub skipped_primitives: usize,
}

/// Placement rule: the model is scaled uniformly so that the largest side of its bounding box is
/// this long (metres, glTF's unit, §3.4), whatever its authored size. A file's own scale is not
/// reliable (the Duck is 1.6 m, the WaterBottle 0.26 m, the scanned bunny 0.15 m), and fixing the
/// largest side (not the height) keeps flat, wide objects from growing past a table top.
pub const DEFAULT_OBJECT_HEIGHT: f32 = 0.3;

/// Reads and loads a `.glb` or `.gltf` file; external files resolve relative to its folder.
pub fn load_model(path: &Path) -> Result<Model> {
    let name = path.display().to_string();
    let bytes = std::fs::read(path).map_err(|e| anyhow!("{name}: cannot read file: {e}"))?;
    load_model_from_slice(&bytes, &name, path.parent())
}

/// Loads GLB or glTF JSON bytes. `name` is used for `Model::name` and in every error message;
/// `base_dir` resolves external buffer and image files (without it only GLB and data URIs work).
pub fn load_model_from_slice(bytes: &[u8], name: &str, base_dir: Option<&Path>) -> Result<Model> {
    // Flatten the context chain into the message so that `{}` alone names both file and cause.
    load(bytes, name, base_dir).map_err(|e| anyhow!("{name}: {e:#}"))
}

fn load(bytes: &[u8], name: &str, base_dir: Option<&Path>) -> Result<Model> {
    // GLB header: magic, version, total length. gltf computes `length - 12` unchecked.
    if bytes.starts_with(b"glTF") {
        let declared = bytes
            .get(8..12)
            .and_then(|b| b.try_into().ok())
            .map_or(0, u32::from_le_bytes);
        if declared < 12 || declared as usize > bytes.len() {
            bail!(
                "truncated or corrupt GLB: {} bytes, header declares {declared}",
                bytes.len()
            );
        }
    }
    let gltf::Gltf { document, blob } = gltf::Gltf::from_slice_without_validation(bytes)
        .context("not a readable glTF or GLB file")?;

    // §3.12: an extension in extensionsRequired is one the asset cannot be drawn correctly without.
    // We implement core glTF 2.0 only, so any required extension is fatal (the gltf crate's own
    // validation would reject unknown ones too, but without naming them). Optional ones are ignored.
    let required: Vec<&str> = document.extensions_required().collect();
    if !required.is_empty() {
        bail!(
            "requires unsupported glTF extension(s): {}",
            required.join(", ")
        );
    }

    // gltf's validation indexes `accessors[POSITION]` before checking it: check it first.
    let json = document.into_json();
    for mesh in &json.meshes {
        for prim in &mesh.primitives {
            let position = gltf::json::validation::Checked::Valid(Semantic::Positions);
            if let Some(index) = prim.attributes.get(&position) {
                if index.value() >= json.accessors.len() {
                    bail!("POSITION accessor {} does not exist", index.value());
                }
            }
        }
    }
    let doc = gltf::Document::from_json(json)?; // "invalid glTF: <path>: <problem>"

    let mut loader = Loader {
        doc: &doc,
        buffers: load_buffers(&doc, blob, base_dir)?,
        base_dir,
        materials: HashMap::new(),
        textures: HashMap::new(),
        model: Model {
            name: name.to_owned(),
            vertices: Vec::new(),
            indices: Vec::new(),
            primitives: Vec::new(),
            materials: Vec::new(),
            textures: Vec::new(),
            bounds_min: [0.0; 3],
            bounds_max: [0.0; 3],
            triangle_count: 0,
            skipped_primitives: 0,
        },
    };
    loader.add_scene()?;
    let mut model = loader.model;
    if model.triangle_count == 0 {
        bail!(
            "no triangles to draw ({} point or line primitive(s) skipped)",
            model.skipped_primitives
        );
    }
    place(&mut model)?;
    Ok(model)
}

fn load_buffers(
    doc: &gltf::Document,
    mut blob: Option<Vec<u8>>,
    base_dir: Option<&Path>,
) -> Result<Vec<Vec<u8>>> {
    let mut buffers = Vec::new();
    for buffer in doc.buffers() {
        let i = buffer.index();
        let data = match buffer.source() {
            // GLB: only the first buffer may refer to the BIN chunk.
            gltf::buffer::Source::Bin => blob
                .take()
                .ok_or_else(|| anyhow!("buffer {i}: GLB has no BIN chunk"))?,
            gltf::buffer::Source::Uri(uri) => {
                read_uri(uri, base_dir).with_context(|| format!("buffer {i}"))?
            }
        };
        if data.len() < buffer.length() {
            bail!(
                "buffer {i} has {} bytes, {} declared (truncated file?)",
                data.len(),
                buffer.length()
            );
        }
        buffers.push(data);
    }
    Ok(buffers)
}

/// A glTF URI (buffers §3.6.1, images §3.8.2): a base64 data URI or a relative, percent-encoded path.
fn read_uri(uri: &str, base_dir: Option<&Path>) -> Result<Vec<u8>> {
    if uri.starts_with("data:") {
        // gltf's importer decodes base64 data URIs; it does not need a base folder for them.
        let source = gltf::buffer::Source::Uri(uri);
        let data = gltf::buffer::Data::from_source(source, None).context("bad data URI")?;
        return Ok(data.0);
    }
    if uri.contains(':') {
        bail!("unsupported URI '{uri}' (only relative paths and data URIs)");
    }
    let dir =
        base_dir.ok_or_else(|| anyhow!("'{uri}' is an external file but no folder was given"))?;
    let relative = percent_decode(uri).ok_or_else(|| anyhow!("bad percent-encoding in '{uri}'"))?;
    let path = dir.join(relative);
    std::fs::read(&path).with_context(|| format!("cannot read {}", path.display()))
}

fn percent_decode(s: &str) -> Option<String> {
    let mut out = Vec::with_capacity(s.len());
    let mut bytes = s.bytes();
    while let Some(b) = bytes.next() {
        if b == b'%' {
            let hex = [bytes.next()?, bytes.next()?];
            out.push(u8::from_str_radix(std::str::from_utf8(&hex).ok()?, 16).ok()?);
        } else {
            out.push(b);
        }
    }
    String::from_utf8(out).ok()
}

fn view_bytes<'b>(view: &gltf::buffer::View, buffers: &'b [Vec<u8>]) -> Result<&'b [u8]> {
    let end = view.offset().checked_add(view.length());
    buffers
        .get(view.buffer().index())
        .and_then(|data| data.get(view.offset()..end?))
        .ok_or_else(|| anyhow!("bufferView {} lies outside its buffer", view.index()))
}

/// Checks what gltf's reader assumes: the component type and shape we read it as, no sparse storage
/// (not supported here), a stride of at least one element, and every element inside the view.
fn check_accessor(
    acc: &gltf::Accessor,
    types: &[DataType],
    dims: Dimensions,
    buffers: &[Vec<u8>],
) -> Result<usize> {
    let i = acc.index();
    if !types.contains(&acc.data_type()) || acc.dimensions() != dims {
        bail!(
            "accessor {i} is {:?} {:?}, expected {types:?} {dims:?}",
            acc.data_type(),
            acc.dimensions()
        );
    }
    if acc.sparse().is_some() {
        bail!("accessor {i} is sparse (not supported)");
    }
    let view = acc
        .view()
        .ok_or_else(|| anyhow!("accessor {i} has no bufferView"))?;
    let (count, size) = (acc.count(), acc.size());
    let stride = view.stride().unwrap_or(size);
    let end = count
        .checked_sub(1)
        .and_then(|n| n.checked_mul(stride))
        .and_then(|n| n.checked_add(size))
        .and_then(|n| n.checked_add(acc.offset()));
    if stride < size || !matches!(end, Some(end) if end <= view.length()) {
        bail!("accessor {i} (count {count}, stride {stride}) does not fit its bufferView");
    }
    view_bytes(&view, buffers)?;
    Ok(count)
}

/// One primitive's data in its mesh's own space, as a triangle list.
struct Geometry {
    positions: Vec<Vec3>,
    normals: Vec<Vec3>,
    tangents: Option<Vec<[f32; 4]>>,
    uvs: Option<Vec<[f32; 2]>>,
    triangles: Vec<[u32; 3]>,
}

fn read_geometry(prim: &gltf::Primitive, buffers: &[Vec<u8>]) -> Result<Geometry> {
    const FLOAT: &[DataType] = &[DataType::F32];
    const UV: &[DataType] = &[DataType::F32, DataType::U8, DataType::U16]; // ints: normalized
    const INDEX: &[DataType] = &[DataType::U8, DataType::U16, DataType::U32];
    let reader = prim.reader(|b| buffers.get(b.index()).map(Vec::as_slice));
    // After check_accessor the reader cannot come back empty; if it does, that is still an error.
    let lost = || anyhow!("accessor data missing");
    let vertex_count = prim.get(&Semantic::Positions).map(|acc| acc.count());
    let has = |semantic: Semantic, types: &[DataType], dims: Dimensions| -> Result<bool> {
        let Some(acc) = prim.get(&semantic) else {
            return Ok(false);
        };
        let label = semantic.to_string(); // "POSITION", "TEXCOORD_0", ...
        let n = check_accessor(&acc, types, dims, buffers).context(label.clone())?;
        ensure!(
            Some(n) == vertex_count,
            "{label} count {n} differs from POSITION's"
        );
        Ok(true)
    };

    ensure!(
        has(Semantic::Positions, FLOAT, Dimensions::Vec3)?,
        "no POSITION"
    );
    let positions: Vec<Vec3> = reader
        .read_positions()
        .ok_or_else(lost)?
        .map(Vec3::from)
        .collect();
    let indices: Vec<u32> = match prim.indices() {
        Some(acc) => {
            check_accessor(&acc, INDEX, Dimensions::Scalar, buffers).context("indices")?;
            reader.read_indices().ok_or_else(lost)?.into_u32().collect()
        }
        None => (0..positions.len() as u32).collect(),
    };
    if let Some(bad) = indices.iter().find(|&&i| i as usize >= positions.len()) {
        bail!("index {bad} out of range ({} vertices)", positions.len());
    }
    let triangles = triangle_list(prim.mode(), &indices);

    // §3.7.2.1 asks for flat normals when NORMAL is missing, and then to ignore TANGENT. We compute
    // smooth ones instead (objects without normals are mostly smooth scans), and drop TANGENT.
    let (normals, tangents) = if has(Semantic::Normals, FLOAT, Dimensions::Vec3)? {
        let normals = reader
            .read_normals()
            .ok_or_else(lost)?
            .map(Vec3::from)
            .collect();
        let tangents = match has(Semantic::Tangents, FLOAT, Dimensions::Vec4)? {
            true => Some(reader.read_tangents().ok_or_else(lost)?.collect()),
            false => None,
        };
        (normals, tangents)
    } else {
        (smooth_normals(&positions, &triangles), None)
    };
    let uvs = match has(Semantic::TexCoords(0), UV, Dimensions::Vec2)? {
        true => Some(
            reader
                .read_tex_coords(0)
                .ok_or_else(lost)?
                .into_f32()
                .collect(),
        ),
        false => None,
    };
    Ok(Geometry {
        positions,
        normals,
        tangents,
        uvs,
        triangles,
    })
}

/// §3.7.2.1 primitive topologies as triangle lists, keeping the spec's vertex order (and so winding):
/// strips p_i = {v_i, v_(i+1+i%2), v_(i+2-i%2)}, fans p_i = {v_(i+1), v_(i+2), v_0}.
fn triangle_list(mode: Mode, idx: &[u32]) -> Vec<[u32; 3]> {
    match mode {
        Mode::Triangles => idx.chunks_exact(3).map(|t| [t[0], t[1], t[2]]).collect(),
        Mode::TriangleStrip => idx
            .windows(3)
            .enumerate()
            .map(|(i, w)| {
                if i % 2 == 0 {
                    [w[0], w[1], w[2]]
                } else {
                    [w[0], w[2], w[1]]
                }
            })
            .collect(),
        Mode::TriangleFan => match idx.split_first() {
            Some((&first, rest)) => rest.windows(2).map(|w| [w[0], w[1], first]).collect(),
            None => Vec::new(),
        },
        Mode::Points | Mode::Lines | Mode::LineLoop | Mode::LineStrip => Vec::new(),
    }
}

/// Area-weighted vertex normals: each triangle adds its unnormalized cross product (|c| = 2 × area).
/// Indices were checked against `positions.len()` by the caller.
fn smooth_normals(positions: &[Vec3], triangles: &[[u32; 3]]) -> Vec<Vec3> {
    let mut sums = vec![Vec3::ZERO; positions.len()];
    for &[a, b, c] in triangles {
        let (a, b, c) = (a as usize, b as usize, c as usize);
        let n = (positions[b] - positions[a]).cross(positions[c] - positions[a]);
        for v in [a, b, c] {
            sums[v] += n;
        }
    }
    sums.into_iter().map(|n| n.normalize_or(Vec3::Y)).collect()
}

struct Loader<'a> {
    doc: &'a gltf::Document,
    buffers: Vec<Vec<u8>>,
    base_dir: Option<&'a Path>,
    materials: HashMap<Option<usize>, usize>, // glTF material index (None: default) → ours
    textures: HashMap<(usize, bool), usize>,  // (glTF image, sRGB) → ours
    model: Model,
}

impl Loader<'_> {
    /// The default scene, else scene 0, else every root node (§3.5.1 leaves the choice to us).
    fn add_scene(&mut self) -> Result<()> {
        let doc = self.doc;
        let roots: Vec<gltf::Node> = match doc.default_scene().or_else(|| doc.scenes().next()) {
            Some(scene) => scene.nodes().collect(),
            None => {
                let mut is_child = vec![false; doc.nodes().len()];
                for child in doc.nodes().flat_map(|n| n.children()) {
                    if let Some(flag) = is_child.get_mut(child.index()) {
                        *flag = true;
                    }
                }
                doc.nodes()
                    .filter(|n| !is_child.get(n.index()).copied().unwrap_or(true))
                    .collect()
            }
        };
        // Depth first with an explicit stack; §3.5.2 requires disjoint trees, so a node seen twice
        // means a cycle or a shared child: refuse it rather than recurse forever.
        let mut visited = vec![false; doc.nodes().len()];
        let mut stack: Vec<(gltf::Node, Mat4)> = roots
            .into_iter()
            .rev()
            .map(|n| (n, Mat4::IDENTITY))
            .collect();
        while let Some((node, parent)) = stack.pop() {
            match visited.get_mut(node.index()) {
                Some(seen) if !*seen => *seen = true,
                _ => bail!("node {} appears twice in the hierarchy", node.index()),
            }
            // §3.5.3: local = matrix, or T · R · S; world = parent · local.
            let world = parent * Mat4::from_cols_array_2d(&node.transform().matrix());
            if let Some(mesh) = node.mesh() {
                for prim in mesh.primitives() {
                    self.add_primitive(&prim, &world).with_context(|| {
                        format!("mesh {} primitive {}", mesh.index(), prim.index())
                    })?;
                }
            }
            let children: Vec<gltf::Node> = node.children().collect();
            stack.extend(children.into_iter().rev().map(|c| (c, world)));
        }
        Ok(())
    }

    fn add_primitive(&mut self, prim: &gltf::Primitive, world: &Mat4) -> Result<()> {
        if !matches!(
            prim.mode(),
            Mode::Triangles | Mode::TriangleStrip | Mode::TriangleFan
        ) {
            self.model.skipped_primitives += 1;
            return Ok(());
        }
        let geometry = read_geometry(prim, &self.buffers)?;
        if geometry.triangles.is_empty() {
            return Ok(());
        }
        let material = self.material_index(prim.material())?;

        let linear = Mat3::from_mat4(*world);
        let normal_matrix = linear.inverse().transpose();
        // §3.7.2.1: a negative determinant makes the node's front faces clockwise; swapping two
        // vertices of every triangle restores counter-clockwise. A mirror also reverses the tangent
        // frame's handedness, so w flips with it (otherwise normal maps would invert their bitangent).
        let mirrored = linear.determinant() < 0.0;
        let handedness = if mirrored { -1.0 } else { 1.0 };

        let base = self.model.vertices.len();
        let total = base + geometry.positions.len();
        let (Ok(base_u32), Ok(_)) = (u32::try_from(base), u32::try_from(total)) else {
            bail!("more than 2^32 vertices");
        };
        for (i, &p) in geometry.positions.iter().enumerate() {
            let position = world.transform_point3(p);
            if !position.is_finite() {
                bail!("vertex {i} has a NaN or infinite position");
            }
            let normal = geometry
                .normals
                .get(i)
                .map_or(Vec3::Y, |&n| (normal_matrix * n).normalize_or(Vec3::Y));
            let tangent = match geometry.tangents.as_ref().and_then(|t| t.get(i)) {
                Some(&[x, y, z, w]) => match (linear * Vec3::new(x, y, z)).normalize_or_zero() {
                    Vec3::ZERO => [0.0; 4],
                    t => [
                        t.x,
                        t.y,
                        t.z,
                        if w < 0.0 { -handedness } else { handedness },
                    ],
                },
                None => [0.0; 4],
            };
            let uv = geometry
                .uvs
                .as_ref()
                .and_then(|uvs| uvs.get(i))
                .copied()
                .unwrap_or([0.0; 2]);
            self.model.vertices.push(Vertex {
                position: position.into(),
                normal: normal.into(),
                uv,
                tangent,
            });
        }

        let first_index =
            u32::try_from(self.model.indices.len()).context("more than 2^32 indices")?;
        for &[a, b, c] in &geometry.triangles {
            let triangle = if mirrored { [a, c, b] } else { [a, b, c] };
            self.model.indices.extend(triangle.map(|i| i + base_u32));
        }
        self.model.triangle_count += geometry.triangles.len();
        let index_count =
            u32::try_from(geometry.triangles.len() * 3).context("more than 2^32 indices")?;
        self.model.primitives.push(Primitive {
            first_index,
            index_count,
            material,
        });
        Ok(())
    }

    fn material_index(&mut self, material: gltf::Material) -> Result<usize> {
        let key = material.index();
        if let Some(&index) = self.materials.get(&key) {
            return Ok(index);
        }
        let converted = match key {
            Some(i) => self
                .convert_material(&material)
                .with_context(|| format!("material {i}"))?,
            None => Material::default(),
        };
        self.model.materials.push(converted);
        let index = self.model.materials.len() - 1;
        self.materials.insert(key, index);
        Ok(index)
    }

    fn convert_material(&mut self, m: &gltf::Material) -> Result<Material> {
        use gltf::material::AlphaMode as A;
        let pbr = m.pbr_metallic_roughness();
        // Only TEXCOORD_0 is loaded (Vertex::uv): a texture whose texCoord names another set is
        // sampled with set 0 anyway; it may look wrong but is not an error.
        let (normal, occlusion) = (m.normal_texture(), m.occlusion_texture());
        let mr = pbr.metallic_roughness_texture();
        let mut texture =
            |t: Option<gltf::Texture>, srgb| t.map(|t| self.texture(&t, srgb)).transpose();
        Ok(Material {
            name: m.name().map_or_else(
                || format!("material {}", m.index().unwrap_or(0)),
                str::to_owned,
            ),
            base_color_factor: pbr.base_color_factor(),
            metallic_factor: pbr.metallic_factor(),
            roughness_factor: pbr.roughness_factor(),
            emissive_factor: m.emissive_factor(),
            normal_scale: normal.as_ref().map_or(1.0, |t| t.scale()),
            occlusion_strength: occlusion.as_ref().map_or(1.0, |t| t.strength()),
            alpha_mode: match m.alpha_mode() {
                A::Opaque => AlphaMode::Opaque,
                A::Mask => AlphaMode::Mask,
                A::Blend => AlphaMode::Blend,
            },
            alpha_cutoff: m.alpha_cutoff().unwrap_or(0.5),
            double_sided: m.double_sided(),
            base_color_texture: texture(pbr.base_color_texture().map(|t| t.texture()), true)?,
            metallic_roughness_texture: texture(mr.map(|t| t.texture()), false)?,
            normal_texture: texture(normal.map(|t| t.texture()), false)?,
            occlusion_texture: texture(occlusion.map(|t| t.texture()), false)?,
            emissive_texture: texture(m.emissive_texture().map(|t| t.texture()), true)?,
        })
    }

    fn texture(&mut self, texture: &gltf::Texture, srgb: bool) -> Result<usize> {
        let image = texture.source().index();
        if let Some(&index) = self.textures.get(&(image, srgb)) {
            return Ok(index);
        }
        let (width, height, rgba8) = self
            .decode_image(image)
            .with_context(|| format!("image {image}"))?;
        let name = self
            .doc
            .images()
            .nth(image)
            .and_then(|i| i.name())
            .map(str::to_owned);
        let name = name.unwrap_or_else(|| format!("image {image}"));
        self.model.textures.push(Texture {
            width,
            height,
            rgba8,
            srgb,
            name,
        });
        let index = self.model.textures.len() - 1;
        self.textures.insert((image, srgb), index);
        Ok(index)
    }

    /// §3.8.2: the image lives in a bufferView or behind a URI. PNG and JPEG are the core formats;
    /// the format is taken from the bytes. 16-bit and grey images are converted to 8-bit RGBA.
    fn decode_image(&self, index: usize) -> Result<(u32, u32, Vec<u8>)> {
        let json = self
            .doc
            .as_json()
            .images
            .get(index)
            .ok_or_else(|| anyhow!("missing"))?;
        let from_uri;
        let encoded: &[u8] = match (&json.buffer_view, &json.uri) {
            (Some(view), _) => {
                let view = self
                    .doc
                    .views()
                    .nth(view.value())
                    .ok_or_else(|| anyhow!("no such bufferView"))?;
                view_bytes(&view, &self.buffers)?
            }
            (None, Some(uri)) => {
                from_uri = read_uri(uri, self.base_dir)?;
                &from_uri
            }
            (None, None) => bail!("neither uri nor bufferView"),
        };
        let rgba = image::load_from_memory(encoded)
            .context("cannot decode")?
            .to_rgba8();
        if rgba.width() == 0 || rgba.height() == 0 {
            bail!("empty image");
        }
        Ok((rgba.width(), rgba.height(), rgba.into_raw()))
    }
}

/// Applies the [`DEFAULT_OBJECT_HEIGHT`] rule, then stands the model on y = 0 centred on x = z = 0.
/// The scale is uniform and positive, so normals and tangents stay as they are.
fn place(model: &mut Model) -> Result<()> {
    let (min, max) = bounds(&model.vertices);
    let largest = (max - min).max_element();
    if !(largest > 0.0 && largest.is_finite()) {
        bail!("degenerate model: its bounding box has zero (or infinite) extent");
    }
    let scale = DEFAULT_OBJECT_HEIGHT / largest;
    let anchor = Vec3::new(0.5 * (min.x + max.x), min.y, 0.5 * (min.z + max.z));
    for v in &mut model.vertices {
        v.position = ((Vec3::from(v.position) - anchor) * scale).into();
    }
    let (min, max) = bounds(&model.vertices);
    model.bounds_min = min.into();
    model.bounds_max = max.into();
    Ok(())
}

fn bounds(vertices: &[Vertex]) -> (Vec3, Vec3) {
    let start = (Vec3::splat(f32::INFINITY), Vec3::splat(f32::NEG_INFINITY));
    vertices.iter().fold(start, |(lo, hi), v| {
        (lo.min(v.position.into()), hi.max(v.position.into()))
    })
}

/// A UV sphere (already placed: no `place` step), for tests and comparison renders such as the
/// seed's Fig. 4.
pub fn uv_sphere(
    centre: Vec3,
    radius: f32,
    rings: u32,
    segments: u32,
    material: Material,
) -> Model {
    let mut vertices = Vec::new();
    for r in 0..=rings {
        let theta = std::f32::consts::PI * r as f32 / rings as f32;
        for s in 0..=segments {
            let phi = 2.0 * std::f32::consts::PI * s as f32 / segments as f32;
            let n = glam::Vec3::new(
                theta.sin() * phi.cos(),
                theta.cos(),
                -theta.sin() * phi.sin(),
            );
            vertices.push(Vertex {
                position: (centre + radius * n).to_array(),
                normal: n.to_array(),
                uv: [s as f32 / segments as f32, r as f32 / rings as f32],
                tangent: [0.0; 4],
            });
        }
    }
    let mut indices = Vec::new();
    let row = segments + 1;
    for r in 0..rings {
        for s in 0..segments {
            let (a, b) = (r * row + s, (r + 1) * row + s);
            // Counter-clockwise seen from outside.
            indices.extend_from_slice(&[a, b, a + 1, a + 1, b, b + 1]);
        }
    }
    let triangle_count = indices.len() / 3;
    Model {
        name: "uv sphere".into(),
        vertices,
        primitives: vec![Primitive {
            first_index: 0,
            index_count: indices.len() as u32,
            material: 0,
        }],
        indices,
        materials: vec![material],
        textures: Vec::new(),
        bounds_min: (centre - glam::Vec3::splat(radius)).to_array(),
        bounds_max: (centre + glam::Vec3::splat(radius)).to_array(),
        triangle_count,
        skipped_primitives: 0,
    }
}

/// `model` with `extra` appended (its vertices, indices, primitives, materials and textures
/// re-indexed after the model's): one scene for one render, e.g. a model with its sphere set
/// overlaid (the seed's Fig. 1).
pub fn merged(model: &Model, extra: &Model) -> Model {
    let mut out = model.clone();
    let (v0, i0) = (out.vertices.len() as u32, out.indices.len() as u32);
    let (m0, t0) = (out.materials.len(), out.textures.len());
    out.vertices.extend_from_slice(&extra.vertices);
    out.indices.extend(extra.indices.iter().map(|i| i + v0));
    out.primitives
        .extend(extra.primitives.iter().map(|p| Primitive {
            first_index: p.first_index + i0,
            index_count: p.index_count,
            material: p.material + m0,
        }));
    let shift = |t: Option<usize>| t.map(|t| t + t0);
    out.materials
        .extend(extra.materials.iter().map(|m| Material {
            base_color_texture: shift(m.base_color_texture),
            metallic_roughness_texture: shift(m.metallic_roughness_texture),
            normal_texture: shift(m.normal_texture),
            occlusion_texture: shift(m.occlusion_texture),
            emissive_texture: shift(m.emissive_texture),
            ..m.clone()
        }));
    out.textures.extend(extra.textures.iter().cloned());
    for k in 0..3 {
        out.bounds_min[k] = out.bounds_min[k].min(extra.bounds_min[k]);
        out.bounds_max[k] = out.bounds_max[k].max(extra.bounds_max[k]);
    }
    out.triangle_count += extra.triangle_count;
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::path::PathBuf;

    fn data_dir() -> PathBuf {
        let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../shared/data");
        assert!(
            dir.is_dir(),
            "test data missing: expected the shared data folder at {}",
            dir.display()
        );
        dir
    }

    fn load_shared(file: &str) -> Model {
        let path = data_dir().join("models").join(file);
        load_model(&path).unwrap_or_else(|e| panic!("{e:#}"))
    }

    /// Index ranges, placement rule and bounds of any loaded model.
    fn check_model(m: &Model) {
        assert_eq!(m.indices.len(), 3 * m.triangle_count);
        assert!(m.indices.iter().all(|&i| (i as usize) < m.vertices.len()));
        let drawn: u32 = m.primitives.iter().map(|p| p.index_count).sum();
        assert_eq!(drawn as usize, m.indices.len());
        assert!(m.primitives.iter().all(|p| p.material < m.materials.len()));
        let (min, max) = bounds(&m.vertices);
        assert_eq!(
            (<[f32; 3]>::from(min), <[f32; 3]>::from(max)),
            (m.bounds_min, m.bounds_max)
        );
        assert!(min.y.abs() < 1e-6, "min y {}", min.y);
        assert!(((max - min).max_element() - DEFAULT_OBJECT_HEIGHT).abs() < 1e-6);
        assert!(
            (min.x + max.x).abs() < 1e-6 && (min.z + max.z).abs() < 1e-6,
            "not centred"
        );
        for t in &m.textures {
            assert!(
                t.width > 0 && t.height > 0 && t.rgba8.len() == (t.width * t.height * 4) as usize
            );
        }
    }

    #[test]
    fn duck_loads_with_its_srgb_texture() {
        let m = load_shared("Duck_threejs_reexport.glb");
        check_model(&m);
        assert_eq!(m.triangle_count, 4_212);
        assert_eq!(m.textures.len(), 1);
        assert!(m.textures[0].srgb);
        assert_eq!(
            m.materials[m.primitives[0].material].base_color_texture,
            Some(0)
        );
    }

    #[test]
    fn water_bottle_loads_with_pbr_textures() {
        let m = load_shared("WaterBottle_blender_reexport.glb");
        check_model(&m);
        assert_eq!(m.triangle_count, 6_886);
        // Base colour (sRGB), ORM shared by metallic-roughness and occlusion (linear), normal (linear).
        assert_eq!(m.textures.len(), 3);
        let mat = &m.materials[m.primitives[0].material];
        let srgb = |t: Option<usize>| m.textures[t.expect("texture")].srgb;
        assert!(srgb(mat.base_color_texture));
        assert!(!srgb(mat.metallic_roughness_texture) && !srgb(mat.normal_texture));
        assert_eq!(mat.metallic_roughness_texture, mat.occlusion_texture);
    }

    #[test]
    fn bunny_loads() {
        let m = load_shared("pmndrs_bunny.glb");
        check_model(&m);
        assert_eq!(m.triangle_count, 5_648);
        assert_eq!(m.materials[0].alpha_mode, AlphaMode::Blend);
        assert!(m.materials[0].double_sided);
    }

    #[test]
    fn draco_is_refused_by_name() {
        let err =
            load_model(&data_dir().join("models/negative/pmndrs_bunny_draco.glb")).unwrap_err();
        let msg = err.to_string();
        assert!(
            msg.contains("KHR_draco_mesh_compression") && msg.contains("pmndrs_bunny_draco.glb"),
            "{msg}"
        );
    }

    #[test]
    fn truncated_corrupt_and_garbage_input_errors_without_panic() {
        let bytes = std::fs::read(data_dir().join("models/Duck_threejs_reexport.glb")).unwrap();
        let msg = load_model_from_slice(&bytes[..bytes.len() / 2], "half.glb", None)
            .unwrap_err()
            .to_string();
        assert!(msg.contains("half.glb"), "{msg}");
        let msg = load_model_from_slice(b"\x00 not a model \xff", "junk.bin", None)
            .unwrap_err()
            .to_string();
        assert!(msg.contains("junk.bin"), "{msg}");
        for cut in [0, 3, 4, 11, 12, 19, 20, 100, 1000] {
            assert!(load_model_from_slice(&bytes[..cut], "cut", None).is_err());
        }
        // Overwrite bytes across the JSON chunk and the start of BIN: any result, but no panic.
        for at in (12..3000).step_by(7) {
            for value in [b'0', b'9', b'-', b'"', 0xff] {
                let mut b = bytes.clone();
                b[at] = value;
                let _ = load_model_from_slice(&b, "fuzz", None);
            }
        }
    }

    fn base64(bytes: &[u8]) -> String {
        const ABC: &[u8] = b"ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
        let mut out = String::new();
        for c in bytes.chunks(3) {
            let get = |i: usize| c.get(i).copied().unwrap_or(0) as u32;
            let n = get(0) << 16 | get(1) << 8 | get(2);
            for k in 0..4 {
                out.push(if k <= c.len() {
                    ABC[(n >> (18 - 6 * k)) as usize & 63] as char
                } else {
                    '='
                });
            }
        }
        out
    }

    /// A one-triangle glTF: accessors 0 POSITION (0,0,0) (1,0,0) (0,1,0), 1 NORMAL +z, 2 TANGENT +x w=1,
    /// 3 indices [0,1,2], 4 indices [0,1,7]. `primitives`, `nodes` and the scene's `roots` are JSON.
    fn tiny_gltf(primitives: &str, nodes: &str, roots: &str) -> Vec<u8> {
        let mut bin = Vec::new();
        let floats = [
            0., 0., 0., 1., 0., 0., 0., 1., 0., 0., 0., 1., 0., 0., 1., 0., 0., 1.,
        ];
        let tangents = [1., 0., 0., 1., 1., 0., 0., 1., 1., 0., 0., 1.];
        for f in floats.iter().chain(&tangents) {
            bin.extend_from_slice(&f32::to_le_bytes(*f));
        }
        for i in [0u16, 1, 2, 0, 1, 7] {
            bin.extend_from_slice(&i.to_le_bytes());
        }
        let json = format!(
            r#"{{"asset":{{"version":"2.0"}},"scene":0,"scenes":[{{"nodes":{roots}}}],"nodes":{nodes},
            "meshes":[{{"primitives":{primitives}}}],
            "buffers":[{{"byteLength":{len},"uri":"data:application/octet-stream;base64,{b64}"}}],
            "bufferViews":[{{"buffer":0,"byteOffset":0,"byteLength":36}},{{"buffer":0,"byteOffset":36,"byteLength":36}},
              {{"buffer":0,"byteOffset":72,"byteLength":48}},{{"buffer":0,"byteOffset":120,"byteLength":12}}],
            "accessors":[
              {{"bufferView":0,"componentType":5126,"count":3,"type":"VEC3","min":[0,0,0],"max":[1,1,0]}},
              {{"bufferView":1,"componentType":5126,"count":3,"type":"VEC3"}},
              {{"bufferView":2,"componentType":5126,"count":3,"type":"VEC4"}},
              {{"bufferView":3,"componentType":5123,"count":3,"type":"SCALAR"}},
              {{"bufferView":3,"byteOffset":6,"componentType":5123,"count":3,"type":"SCALAR"}}]}}"#,
            len = bin.len(),
            b64 = base64(&bin)
        );
        json.into_bytes()
    }

    const FULL: &str = r#"[{"attributes":{"POSITION":0,"NORMAL":1,"TANGENT":2},"indices":3}]"#;

    #[test]
    fn node_transforms_are_baked_and_mirrors_keep_ccw_fronts() {
        // Root 0: identity. Root 1: translate (4,0,0), rotate +90° about y; its child 2: translate
        // (0,1,0), scale 2. Root 3: mirror x (scale -1,1,1).
        let s = std::f32::consts::FRAC_1_SQRT_2;
        let nodes = format!(
            r#"[{{"mesh":0}},{{"translation":[4,0,0],"rotation":[0,{s},0,{s}],"children":[2]}},
               {{"translation":[0,1,0],"scale":[2,2,2],"mesh":0}},{{"scale":[-1,1,1],"mesh":0}}]"#
        );
        let m = load_model_from_slice(&tiny_gltf(FULL, &nodes, "[0,1,3]"), "tiny", None).unwrap();
        check_model(&m);
        // World positions worked out by hand; R_y(90°) maps x → -z and z → x.
        let world = [
            [0., 0., 0.],
            [1., 0., 0.],
            [0., 1., 0.],
            [4., 1., 0.],
            [4., 1., -2.],
            [4., 3., 0.],
            [0., 0., 0.],
            [-1., 0., 0.],
            [0., 1., 0.],
        ];
        // Bounds x [-1,4], y [0,3], z [-2,0]: largest extent 5, anchor (1.5, 0, -1).
        let (scale, anchor) = (DEFAULT_OBJECT_HEIGHT / 5.0, Vec3::new(1.5, 0.0, -1.0));
        for (v, w) in m.vertices.iter().zip(world) {
            let expected = (Vec3::from(w) - anchor) * scale;
            assert!(
                Vec3::from(v.position).distance(expected) < 1e-6,
                "{v:?} vs {expected}"
            );
        }
        let normals = [Vec3::Z, Vec3::X, Vec3::Z];
        let tangents = [[1., 0., 0., 1.], [0., 0., -1., 1.], [-1., 0., 0., -1.]];
        for (k, v) in m.vertices.iter().enumerate() {
            assert!(
                Vec3::from(v.normal).distance(normals[k / 3]) < 1e-6,
                "normal {k}: {v:?}"
            );
            assert!(
                glam::Vec4::from(v.tangent).distance(tangents[k / 3].into()) < 1e-6,
                "tangent {k}"
            );
            // Bitangent cross(n, t)·w must be the transformed local +y in every copy.
            let b = Vec3::from(v.normal).cross(Vec3::from_slice(&v.tangent)) * v.tangent[3];
            assert!(b.distance(Vec3::Y) < 1e-6, "bitangent {k}: {b}");
        }
        assert_eq!(
            &m.indices[6..9],
            &[6, 8, 7],
            "mirrored copy must swap winding"
        );
        for t in m.indices.chunks_exact(3) {
            let p = |i: u32| Vec3::from(m.vertices[i as usize].position);
            let face = (p(t[1]) - p(t[0])).cross(p(t[2]) - p(t[0]));
            assert!(
                face.dot(m.vertices[t[0] as usize].normal.into()) > 0.0,
                "front face not CCW: {t:?}"
            );
        }
    }

    #[test]
    fn missing_normals_are_computed_and_tangents_dropped() {
        let prims = r#"[{"attributes":{"POSITION":0,"TANGENT":2}}]"#;
        let m = load_model_from_slice(&tiny_gltf(prims, r#"[{"mesh":0}]"#, "[0]"), "tiny", None)
            .unwrap();
        assert_eq!(m.indices, [0, 1, 2]);
        assert!(m
            .vertices
            .iter()
            .all(|v| v.normal == [0.0, 0.0, 1.0] && v.tangent == [0.0; 4]));
        assert_eq!(m.materials.len(), 1, "default material appended");
        assert_eq!(m.materials[0].metallic_factor, 1.0);
    }

    #[test]
    fn strips_and_fans_become_lists() {
        let idx = [0, 1, 2, 3, 4];
        assert_eq!(
            triangle_list(Mode::TriangleStrip, &idx),
            [[0, 1, 2], [1, 3, 2], [2, 3, 4]]
        );
        assert_eq!(
            triangle_list(Mode::TriangleFan, &idx),
            [[1, 2, 0], [2, 3, 0], [3, 4, 0]]
        );
        assert!(triangle_list(Mode::LineStrip, &idx).is_empty());
    }

    #[test]
    fn bad_geometry_errors_by_name() {
        let err = |prims: &str, nodes: &str| {
            let bytes = tiny_gltf(prims, nodes, "[0]");
            load_model_from_slice(&bytes, "tiny.gltf", None)
                .unwrap_err()
                .to_string()
        };
        let one = r#"[{"mesh":0}]"#;
        let msg = err(r#"[{"attributes":{"POSITION":0},"mode":0}]"#, one);
        assert!(
            msg.contains("tiny.gltf") && msg.contains("no triangles"),
            "{msg}"
        );
        let msg = err(r#"[{"attributes":{"POSITION":0},"indices":4}]"#, one);
        assert!(msg.contains("out of range"), "{msg}");
        let msg = err(r#"[{"attributes":{"POSITION":0},"indices":1}]"#, one);
        assert!(msg.contains("accessor 1"), "{msg}");
        let msg = err(FULL, r#"[{"scale":[0,0,0],"mesh":0}]"#);
        assert!(msg.contains("zero"), "{msg}");
        let huge =
            r#"[{"scale":[1e30,1e30,1e30],"children":[1]},{"scale":[1e30,1e30,1e30],"mesh":0}]"#;
        let msg = err(FULL, huge);
        assert!(msg.contains("NaN or infinite"), "{msg}");
        let msg = err(FULL, r#"[{"mesh":0,"children":[0]}]"#);
        assert!(msg.contains("twice"), "{msg}");
    }
}
