//! Case files: TOML in SI units, one `kind` per file, checked before anything runs.
//!
//! Parsing is strict (`deny_unknown_fields`): toml's own messages name the line and
//! the key. After parsing, every kind validates its values and derives its lattice
//! parameters; an error names the key path, its line, what is allowed and the fix.

mod common;
pub(crate) mod sections;

pub use crate::kinds::channel::{ChannelCase, ChannelSection, ChannelSetup, ChannelShape};
pub use crate::kinds::dem::{
    DemCase, DemRunSection, DemSetup, ParticleEntry, WallEntry, WallMaterial,
};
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
    BASE_BYTES, BYTES_PER_CELL, CheckpointSection, CollisionName, Derived, DerivedEntry,
    FluidSection, LatticeSection, RunSection, STATE_BYTES_PER_CELL, available_memory_bytes,
    estimated_memory_bytes,
};
pub(crate) use common::{
    cells, default_check_interval, default_max_steps, default_tolerance, lattice_fits,
    lattice_fits_with, particles_fit, positive, run_step_limit, validate_run_control,
};
pub use sections::{
    CouplingSection, DistributionName, MaterialSection, SampleSection, SurfacePointName,
    WeightingName,
};

use std::path::{Path, PathBuf};

use serde::de::DeserializeOwned;

use crate::error::CaseError;
use crate::kinds::{Kind, Parsed, ParsedCase, REGISTRY, StepLimit};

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
    /// Built from a table ([`Case::from_table`]), not written by the user: errors name
    /// key paths but no lines of the generated text.
    pub(crate) generated: bool,
    /// `[checkpoint]`: when a run of it saves its state.
    pub checkpoint: CheckpointSection,
}

