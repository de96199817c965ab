//! What a run leaves in its output directory: the case as run, `results.h5`
//! (written as the run goes) and `summary.json` (written atomically at the end).
//!
//! The HDF5 layout is an interface (docs/output.md): root attributes `lbdem_version`,
//! `kind`, `case_toml`; `/units` with `dx_m`, `dt_s`, `rho_kg_m3`; `/fluid/{velocity,
//! density, solid}` for the final state; `/timeseries/<name>` beside `/timeseries/time_s`.

mod dem_state;
#[cfg(feature = "hdf5")]
mod hdf5_file;
pub mod vtk;
#[cfg(feature = "hdf5")]
pub use hdf5_file::{Column, ResultsFile};
#[cfg(not(feature = "hdf5"))]
mod no_hdf5;
#[cfg(not(feature = "hdf5"))]
pub use no_hdf5::{Column, ResultsFile};

/// The working copy of the results file published at `path` (`results.h5.part`).
pub fn working_path(path: &Path) -> PathBuf {
    let mut name = path.file_name().unwrap_or_default().to_os_string();
    name.push(".part");
    path.with_file_name(name)
}

use std::path::{Path, PathBuf};

use serde_json::{Map, Value};

use crate::error::RunError;

pub(crate) use dem_state::{write_breaks, write_dem_records, write_dem_state};

/// Name of the copy of the case file in the output directory.
pub const CASE_FILE: &str = "case.toml";
/// Name of the results file.
pub const RESULTS_FILE: &str = "results.h5";
/// Name of the summary.
pub const SUMMARY_FILE: &str = "summary.json";

/// The output directory of one run.
#[derive(Clone, Debug)]
pub struct OutputDir {
    dir: PathBuf,
}

impl OutputDir {
    /// Creates `dir`; refuses an existing one unless `force` (then stale results of
    /// the earlier run are removed first).
    pub fn prepare(dir: &Path, force: bool) -> Result<Self, RunError> {
        if dir.exists() {
            if !force {
                return Err(RunError::OutputExists(dir.to_path_buf()));
            }
            let stale = [
                CASE_FILE,
                RESULTS_FILE,
                SUMMARY_FILE,
                &format!("{RESULTS_FILE}.part"),
                crate::checkpoint::CHECKPOINT_FILE,
            ];
            for f in stale {
                let p = dir.join(f);
                if p.exists() {
                    std::fs::remove_file(&p).map_err(|e| io_err(&p, e))?;
                }
            }
            for d in [crate::snapshots::PARAVIEW_DIR, "structures"] {
                let p = dir.join(d);
                if p.is_dir() {
                    std::fs::remove_dir_all(&p).map_err(|e| io_err(&p, e))?;
                }
            }
        }
        std::fs::create_dir_all(dir).map_err(|e| io_err(dir, e))?;
        Ok(Self {
            dir: dir.to_path_buf(),
        })
    }

    /// An existing run's directory (a resumed run's), as it is.
    pub fn existing(dir: &Path) -> Self {
        Self {
            dir: dir.to_path_buf(),
        }
    }

    /// The directory.
    pub fn path(&self) -> &Path {
        &self.dir
    }

    /// Path of a file in it.
    pub fn file(&self, name: &str) -> PathBuf {
        self.dir.join(name)
    }

    /// Writes the case as run.
    pub fn write_case(&self, source: &str) -> Result<(), RunError> {
        write_atomic(&self.file(CASE_FILE), source.as_bytes())
    }

    /// Writes `summary.json` (pretty, keys in insertion order).
    pub fn write_summary(&self, summary: &Map<String, Value>) -> Result<(), RunError> {
        let text = serde_json::to_string_pretty(summary).expect("a JSON map serialises");
        write_atomic(&self.file(SUMMARY_FILE), format!("{text}\n").as_bytes())
    }
}

