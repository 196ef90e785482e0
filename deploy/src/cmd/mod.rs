//! One module per subcommand family.

pub mod bench;
pub mod certs;
pub mod env;
pub mod hand;
pub mod metrics;
pub mod objects;
pub mod plot;
pub mod proposer;
pub mod record;
pub mod roles;
pub mod run_dir;
pub mod synth;

/// The parameters in the JSON file `path` (any subset of the fields; the rest default), or the
/// defaults when no file is given; `what` names them in the error.
pub(crate) fn params_file<T: serde::de::DeserializeOwned + Default>(
    path: Option<&std::path::Path>,
    what: &str,
) -> anyhow::Result<T> {
    use anyhow::Context;
    let Some(path) = path else { return Ok(T::default()) };
    let text = std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    serde_json::from_str(&text).with_context(|| format!("{}: not valid {what}", path.display()))
}

/// The object set named on a command line: `bundled` (the procedural set) or a manifest file.
pub(crate) fn object_set(name: &str) -> anyhow::Result<unidex_common::objects::Manifest> {
    Ok(match name {
        "bundled" => unidex_common::objects::bundled_set(),
        path => unidex_common::objects::Manifest::load(path)?,
    })
}

/// The cores this process may use (1 if unknown).
pub(crate) fn num_cores() -> usize {
    std::thread::available_parallelism().map_or(1, |n| n.get())
}
