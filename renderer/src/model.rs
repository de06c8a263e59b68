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
#[derive(Clone, Copy, Debug, Default, PartialEq, bytemuck::Pod, bytemuck::Zeroable)]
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

mod shapes;
pub use shapes::{merged, uv_sphere};

#[cfg(test)]
mod tests;
