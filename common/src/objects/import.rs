//! Import of a user's meshes: one OBJ or STL file, or a folder tree of them (category = the
//! folder a file sits in), into the library's [`Mesh`] and a [`Manifest`].

use std::collections::HashSet;
use std::path::{Path, PathBuf};

use super::check::check;
use super::error::{ObjectError, Result};
use super::manifest::{Manifest, ObjectSource, Source};
use super::mesh::Mesh;
use super::split::SplitParams;

/// Reads one `.obj` or `.stl` file (the extension decides, in any case), welds its vertices
/// and checks it. Refused, with the file named: unreadable or unparsable files, no faces, NaN
/// or infinite coordinates, degenerate geometry. An open mesh is accepted with a
/// `tracing` warning; a closed inside-out one is turned right way out, also with a warning.
pub fn load_mesh(path: impl AsRef<Path>) -> Result<Mesh> {
    let path = path.as_ref();
    let read = || -> Result<Mesh> {
        let ext = path.extension().and_then(|e| e.to_str()).unwrap_or("").to_ascii_lowercase();
        let raw = match ext.as_str() {
            "obj" => read_obj(path)?,
            "stl" => read_stl(path)?,
            _ => return Err(ObjectError::UnsupportedFormat { ext }),
        };
        // Check the raw data first: welding reads vertices through the faces, so a face with
        // an out-of-range index must be refused before it.
        check(&raw).map_err(ObjectError::Degenerate)?;
        let mesh = raw.welded();
        let report = check(&mesh).map_err(ObjectError::Degenerate)?;
        if !report.is_watertight() {
            tracing::warn!(
                path = %path.display(),
                unmatched_edges = report.unmatched_edges,
                "open or non-manifold mesh: volume and inside tests will be approximate"
            );
        } else if report.signed_volume < 0.0 {
            tracing::warn!(path = %path.display(), "inside-out mesh: flipping its faces");
            return Ok(mesh.flipped());
        }
        Ok(mesh)
    };
    read().map_err(|e| e.with_path(path))
}

/// Every model of an OBJ file as one mesh, polygons fanned into triangles by tobj.
fn read_obj(path: &Path) -> Result<Mesh> {
    // tobj reports a missing file only as "open file failed"; ask the OS for the real reason.
    std::fs::metadata(path)?;
    let options = tobj::LoadOptions { triangulate: true, ..Default::default() };
    // Materials do not matter for geometry; a missing .mtl must not refuse the mesh.
    let (models, _materials) = tobj::load_obj(path, &options)?;
    let mut mesh = Mesh::default();
    for model in models {
        let m = &model.mesh;
        let vertices = m.positions.chunks_exact(3).map(|c| nalgebra::Point3::new(c[0], c[1], c[2])).collect();
        let faces = m.indices.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect();
        mesh.append(&Mesh::new(vertices, faces));
    }
    Ok(mesh)
}

/// An ASCII or binary STL file as a (welded by stl_io) mesh.
fn read_stl(path: &Path) -> Result<Mesh> {
    let mut file = std::fs::File::open(path)?;
    let stl = stl_io::read_stl(&mut file).map_err(ObjectError::Stl)?;
    let vertices = stl.vertices.iter().map(|v| nalgebra::Point3::from(v.0)).collect();
    let faces = stl.faces.iter().map(|f| f.vertices.map(|i| i as u32)).collect();
    Ok(Mesh::new(vertices, faces))
}

/// The outcome of [`import_tree`].
#[derive(Debug)]
pub struct ImportReport {
    /// The accepted meshes, each at the five scales.
    pub manifest: Manifest,
    /// Mesh files found.
    pub files: usize,
    /// Accepted files that are open (warned about, not refused).
    pub open_meshes: Vec<PathBuf>,
    /// Refused files, each error naming its file.
    pub refused: Vec<ObjectError>,
}

/// Imports every `.obj` and `.stl` under `dir` (other files are ignored). A file's category is
/// the name of the folder it sits in and its object id `category-stem`. Each file is
/// validated with [`load_mesh`]; bad ones are collected in
/// [`ImportReport::refused`] rather than stopping the import, so one pass shows every problem.
/// Fails only if `dir` itself cannot be read.
pub fn import_tree(dir: impl AsRef<Path>, splits: &SplitParams) -> Result<ImportReport> {
    let dir = std::path::absolute(dir.as_ref()).map_err(|e| ObjectError::Io(e).with_path(dir.as_ref()))?;
    let mut files = Vec::new();
    collect_mesh_files(&dir, &mut files)?;
    files.sort();

    let mut objects = Vec::new();
    let mut open_meshes = Vec::new();
    let mut refused = Vec::new();
    let mut ids = HashSet::new();
    for path in &files {
        let category = path
            .parent()
            .and_then(Path::file_name)
            .map_or_else(String::new, |n| n.to_string_lossy().into_owned());
        let stem = path.file_stem().map_or_else(String::new, |s| s.to_string_lossy().into_owned());
        let object = format!("{category}-{stem}");
        if !ids.insert(object.clone()) {
            refused.push(ObjectError::DuplicateId(object).with_path(path));
            continue;
        }
        match load_mesh(path) {
            Ok(mesh) => {
                if !mesh.is_watertight() {
                    open_meshes.push(path.clone());
                }
                objects.push(ObjectSource { object, category, source: Source::Mesh { path: path.clone() } });
            }
            Err(e) => refused.push(e),
        }
    }
    let manifest = Manifest::at_scales(&objects, splits)?;
    Ok(ImportReport { manifest, files: files.len(), open_meshes, refused })
}

/// Appends the mesh files under `dir`, recursively. Symbolic links to folders are not
/// followed (a link loop would never end); links to files are taken like files.
fn collect_mesh_files(dir: &Path, out: &mut Vec<PathBuf>) -> Result<()> {
    let io = |e| ObjectError::Io(e).with_path(dir);
    for entry in std::fs::read_dir(dir).map_err(io)? {
        let entry = entry.map_err(io)?;
        let path = entry.path();
        if entry.file_type().map_err(io)?.is_dir() {
            collect_mesh_files(&path, out)?;
        } else if path
            .extension()
            .and_then(|e| e.to_str())
            .is_some_and(|e| e.eq_ignore_ascii_case("obj") || e.eq_ignore_ascii_case("stl"))
        {
            out.push(path);
        }
    }
    Ok(())
}
