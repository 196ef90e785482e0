//! The launch plan: the `ExecStart` lines of `deploy/systemd/`, which are also the commands
//! `deploy/README.md` gives. The harness runs these commands, with the host names and paths
//! of its namespaces put in and a few flags set to fit one machine.

use std::path::Path;

use anyhow::{Context, bail, ensure};

/// One unit's command, as words.
#[derive(Clone, Debug)]
pub struct Unit {
    /// The unit file's name (`unidex-learner.service`).
    pub file: String,
    /// `ExecStart`, continuation lines joined, split on whitespace.
    pub words: Vec<String>,
}

impl Unit {
    /// Reads `ExecStart` of `dir/file`. The harness splits on whitespace, so a unit that
    /// quotes is refused rather than misread.
    pub fn read(dir: &Path, file: &str) -> anyhow::Result<Self> {
        let path = dir.join(file);
        let text = std::fs::read_to_string(&path).with_context(|| format!("reading {}", path.display()))?;
        let joined = text.replace("\\\n", " ");
        let Some(line) = joined.lines().find_map(|l| l.strip_prefix("ExecStart=")) else {
            bail!("{}: no ExecStart line", path.display());
        };
        ensure!(
            !line.contains(['"', '\'']),
            "{}: ExecStart quotes, which the harness does not parse",
            path.display()
        );
        Ok(Self { file: file.to_owned(), words: line.split_whitespace().map(str::to_owned).collect() })
    }

    /// The command as one line of words, as `deploy/README.md` writes it.
    pub fn line(&self) -> String {
        self.words.join(" ")
    }

    /// The command with each `(from, to)` replaced inside every word (`router.lan`, `%H`,
    /// paths), then each `(flag, value)` set: its value replaced where the unit gives the flag,
    /// the pair appended where it does not.
    pub fn command(&self, replace: &[(&str, &str)], set: &[(&str, &str)]) -> Vec<String> {
        let mut words: Vec<String> = self
            .words
            .iter()
            .map(|w| replace.iter().fold(w.clone(), |w, (from, to)| w.replace(from, to)))
            .collect();
        for (flag, value) in set {
            match words.iter().position(|w| w == flag) {
                Some(i) if i + 1 < words.len() && !words[i + 1].starts_with("--") => {
                    words[i + 1] = (*value).to_owned()
                }
                _ => words.extend([(*flag).to_owned(), (*value).to_owned()]),
            }
        }
        words
    }
}

/// Checks that `readme` gives each unit's command word for word (whitespace aside): the
/// units, the README and the harness then start the roles one way.
pub fn check_readme(readme: &Path, units: &[&Unit]) -> anyhow::Result<()> {
    let text = std::fs::read_to_string(readme).with_context(|| format!("reading {}", readme.display()))?;
    let flat = text.replace("\\\n", " ").split_whitespace().collect::<Vec<_>>().join(" ");
    for unit in units {
        ensure!(
            flat.contains(&unit.line()),
            "{} does not give the command of {}: `{}`",
            readme.display(),
            unit.file,
            unit.line()
        );
    }
    Ok(())
}