/// Writes `bytes` to a temporary sibling, then renames it over `path`: readers see the
/// old file or the new one, never a part.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), RunError> {
    let tmp = path.with_extension("tmp");
    std::fs::write(&tmp, bytes).map_err(|e| io_err(&tmp, e))?;
    std::fs::rename(&tmp, path).map_err(|e| io_err(path, e))
}

/// Syncs `tmp`, renames it over `path` and syncs the directory, so that after a crash
/// `path` is the old file or the new one, whole.
pub(crate) fn sync_and_rename(tmp: &Path, path: &Path) -> Result<(), RunError> {
    std::fs::File::open(tmp)
        .and_then(|f| f.sync_all())
        .map_err(|e| io_err(tmp, e))?;
    std::fs::rename(tmp, path).map_err(|e| io_err(path, e))?;
    // The directory entry too; best effort (not every file system syncs directories).
    if let Some(dir) = path.parent()
        && let Ok(d) = std::fs::File::open(if dir.as_os_str().is_empty() {
            Path::new(".")
        } else {
            dir
        })
    {
        let _ = d.sync_all();
    }
    Ok(())
}

/// Writes `bytes` to `path` and syncs it.
pub(crate) fn write_synced(path: &Path, bytes: &[u8]) -> Result<(), RunError> {
    use std::io::Write as _;
    std::fs::File::create(path)
        .and_then(|mut f| {
            f.write_all(bytes)?;
            f.sync_all()
        })
        .map_err(|e| io_err(path, e))
}

pub(crate) fn io_err(path: &Path, e: impl std::fmt::Display) -> RunError {
    RunError::Output {
        path: path.to_path_buf(),
        message: e.to_string(),
    }
}

/// Reorders an x-fastest field of `dims` with `comp` components per node into the
/// C order of an `(nx, ny, nz, comp)` dataset.
pub fn to_c_order<T: Copy + Default>(data: &[T], dims: [usize; 3], comp: usize) -> Vec<T> {
    let [nx, ny, nz] = dims;
    let mut out = vec![T::default(); data.len()];
    for z in 0..nz {
        for y in 0..ny {
            for x in 0..nx {
                let src = (x + nx * (y + ny * z)) * comp;
                let dst = ((x * ny + y) * nz + z) * comp;
                out[dst..dst + comp].copy_from_slice(&data[src..src + comp]);
            }
        }
    }
    out
}

/// A LAMMPS data file of `sys` for `atom_style sphere` (columns: id type diameter
/// density x y z; ids are lbdem's + 1), SI units (`units si`), the box of the first six
/// walls (x, y, z lower and upper planes, as a packing has them); `None` without them.
pub fn lammps_data(sys: &dem::DemSystem) -> Option<String> {
    use std::fmt::Write as _;
    let p = &sys.particles;
    let w = &sys.walls;
    if w.len() < 6 {
        return None;
    }
    let (lo, hi) = (
        [w[0].point.x, w[2].point.y, w[4].point.z],
        [w[1].point.x, w[3].point.y, w[5].point.z],
    );
    let mut s = String::from("LAMMPS data file written by lbdem (atom_style sphere, units si)\n\n");
    let _ = writeln!(s, "{} atoms\n1 atom types\n", p.len());
    for (d, name) in ["x", "y", "z"].iter().enumerate() {
        let _ = writeln!(s, "{:.9e} {:.9e} {name}lo {name}hi", lo[d], hi[d]);
    }
    s.push_str("\nAtoms # sphere\n\n");
    for i in 0..p.len() {
        let x = p.position[i];
        let density = p.mass[i] / (4.0 / 3.0 * std::f64::consts::PI * p.radius[i].powi(3));
        let _ = writeln!(
            s,
            "{} 1 {:.9e} {:.6e} {:.9e} {:.9e} {:.9e}",
            p.id[i] + 1,
            2.0 * p.radius[i],
            density,
            x.x,
            x.y,
            x.z
        );
    }
    Some(s)
}
