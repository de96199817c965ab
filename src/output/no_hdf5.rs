//! Stand-in for `results.h5` in builds without the `hdf5` feature: writes nothing.

use std::path::{Path, PathBuf};

use crate::error::RunError;
use crate::units::Units;

/// One dataset of [`ResultsFile::write_columns`].
pub enum Column<'a> {
    /// Reals with this many components per row.
    F64(&'a str, &'a [f64], usize),
    /// Unsigned integers (ids).
    U64(&'a str, &'a [u64]),
    /// Bytes (flags).
    U8(&'a str, &'a [u8]),
}

/// Does nothing; `summary.json` and the case file are still written.
pub struct ResultsFile {
    dir: PathBuf,
}

impl ResultsFile {
    /// Warns once that no results file is written.
    pub fn create(path: &Path, _kind: &str, _case: &str, _units: &Units) -> Result<Self, RunError> {
        eprintln!(
            "warning: built without HDF5; {} is not written",
            path.display()
        );
        Ok(Self::at(path))
    }
    fn at(path: &Path) -> Self {
        Self {
            dir: path.parent().map(Path::to_path_buf).unwrap_or_default(),
        }
    }
    /// The output directory (where the results file would be).
    pub fn dir(&self) -> &Path {
        &self.dir
    }
    /// Nothing to reopen.
    pub fn open_working(path: &Path) -> Result<Self, RunError> {
        Ok(Self::at(path))
    }
    /// None written.
    pub fn rows(&self) -> usize {
        0
    }
    /// No file to embed in a checkpoint.
    pub fn flushed(&self) -> Result<Option<&Path>, RunError> {
        Ok(None)
    }
    /// No-op.
    pub fn publish(&mut self) -> Result<(), RunError> {
        Ok(())
    }
    /// No-op.
    pub fn close(self) -> Result<(), RunError> {
        Ok(())
    }
    /// No-op.
    pub fn append(&mut self, _t: f64, _v: &[(&str, f64)]) -> Result<(), RunError> {
        Ok(())
    }
    /// No-op.
    pub fn append_to(&mut self, _n: &str, _t: f64, _v: &[(&str, f64)]) -> Result<(), RunError> {
        Ok(())
    }
    /// Nothing is written.
    pub fn table_rows(&self, _n: &str) -> usize {
        0
    }
    /// No-op.
    pub fn write_fluid_planes(
        &self,
        _group: &str,
        _d: [usize; 3],
        _plane: impl FnMut(usize, &mut [f64], &mut [f64], &mut [u8]),
    ) -> Result<(), RunError> {
        Ok(())
    }
    /// No-op.
    pub fn write_field(
        &self,
        _g: &str,
        _n: &str,
        _d: [usize; 3],
        _v: &[f64],
    ) -> Result<(), RunError> {
        Ok(())
    }

    pub fn write_columns(&self, _g: &str, _c: &[Column<'_>]) -> Result<(), RunError> {
        Ok(())
    }
    /// No-op.
    pub fn set_group_attr(&self, _g: &str, _n: &str, _v: f64) -> Result<(), RunError> {
        Ok(())
    }
    /// No-op.
    pub fn set_attr(&self, _n: &str, _v: f64) -> Result<(), RunError> {
        Ok(())
    }
}
