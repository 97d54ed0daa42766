//! Exporting a shape's geometry to common mesh formats: OBJ (+ MTL), PLY and binary glTF.
//!
//! Every part instance (symmetry copies placed) becomes one object / mesh: its own mesh when it
//! has one, else its box as a 12-triangle cuboid.

mod geometry;
mod glb;
mod obj;
mod part_mesh;
mod ply;

pub use geometry::{box_mesh, instances, placed_parts, Instance, PlacedPart};
pub use glb::to_glb;
pub use obj::{to_mtl, to_obj};
pub use part_mesh::load_part_mesh;
pub use ply::to_ply;

use crate::error::{Error, Result};
use crate::structure::Shape;
use std::path::{Path, PathBuf};

/// An RGB colour, 8 bits per channel (sRGB).
pub type Rgb = [u8; 3];

/// Colour of parts that were given none.
pub const DEFAULT_COLOR: Rgb = [180, 180, 180];

/// The file formats we write.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Format {
    /// Wavefront OBJ text, optionally with an MTL file of part colours.
    Obj,
    /// Stanford PLY with per-vertex colours.
    Ply,
    /// Binary glTF 2.0 (`.glb`).
    Glb,
    /// StructureNet's hierarchy JSON (boxes only; see [`crate::io::structurenet`]).
    StructureNet,
}

impl Format {
    /// The format named by a file's extension (`.obj`, `.ply`, `.glb`, any case).
    pub fn from_path(path: &Path) -> Result<Format> {
        let ext = path
            .extension()
            .and_then(|e| e.to_str())
            .map(str::to_ascii_lowercase);
        match ext.as_deref() {
            Some("obj") => Ok(Format::Obj),
            Some("ply") => Ok(Format::Ply),
            Some("glb") => Ok(Format::Glb),
            Some("json") => Err(Error::invalid(
                path.display().to_string(),
                "a .json export needs the format named: --format structurenet",
            )),
            _ => Err(Error::invalid(
                path.display().to_string(),
                "unknown export format: the file name must end in .obj, .ply or .glb",
            )),
        }
    }
}

/// How to export.
#[derive(Debug, Clone)]
pub struct ExportOptions {
    /// Use part meshes where parts have them (otherwise boxes everywhere).
    pub use_meshes: bool,
    /// Colour of each part, by part index; parts beyond the list get [`DEFAULT_COLOR`].
    pub colors: Vec<Rgb>,
    /// OBJ: also write the part colours as `<name>.mtl` beside the OBJ.
    pub mtl: bool,
    /// PLY: write ASCII instead of binary little-endian.
    pub ply_ascii: bool,
}

impl Default for ExportOptions {
    fn default() -> Self {
        ExportOptions {
            use_meshes: true,
            colors: Vec::new(),
            mtl: true,
            ply_ascii: false,
        }
    }
}

/// What an export wrote.
#[derive(Debug, Clone, Default)]
pub struct ExportReport {
    /// Files written, the export itself first (then the MTL beside an OBJ).
    pub files: Vec<PathBuf>,
    /// Part instances written, symmetry copies included.
    pub instances: usize,
    /// Vertices written over all instances.
    pub vertices: usize,
    /// Triangles written over all instances.
    pub triangles: usize,
    /// Instances drawn from part meshes (the rest are boxes).
    pub from_meshes: usize,
}

/// Colour of part `part` in `colors`, or the default.
pub(crate) fn color_of(colors: &[Rgb], part: usize) -> Rgb {
    colors.get(part).copied().unwrap_or(DEFAULT_COLOR)
}

/// Fails when a vertex does not fit a 32-bit float (PLY and glTF store `f32`).
pub(crate) fn ensure_f32_range(shape: &Shape, parts: &[PlacedPart]) -> Result<()> {
    for p in parts {
        if let Some(v) = p
            .mesh
            .positions
            .iter()
            .find(|v| v.iter().any(|x| !(*x as f32).is_finite()))
        {
            return Err(Error::invalid(
                format!("shape {} part {}", shape.id, p.instance.part),
                format!("vertex {v:?} is too large for 32-bit floats"),
            ));
        }
    }
    Ok(())
}

