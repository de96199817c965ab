//! `checkpoint.lbdem`: a run's whole state, from which `lbdem run --resume DIR`
//! continues it bit for bit (docs/output.md, "Checkpoints").
//!
//! One file, written to a temporary sibling, synced and renamed into place, so that a
//! kill at any moment leaves the previous checkpoint whole. It holds, in order:
//! the magic bytes, a [`Header`] (format, lbdem version, kind, the full case text and
//! where it was read from, step and time), the driver's position in the run (the last
//! check, the monitored value, the rows written), the engine's [`State`], the kind's own
//! records ([`crate::kinds::Model::extra_state`]), the results file as it was at that
//! step, and the end marker. Everything is bincode (fixed-width little-endian integers,
//! reals as their bits), so that nothing is rounded.

use std::fs::File;
use std::io::{BufReader, BufWriter, Read, Write};
use std::path::{Path, PathBuf};

use bincode::Options;
use serde::Serialize;
use serde::de::DeserializeOwned;

use crate::engine::State;
use crate::error::RunError;
use crate::output::{io_err, sync_and_rename};

/// Name of the checkpoint in a run's output directory.
pub const CHECKPOINT_FILE: &str = "checkpoint.lbdem";
/// Version of the file's layout; a reader refuses another. 2 since the sand kind's
/// records hold the grains the coupling let go of over the hole (2026-12-24); 3 since
/// the DEM's parameters hold the bond model (`bonds.model`, 2026-12-25); 4 since the
/// sand kind's records hold the drawdown summed over the rows and k₀ with the time the flow
/// developed (2026-12-25).
pub const FORMAT: u32 = 4;
const MAGIC: &[u8; 8] = b"LBDEMCKP";
const END: &[u8; 8] = b"LBDEMEND";

fn options() -> impl Options + Copy {
    bincode::DefaultOptions::new()
        .with_fixint_encoding()
        .with_little_endian()
        .allow_trailing_bytes()
}

/// `value` as bytes (a model's own records).
pub(crate) fn encode<T: Serialize + ?Sized>(value: &T) -> Vec<u8> {
    options()
        .serialize(value)
        .expect("in-memory records serialise")
}

/// The value of [`encode`]'s bytes.
pub(crate) fn decode<T: DeserializeOwned>(bytes: &[u8]) -> Result<T, RunError> {
    options()
        .deserialize(bytes)
        .map_err(|e| RunError::State(format!("the kind's records in the checkpoint: {e}")))
}

/// What a checkpoint says of itself: enough to decide whether it can be resumed.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Header {
    /// [`FORMAT`] of the writer.
    pub format: u32,
    /// The lbdem version that wrote it.
    pub lbdem_version: String,
    /// The case kind.
    pub kind: String,
    /// The full case text as run.
    pub case_toml: String,
    /// Where the case was read from (relative file names in it resolve against it).
    pub case_path: Option<PathBuf>,
    /// Steps of the kind done.
    pub steps: u64,
    /// Simulated time (s).
    pub time_s: f64,
    /// Wall time of the run so far, all its segments (s).
    pub wall_time_s: f64,
    /// Checkpoints written by the run so far, this one included.
    pub sequence: u64,
}

/// Where the driver stood when the checkpoint was taken.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub(crate) struct Position {
    /// The step the run's checks count from (a check every `check_interval` steps).
    pub origin: u64,
    /// The step of the last check.
    pub last_check: u64,
    /// The monitored value at the last check.
    pub last_monitor: Option<f64>,
    /// Its relative change at the last check.
    pub relative_change: f64,
    /// Time-series rows written.
    pub rows: u64,
}

/// A checkpoint read back.
pub(crate) struct Loaded {
    pub header: Header,
    pub position: Position,
    pub state: State,
    pub extra: Vec<u8>,
    pub results: Vec<u8>,
}

/// Writes a checkpoint to `path` atomically: a temporary sibling, synced, renamed over
/// `path`, the directory synced. `results` is the results file to embed (flushed).
pub(crate) fn write(
    path: &Path,
    header: &Header,
    position: &Position,
    state: &(impl Serialize + ?Sized),
    extra: &[u8],
    results: Option<&Path>,
) -> Result<(), RunError> {
    let tmp = path.with_extension("lbdem.tmp");
    let e = |err: &dyn std::fmt::Display| io_err(&tmp, err);
    let file = File::create(&tmp).map_err(|x| e(&x))?;
    let mut w = BufWriter::with_capacity(1 << 20, file);
    w.write_all(MAGIC).map_err(|x| e(&x))?;
    let o = options();
    o.serialize_into(&mut w, header).map_err(|x| e(&x))?;
    o.serialize_into(&mut w, position).map_err(|x| e(&x))?;
    o.serialize_into(&mut w, state).map_err(|x| e(&x))?;
    o.serialize_into(&mut w, extra).map_err(|x| e(&x))?;
    match results {
        Some(r) => {
            let mut src = File::open(r).map_err(|x| io_err(r, x))?;
            let len = src.metadata().map_err(|x| io_err(r, x))?.len();
            w.write_all(&len.to_le_bytes()).map_err(|x| e(&x))?;
            let copied = std::io::copy(&mut (&mut src).take(len), &mut w).map_err(|x| e(&x))?;
            if copied != len {
                return Err(io_err(r, "the results file shrank while it was copied"));
            }
        }
        None => w.write_all(&0u64.to_le_bytes()).map_err(|x| e(&x))?,
    }
    w.write_all(END).map_err(|x| e(&x))?;
    drop(w.into_inner().map_err(|x| e(&x))?);
    sync_and_rename(&tmp, path)
}

