//! Case files: TOML in SI units, one `kind` per file, checked before anything runs.
//!
//! Parsing is strict (`deny_unknown_fields`): toml's own messages name the line and
//! the key. After parsing, every kind validates its values and derives its lattice
//! parameters; an error names the key path, its line, what is allowed and the fix.

mod common;
pub(crate) mod sections;

pub use crate::kinds::channel::{ChannelCase, ChannelSection, ChannelSetup, ChannelShape};
pub use crate::kinds::dem::{DemCase, DemRunSection, DemSetup, ParticleEntry, WallEntry};
pub use crate::kinds::fixed_sphere_drag::{
    DragDomain, DragFlow, DragSetup, FixedSphere, FixedSphereDragCase,
};
pub use crate::kinds::packing::{BondsSection, CompactionSection, ConfinementName, PackingCase};
pub use crate::kinds::permeability::{
    PermeabilityCase, PermeabilitySetup, StructureSection, StructureType,
};
pub use crate::kinds::sand_production::{
    BrineSection, FluidOutlet, GrainsSection, HoleOpens, SandDomain, SandLattice,
    SandProductionCase, SandRun, SandSetup, UpstreamFace,
};
pub use crate::kinds::settling_sphere::{
    Enclosure, Placement, SettlingDomain, SettlingRun, SettlingSetup, SettlingSphereCase,
    SphereSection, schiller_naumann_speed,
};
pub use common::{
    CollisionName, Derived, DerivedEntry, FluidSection, LatticeSection, RunSection,
    estimated_memory_bytes,
};
pub(crate) use common::{
    cells, default_check_interval, default_max_steps, default_tolerance, positive,
    validate_run_control,
};
pub use sections::{
    CouplingSection, DistributionName, MaterialSection, SampleSection, SurfacePointName,
    WeightingName,
};

use std::path::{Path, PathBuf};

use serde::de::DeserializeOwned;

use crate::error::CaseError;
use crate::kinds::{Kind, Parsed, ParsedCase, REGISTRY};

/// The case kinds this version runs (the names of [`crate::kinds::REGISTRY`]).
pub fn kinds() -> Vec<&'static str> {
    crate::kinds::names().collect()
}

/// A parsed and validated case file.
#[derive(Clone, Debug)]
pub struct Case {
    /// Where it was read from (relative paths inside resolve against its folder).
    pub path: Option<PathBuf>,
    /// The file's text, as run.
    pub source: String,
    /// The case of its kind, validated, with what validation derived.
    pub(crate) kind: Box<dyn ParsedCase>,
}

impl Case {
    /// Reads, parses and validates a case file.
    pub fn load(path: &Path) -> Result<Self, CaseError> {
        let source = std::fs::read_to_string(path).map_err(|source| CaseError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        Self::parse(&source, Some(path))
    }

    /// Parses and validates case text; `path` names it in errors and anchors relative
    /// file names.
    pub fn parse(source: &str, path: Option<&Path>) -> Result<Self, CaseError> {
        let ctx = Context::new(source, path);
        let table: toml::Table = toml::from_str(source).map_err(|e| ctx.syntax(e))?;
        let kind = match table.get("kind") {
            Some(toml::Value::String(s)) => s.clone(),
            Some(other) => {
                return Err(ctx.invalid("kind", other.to_string(), kinds_reason()));
            }
            None => return Err(ctx.invalid("kind", "(missing)".into(), kinds_reason())),
        };
        let Some(registration) = REGISTRY.iter().find(|r| r.name == kind) else {
            return Err(ctx.invalid("kind", format!("\"{kind}\""), kinds_reason()));
        };
        Ok(Self {
            path: path.map(Path::to_path_buf),
            source: source.to_string(),
            kind: registration.parse(&ctx)?,
        })
    }

    /// The `kind` string.
    pub fn kind(&self) -> &'static str {
        self.kind.name()
    }

    /// Every derived parameter, in SI and lattice units.
    pub fn derived(&self) -> Derived {
        self.kind.derived()
    }

    /// Caps the run at `steps` time steps (`run.max_steps`), e.g. to smoke-test a case.
    pub fn limit_steps(&mut self, steps: u64) {
        self.kind.limit_steps(steps);
    }

    /// The case of kind `K` and its setup, if it is of that kind.
    pub fn of_kind<K: Kind>(&self) -> Option<&Parsed<K>> {
        self.kind.as_any().downcast_ref::<Parsed<K>>()
    }

    /// Resolves a file name given in the case against the case file's folder.
    pub fn resolve(&self, file: &str) -> PathBuf {
        self.context().resolve(file)
    }

    pub(crate) fn context(&self) -> Context<'_> {
        Context::new(&self.source, self.path.as_deref())
    }
}

fn kinds_reason() -> String {
    format!(
        "must be one of {}",
        crate::kinds::names()
            .map(|k| format!("\"{k}\""))
            .collect::<Vec<_>>()
            .join(", ")
    )
}

/// The text of a case and its name, for errors that point into it.
pub struct Context<'a> {
    source: &'a str,
    path: Option<&'a Path>,
}

impl<'a> Context<'a> {
    /// The context of `source`, read from `path`.
    pub fn new(source: &'a str, path: Option<&'a Path>) -> Self {
        Self { source, path }
    }

    fn file(&self) -> String {
        self.path
            .map(|p| p.display().to_string())
            .unwrap_or_else(|| "<case>".into())
    }

    fn syntax(&self, e: toml::de::Error) -> CaseError {
        CaseError::Syntax {
            file: self.file(),
            message: e.to_string().trim_end().to_string(),
        }
    }

    pub(crate) fn deserialize<T: DeserializeOwned>(&self) -> Result<T, CaseError> {
        toml::from_str(self.source).map_err(|e| self.syntax(e))
    }

    /// An invalid-value error for the dotted `key`, with its line when present.
    pub(crate) fn invalid(&self, key: &str, value: String, reason: String) -> CaseError {
        CaseError::Invalid {
            file: self.file(),
            line: key_line(self.source, key),
            key: key.to_string(),
            value,
            reason,
        }
    }

    pub(crate) fn resolve(&self, file: &str) -> PathBuf {
        let p = Path::new(file);
        if p.is_absolute() {
            return p.to_path_buf();
        }
        match self.path.and_then(Path::parent) {
            Some(dir) => dir.join(p),
            None => p.to_path_buf(),
        }
    }
}

/// The 1-based line where the dotted `key` is set, if it is in `source`.
pub fn key_line(source: &str, key: &str) -> Option<usize> {
    let doc = toml::de::DeTable::parse(source).ok()?;
    let mut table = doc.get_ref();
    let segments: Vec<&str> = key.split('.').collect();
    for (i, seg) in segments.iter().enumerate() {
        let (_, value) = table.iter().find(|(k, _)| k.get_ref().as_ref() == *seg)?;
        if i + 1 == segments.len() {
            let offset = value.span().start;
            return Some(source[..offset.min(source.len())].matches('\n').count() + 1);
        }
        match value.get_ref() {
            toml::de::DeValue::Table(t) => table = t,
            _ => return None,
        }
    }
    None
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn key_lines_are_found_in_tables() {
        let src = "kind = \"channel\"\n\n[lattice]\ndx = 1e-3\ntau = 0.5\n";
        assert_eq!(key_line(src, "kind"), Some(1));
        assert_eq!(key_line(src, "lattice.tau"), Some(5));
        assert_eq!(key_line(src, "lattice.magic"), None);
    }
}