/// The keys every kind has, read apart from the kind's schema (which lists them too).
#[derive(serde::Deserialize)]
struct CommonKeys {
    #[serde(default)]
    checkpoint: CheckpointSection,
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
        Self::parse_in(Context::new(source, path))
    }

    /// Builds and validates a case from a table of its keys (e.g. a Python dict);
    /// errors name the dotted key path (`lattice.tau`), not lines of the TOML text it
    /// is converted to.
    pub fn from_table(table: &toml::Table) -> Result<Self, CaseError> {
        let source = toml::to_string(table).map_err(|e| CaseError::Syntax {
            file: GENERATED.into(),
            key: None,
            message: e.to_string(),
        })?;
        Self::parse_in(Context::generated(&source))
    }

    fn parse_in(ctx: Context) -> Result<Self, CaseError> {
        let (source, path) = (ctx.source, ctx.path);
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
        let kind = registration.parse(&ctx)?;
        let common: CommonKeys = ctx.deserialize()?;
        common.checkpoint.validate(&ctx)?;
        Ok(Self {
            path: path.map(Path::to_path_buf),
            source: source.to_string(),
            kind,
            generated: ctx.generated,
            checkpoint: common.checkpoint,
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

    /// Caps the run at `steps` time steps (`run.max_steps` or the kind's equivalent),
    /// e.g. to smoke-test a case. The capped keys are written into the case's text
    /// (comments and layout kept) and the text is parsed again, so that
    /// [`Case::source`] — what a run writes as `case.toml` — is the case that runs.
    pub fn limit_steps(&mut self, steps: u64) -> Result<(), CaseError> {
        let edits = self.kind.step_limit(steps);
        if edits.is_empty() {
            return Ok(());
        }
        let ctx = self.context();
        let mut doc: toml_edit::DocumentMut =
            self.source
                .parse()
                .map_err(|e: toml_edit::TomlError| CaseError::Syntax {
                    file: ctx.file(),
                    key: None,
                    message: e.to_string().trim_end().to_string(),
                })?;
        for edit in edits {
            let (key, value) = match edit {
                StepLimit::Int(k, v) => (k, toml_edit::value(v.min(i64::MAX as u64) as i64)),
                StepLimit::Real(k, v) => (k, toml_edit::value(v)),
            };
            let mut item = doc.as_item_mut();
            for seg in key.split('.') {
                item = &mut item[seg];
            }
            *item = value;
        }
        let text = doc.to_string();
        let ctx = if self.generated {
            Context::generated(&text)
        } else {
            Context::new(&text, self.path.as_deref())
        };
        *self = Self::parse_in(ctx)?;
        Ok(())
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
        let mut ctx = Context::new(&self.source, self.path.as_deref());
        ctx.generated = self.generated;
        ctx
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

/// What errors call a case built from a table.
const GENERATED: &str = "<case from dict>";

/// The text of a case and its name, for errors that point into it.
pub struct Context<'a> {
    source: &'a str,
    path: Option<&'a Path>,
    /// The text was generated from a table: no line numbers in errors.
    generated: bool,
}

impl<'a> Context<'a> {
    /// The context of `source`, read from `path`.
    pub fn new(source: &'a str, path: Option<&'a Path>) -> Self {
        Self {
            source,
            path,
            generated: false,
        }
    }

    /// The context of `source` generated from a table of keys.
    fn generated(source: &'a str) -> Self {
        Self {
            source,
            path: None,
            generated: true,
        }
    }

    fn file(&self) -> String {
        if self.generated {
            return GENERATED.into();
        }
        self.path
            .map(|p| p.display().to_string())
            .unwrap_or_else(|| "<case>".into())
    }

    /// A parse or schema error, with the dotted path of the key it is at: for a file,
    /// `key 'lattice.tua'` and toml's message with the line; for a generated text, the
    /// path and toml's bare message, without lines of a text the user never saw.
    fn syntax(&self, e: toml::de::Error) -> CaseError {
        let key = e.span().and_then(|s| key_path_at(self.source, s.start));
        // "missing field `dx`" points at the table: the path names the missing key.
        let key = match (key, missing_field(e.message())) {
            (Some(k), Some(f)) if !k.is_empty() => Some(format!("{k}.{f}")),
            (_, Some(f)) => Some(f.to_string()),
            (k, None) => k.filter(|k| !k.is_empty()),
        };
        let message = if self.generated {
            e.message().trim_end().to_string()
        } else {
            e.to_string().trim_end().to_string()
        };
        CaseError::Syntax {
            file: self.file(),
            key,
            message,
        }
    }

    pub(crate) fn deserialize<T: DeserializeOwned>(&self) -> Result<T, CaseError> {
        toml::from_str(self.source).map_err(|e| self.syntax(e))
    }

    /// An invalid-value error for the dotted `key`, with its line when present.
    /// The value at a dotted key path of the case (`run.max_memory`), if there is one.
    pub(crate) fn value(&self, key: &str) -> Option<toml::Value> {
        let table: toml::Table = toml::from_str(self.source).ok()?;
        let mut segments = key.split('.');
        let mut v = table.get(segments.next()?)?;
        for seg in segments {
            v = v.get(seg)?;
        }
        Some(v.clone())
    }

    pub(crate) fn invalid(&self, key: &str, value: String, reason: String) -> CaseError {
        CaseError::Invalid {
            file: self.file(),
            line: if self.generated {
                None
            } else {
                key_line(self.source, key)
            },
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

/// The field a "missing field `x`" message names.
fn missing_field(message: &str) -> Option<&str> {
    let rest = message.strip_prefix("missing field `")?;
    rest.split('`').next()
}

/// The dotted path of the innermost key whose key or value spans byte `at` of `source`
/// (`lattice.tau`, `walls[1].normal`); empty at the top level, `None` if unparsable.
pub fn key_path_at(source: &str, at: usize) -> Option<String> {
    use toml::de::{DeTable, DeValue};
    // The spans of a table's value are its header's only, so every table is searched
    // (depth first) for a key, a value or a header that contains `at`.
    fn in_value(v: &DeValue, at: usize) -> Option<String> {
        match v {
            DeValue::Table(t) => in_table(t, at),
            DeValue::Array(items) => items.iter().enumerate().find_map(|(i, item)| {
                let inner = in_value(item.get_ref(), at);
                match (inner, item.span().contains(&at)) {
                    (Some(p), _) if p.is_empty() => Some(format!("[{i}]")),
                    (Some(p), _) => Some(format!("[{i}].{p}")),
                    (None, true) => Some(format!("[{i}]")),
                    (None, false) => None,
                }
            }),
            _ => None,
        }
    }
    fn in_table(t: &DeTable, at: usize) -> Option<String> {
        t.iter().find_map(|(k, v)| {
            let name = k.get_ref().to_string();
            if k.span().contains(&at) {
                return Some(name);
            }
            match in_value(v.get_ref(), at) {
                Some(p) if p.starts_with('[') => Some(format!("{name}{p}")),
                Some(p) if !p.is_empty() => Some(format!("{name}.{p}")),
                _ => v.span().contains(&at).then_some(name),
            }
        })
    }
    let doc = DeTable::parse(source).ok()?;
    Some(in_table(doc.get_ref(), at).unwrap_or_default())
}

/// The 1-based line where the dotted `key` is set, if it is in `source`.
pub fn key_line(source: &str, key: &str) -> Option<usize> {
    let doc = toml::de::DeTable::parse(source).ok()?;
    let mut table = doc.get_ref();
    let segments: Vec<&str> = key.split('.').collect();
    for (i, seg) in segments.iter().enumerate() {
        // `walls[1]`: the second table of the array `walls`.
        let (name, index) = match seg.split_once('[') {
            Some((n, rest)) => (n, rest.strip_suffix(']')?.parse::<usize>().ok()),
            None => (*seg, None),
        };
        let (_, mut value) = table.iter().find(|(k, _)| k.get_ref().as_ref() == name)?;
        if let Some(k) = index {
            match value.get_ref() {
                toml::de::DeValue::Array(items) => value = items.get(k)?,
                _ => return None,
            }
        }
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
    fn errors_name_the_dotted_key_path() {
        let src = "kind = \"channel\"\n\n[lattice]\ndx = 1e-3\ntua = 0.6\n";
        let e = Case::parse(src, None).unwrap_err().to_string();
        assert!(
            e.contains("key 'lattice.tua'") && e.contains("line 5"),
            "{e}"
        );
        let mut t: toml::Table = toml::from_str(src).unwrap();
        t.insert("fluid".into(), toml::Value::Table(toml::Table::new()));
        let e = Case::from_table(&t).unwrap_err().to_string();
        assert!(e.contains("key 'lattice.tua'"), "{e}");
        assert!(!e.contains("line") && !e.contains("column"), "{e}");
        let walls = "kind = \"dem\"\n[[particles]]\nposition = [0, 0, 0]\nradius = 1e-3\n[[walls]]\npoint = [0, 0, 0]\nnormal = [1, 0, 0]\n[[walls]]\npoint = [0, 0, 0]\nnormall = [1, 0, 0]\n[run]\nduration = 1e-3\n";
        let e = Case::parse(walls, None).unwrap_err().to_string();
        assert!(e.contains("key 'walls[1].normall'"), "{e}");
        let missing = "kind = \"dem\"\n[[particles]]\nposition = [0, 0, 0]\nradius = 1e-3\n[run]\ndt = 1e-6\n";
        let e = Case::parse(missing, None).unwrap_err().to_string();
        assert!(e.contains("key 'run.duration'"), "{e}");
    }

    #[test]
    fn key_lines_are_found_in_tables() {
        let src = "kind = \"channel\"\n\n[lattice]\ndx = 1e-3\ntau = 0.5\n";
        assert_eq!(key_line(src, "kind"), Some(1));
        assert_eq!(key_line(src, "lattice.tau"), Some(5));
        assert_eq!(key_line(src, "lattice.magic"), None);
        let arr = "kind = \"dem\"\n[[walls]]\npoint = [0, 0, 0]\n[[walls]]\npoint = [1, 0, 0]\narea = 0.0\n";
        assert_eq!(key_line(arr, "walls[1].area"), Some(6));
        assert_eq!(key_line(arr, "walls[2].area"), None);
    }
}
