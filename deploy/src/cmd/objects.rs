//! `unidex objects`: list an object set, export one object to look at, import a mesh folder.

use std::io::Write;
use std::path::{Path, PathBuf};

use anyhow::{Context, bail};
use clap::Subcommand;
use serde_json::json;
use unidex_common::objects::{Manifest, ManifestEntry, Source, Split, SplitParams, bundled_set, import_tree};

/// `unidex objects ...`
#[derive(Subcommand)]
pub enum ObjectsCommand {
    /// List the objects of a set (every object at every scale).
    List {
        /// Only this split: train, unseen_object or unseen_category.
        #[arg(long)]
        split: Option<Split>,
        /// Print JSON (a list of `{"id", "object", "category", "split", "scale", "source"}`)
        /// instead of a table.
        #[arg(long)]
        json: bool,
        /// The set's manifest; the bundled procedural set if absent.
        #[arg(long)]
        manifest: Option<PathBuf>,
    },
    /// Write one object's canonical mesh, scaled to its size in metres, as a Wavefront OBJ.
    Export {
        /// Object id, as `objects list` prints it (e.g. `mug-003-s0.10`).
        id: String,
        /// The OBJ file to write.
        #[arg(long)]
        out: PathBuf,
        /// The set's manifest; the bundled procedural set if absent.
        #[arg(long)]
        manifest: Option<PathBuf>,
    },
    /// Import a folder tree of OBJ/STL meshes (category = the folder a file is in): validate
    /// every file and write a manifest of them at the five scales.
    Import {
        /// The folder to search, recursively.
        dir: PathBuf,
        /// The manifest to write; `DIR/manifest.json` if absent.
        #[arg(long)]
        out: Option<PathBuf>,
        /// Seed of the train / unseen_object / unseen_category split.
        #[arg(long, default_value_t = 0)]
        split_seed: u64,
        /// Write the manifest of the valid files even if some were refused.
        #[arg(long)]
        skip_invalid: bool,
        /// Print the report as JSON (`{"files", "objects", "entries", "open_meshes", "refused",
        /// "manifest"}`).
        #[arg(long)]
        json: bool,
    },
}

/// Runs a `unidex objects` subcommand.
pub fn run(cmd: ObjectsCommand) -> anyhow::Result<()> {
    match cmd {
        ObjectsCommand::List { split, json, manifest } => list(&load(manifest.as_deref())?, split, json),
        ObjectsCommand::Export { id, out, manifest } => export(&load(manifest.as_deref())?, &id, &out),
        ObjectsCommand::Import { dir, out, split_seed, skip_invalid, json } => {
            let out = out.unwrap_or_else(|| dir.join("manifest.json"));
            import(&dir, &out, split_seed, skip_invalid, json)
        }
    }
}

/// The manifest at `path`, or the bundled set.
fn load(path: Option<&Path>) -> anyhow::Result<Manifest> {
    Ok(match path {
        Some(path) => Manifest::load(path)?,
        None => bundled_set(),
    })
}

fn list(manifest: &Manifest, split: Option<Split>, json: bool) -> anyhow::Result<()> {
    let entries: Vec<&ManifestEntry> =
        manifest.objects.iter().filter(|e| split.is_none_or(|s| e.split == s)).collect();
    let mut out = std::io::stdout().lock();
    if json {
        serde_json::to_writer_pretty(&mut out, &entries)?;
        writeln!(out)?;
        return Ok(());
    }
    let id_width = entries.iter().map(|e| e.id.len()).chain([2]).max().unwrap_or(2);
    let category_width = entries.iter().map(|e| e.category.len()).chain([8]).max().unwrap_or(8);
    writeln!(
        out,
        "{:id_width$}  {:category_width$}  {:15}  {:>9}  source",
        "id", "category", "split", "scale (m)"
    )?;
    for e in &entries {
        let source = match &e.source {
            Source::Procedural { category, instance, seed } => {
                format!("procedural {category} #{instance} seed {seed}")
            }
            Source::Mesh { path } => path.display().to_string(),
        };
        writeln!(
            out,
            "{:id_width$}  {:category_width$}  {:15}  {:>9.2}  {source}",
            e.id,
            e.category,
            e.split.name(),
            e.scale
        )?;
    }
    let count = |s: Split| entries.iter().filter(|e| e.split == s).count();
    writeln!(
        out,
        "{} objects: {} train, {} unseen_object, {} unseen_category",
        entries.len(),
        count(Split::Train),
        count(Split::UnseenObject),
        count(Split::UnseenCategory)
    )?;
    Ok(())
}

fn export(manifest: &Manifest, id: &str, out: &Path) -> anyhow::Result<()> {
    let entry = manifest.get(id)?;
    let mesh = entry.scaled_mesh()?;
    let file = std::fs::File::create(out).with_context(|| format!("cannot create {}", out.display()))?;
    mesh.write_obj(std::io::BufWriter::new(file))
        .with_context(|| format!("cannot write {}", out.display()))?;
    println!(
        "wrote {}: {} ({}, {} vertices, {} faces, bounding-sphere radius {} m)",
        out.display(),
        entry.id,
        entry.category,
        mesh.vertices.len(),
        mesh.faces.len(),
        entry.scale
    );
    Ok(())
}

fn import(dir: &Path, out: &Path, split_seed: u64, skip_invalid: bool, json: bool) -> anyhow::Result<()> {
    let report = import_tree(dir, &SplitParams { seed: split_seed, ..SplitParams::default() })?;
    let objects = report.manifest.objects.len() / unidex_common::objects::SCALES.len();
    let write = report.refused.is_empty() || skip_invalid;
    if write && objects > 0 {
        report.manifest.save(out)?;
    }
    let written = write && objects > 0;
    if json {
        let summary = json!({
            "files": report.files,
            "objects": objects,
            "entries": report.manifest.objects.len(),
            "open_meshes": report.open_meshes,
            "refused": report.refused.iter().map(ToString::to_string).collect::<Vec<_>>(),
            "manifest": written.then_some(out),
        });
        println!("{}", serde_json::to_string_pretty(&summary)?);
    } else {
        for path in &report.open_meshes {
            println!(
                "warning: {}: open mesh (kept; volume and inside tests are approximate)",
                path.display()
            );
        }
        for err in &report.refused {
            println!("refused: {err}");
        }
        println!(
            "{} mesh files: {objects} imported ({} open), {} refused",
            report.files,
            report.open_meshes.len(),
            report.refused.len()
        );
        if written {
            println!("wrote {} ({} entries)", out.display(), report.manifest.objects.len());
        }
    }
    if !report.refused.is_empty() && !skip_invalid {
        bail!(
            "{} of {} mesh files refused; fix or remove them, or pass --skip-invalid",
            report.refused.len(),
            report.files
        );
    }
    if objects == 0 {
        bail!("no usable .obj or .stl files under {}", dir.display());
    }
    Ok(())
}