/// A stable, file-format-safe name for a part instance: `p<part>[_<label>][_c<instance>]`.
pub fn instance_name(shape: &Shape, inst: &Instance) -> String {
    let mut name = format!("p{}", inst.part);
    if let Some(label) = &shape.parts[inst.part].label {
        name.push('_');
        name.extend(label.chars().map(|c| {
            if c.is_ascii_alphanumeric() || c == '-' {
                c
            } else {
                '_'
            }
        }));
    }
    if inst.instance > 0 {
        name.push_str(&format!("_c{}", inst.instance));
    }
    name
}

/// Fails when `out` is one of `inputs` (compared after resolving links), so that an export or
/// picture never overwrites what it was made from.
pub fn ensure_not_input(out: &Path, inputs: &[PathBuf]) -> Result<()> {
    let Ok(out_real) = out.canonicalize() else {
        return Ok(()); // does not exist yet
    };
    for input in inputs {
        if input.canonicalize().is_ok_and(|p| p == out_real) {
            return Err(Error::invalid(
                out.display().to_string(),
                "refusing to overwrite an input file; choose another output name",
            ));
        }
    }
    Ok(())
}

/// Exports `shape` (whose file lies in `folder`, for part meshes) to `out`, in the format named
/// by its extension. Refuses to overwrite any part mesh file.
pub fn export_shape(
    shape: &Shape,
    folder: Option<&Path>,
    out: &Path,
    opts: &ExportOptions,
) -> Result<ExportReport> {
    export_shape_as(shape, folder, out, Format::from_path(out)?, opts)
}

/// [`export_shape`] in the given format, whatever the extension of `out`.
pub fn export_shape_as(
    shape: &Shape,
    folder: Option<&Path>,
    out: &Path,
    format: Format,
    opts: &ExportOptions,
) -> Result<ExportReport> {
    if format == Format::StructureNet {
        let mesh_files: Vec<PathBuf> = shape
            .parts
            .iter()
            .filter_map(|p| Some(folder?.join(p.mesh.as_ref()?)))
            .collect();
        ensure_not_input(out, &mesh_files)?;
        let text = crate::io::structurenet::to_structurenet_string(shape)?;
        if let Some(parent) = out.parent().filter(|p| !p.as_os_str().is_empty()) {
            std::fs::create_dir_all(parent).map_err(|e| Error::io(parent, e))?;
        }
        crate::io::staged::write_file_atomic(out, text.as_bytes())?;
        return Ok(ExportReport {
            files: vec![out.to_path_buf()],
            instances: shape.placed_boxes().len(),
            ..Default::default()
        });
    }
    let parts = placed_parts(shape, folder, opts.use_meshes)?;
    let mesh_files: Vec<PathBuf> = shape
        .parts
        .iter()
        .filter_map(|p| Some(folder?.join(p.mesh.as_ref()?)))
        .collect();
    let mut report = ExportReport {
        instances: parts.len(),
        vertices: parts.iter().map(|p| p.mesh.positions.len()).sum(),
        triangles: parts.iter().map(|p| p.mesh.triangles.len()).sum(),
        from_meshes: parts.iter().filter(|p| p.from_mesh).count(),
        ..Default::default()
    };
    let mut write = |path: PathBuf, bytes: &[u8]| -> Result<()> {
        ensure_not_input(&path, &mesh_files)?;
        if let Some(parent) = path.parent().filter(|p| !p.as_os_str().is_empty()) {
            std::fs::create_dir_all(parent).map_err(|e| Error::io(parent, e))?;
        }
        crate::io::staged::write_file_atomic(&path, bytes)?;
        report.files.push(path);
        Ok(())
    };
    match format {
        Format::Obj => {
            let mtl_path = out.with_extension("mtl");
            let mtl_name = mtl_path.file_name().and_then(|n| n.to_str()).filter(|_| opts.mtl);
            let text = to_obj(shape, &parts, mtl_name);
            if let Some(name) = mtl_name {
                write(out.with_file_name(name), to_mtl(shape, &opts.colors).as_bytes())?;
            }
            write(out.to_path_buf(), text.as_bytes())?;
        }
        Format::Ply => write(
            out.to_path_buf(),
            &to_ply(shape, &parts, &opts.colors, opts.ply_ascii)?,
        )?,
        Format::Glb => write(out.to_path_buf(), &to_glb(shape, &parts, &opts.colors)?)?,
        Format::StructureNet => {} // written above
    }
    report.files.reverse();
    Ok(report)
}