fn open(path: &Path) -> Result<(BufReader<File>, u64), RunError> {
    let file = File::open(path).map_err(|e| {
        if e.kind() == std::io::ErrorKind::NotFound {
            RunError::Resume(format!(
                "no checkpoint {} — a run writes one every checkpoint.every_minutes (30 by default) or checkpoint.every_steps, and when it is stopped; run the case again with lbdem run",
                path.display()
            ))
        } else {
            io_err(path, e)
        }
    })?;
    let len = file.metadata().map_err(|e| io_err(path, e))?.len();
    let mut r = BufReader::with_capacity(1 << 20, file);
    let mut magic = [0u8; 8];
    r.read_exact(&mut magic)
        .ok()
        .filter(|_| &magic == MAGIC)
        .ok_or_else(|| corrupt(path, "it does not start as an lbdem checkpoint"))?;
    Ok((r, len))
}

fn corrupt(path: &Path, why: impl std::fmt::Display) -> RunError {
    RunError::Resume(format!(
        "{} is not a readable checkpoint: {why}",
        path.display()
    ))
}

fn read_header_from(path: &Path, r: &mut BufReader<File>, len: u64) -> Result<Header, RunError> {
    let header: Header = options()
        .with_limit(len)
        .deserialize_from(&mut *r)
        .map_err(|e| corrupt(path, e))?;
    if header.format != FORMAT {
        return Err(RunError::Resume(format!(
            "{} has checkpoint format {}, this lbdem ({}) reads format {FORMAT}",
            path.display(),
            header.format,
            env!("CARGO_PKG_VERSION")
        )));
    }
    Ok(header)
}

/// The header of the checkpoint at `path`.
pub fn read_header(path: &Path) -> Result<Header, RunError> {
    let (mut r, len) = open(path)?;
    read_header_from(path, &mut r, len)
}

/// Reads the whole checkpoint at `path` (everything decodes, nothing is missing) and
/// returns its header.
pub fn verify(path: &Path) -> Result<Header, RunError> {
    read(path).map(|c| c.header)
}

/// The whole checkpoint at `path`.
pub(crate) fn read(path: &Path) -> Result<Loaded, RunError> {
    let (mut r, len) = open(path)?;
    let header = read_header_from(path, &mut r, len)?;
    let o = options().with_limit(len);
    let bad = |e: bincode::Error| corrupt(path, e);
    let position: Position = o.deserialize_from(&mut r).map_err(bad)?;
    let state: State = o.deserialize_from(&mut r).map_err(bad)?;
    let extra: Vec<u8> = o.deserialize_from(&mut r).map_err(bad)?;
    let mut n = [0u8; 8];
    r.read_exact(&mut n).map_err(|e| corrupt(path, e))?;
    let n = u64::from_le_bytes(n);
    if n > len {
        return Err(corrupt(
            path,
            "the embedded results file is longer than the file",
        ));
    }
    let mut results = Vec::with_capacity(n as usize);
    (&mut r)
        .take(n)
        .read_to_end(&mut results)
        .map_err(|e| corrupt(path, e))?;
    let mut end = [0u8; 8];
    if results.len() as u64 != n || r.read_exact(&mut end).is_err() || &end != END {
        return Err(corrupt(path, "it is truncated"));
    }
    Ok(Loaded {
        header,
        position,
        state,
        extra,
        results,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{Case, Simulation};

    /// A checkpoint writes the borrowed view and reads the owned state: their bytes are
    /// the same for every engine.
    #[test]
    fn the_state_view_serialises_as_the_state() {
        for text in [
            include_str!("../examples/permeability_sc_array.toml"),
            include_str!("../examples/dem_outlet.toml"),
            include_str!("../examples/validation/fixed_sphere_drag.toml"),
            include_str!("../examples/validation/settling_sphere_gap.toml"),
        ] {
            let case = Case::parse(text, None).unwrap();
            let mut sim = Simulation::new(&case, Some(1)).unwrap();
            sim.step(3).unwrap();
            let view = encode(&sim.engine().state_view());
            assert_eq!(view, encode(&sim.export_state()), "{}", case.kind());
            let back: State = decode(&view).unwrap();
            assert!(back == sim.export_state(), "{}", case.kind());
        }
    }
}
