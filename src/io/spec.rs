//! Spec and component files: read here, parsed and validated by the core
//! ([`Model::parse_spec`], [`Component::from_str`]), which reads no file; each
//! `[[components]]` entry put into the model by component synthesis
//! ([`synthesis::attach`]).

use crate::model::{ComponentEntry, LoadOptions, Model, ModelError};
use crate::synthesis::{self, Component};
use std::path::Path;

impl Model {
    /// Reads and validates a spec file (its `[[components]]` files relative to it).
    pub fn load(path: impl AsRef<Path>, options: LoadOptions) -> Result<Model, ModelError> {
        let path = path.as_ref();
        let shown = path.display().to_string();
        let text = read(path)?;
        Model::from_spec_str(&text, &shown, options)
    }

    /// Parses and validates spec text; `origin` names it in errors, and its folder is
    /// where `[[components]]` files are read from.
    pub fn from_spec_str(
        text: &str,
        origin: &str,
        options: LoadOptions,
    ) -> Result<Model, ModelError> {
        let base = Path::new(origin)
            .parent()
            .map(Path::to_path_buf)
            .unwrap_or_default();
        let attach = |model: &mut Model, entry: &ComponentEntry| {
            let component = Component::load(&base.join(&entry.file)).map_err(|e| e.to_string())?;
            let (at, form, count) = (entry.attach, entry.form, entry.count);
            synthesis::attach(model, &component, at, form, count, &entry.branch_ids)
                .map_err(|e| e.to_string())
        };
        Model::parse_spec(text, origin, options, &attach)
    }
}

impl Component {
    /// Reads and derives a component file.
    pub fn load(path: &Path) -> Result<Component, ModelError> {
        let text = read(path)?;
        Component::from_str(&text, &path.display().to_string())
    }
}

fn read(path: &Path) -> Result<String, ModelError> {
    std::fs::read_to_string(path).map_err(|source| ModelError::Read {
        path: path.display().to_string(),
        source,
    })
}
