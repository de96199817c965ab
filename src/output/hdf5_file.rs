//! `results.h5`, written incrementally: every time-series row is appended to resizable
//! datasets of a working copy (`results.h5.part`), and the working copy is published
//! as `results.h5` — copied to a temporary sibling, synced and renamed into place — at
//! most every [`PUBLISH_INTERVAL`] and at the end (by a rename). A reader, or a run
//! killed at any moment, therefore finds a whole `results.h5`: the end's, or one of at
//! most a few seconds before. HDF5 has no journal, so a file being written in place can
//! be left unreadable by a kill; the working copy may be, the published one is not.

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use hdf5::types::VarLenUnicode;

use super::{io_err, sync_and_rename, working_path};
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

/// The shortest time between two publications of `results.h5` while rows are appended;
/// a large file waits longer ([`PUBLISH_COST_FACTOR`]).
pub const PUBLISH_INTERVAL: Duration = Duration::from_secs(2);
/// A publication waits at least this many times as long as the last one took, so that
/// copying a large file (snapshots) costs at most a tenth of the run's time.
pub const PUBLISH_COST_FACTOR: u32 = 10;

/// An open results file.
pub struct ResultsFile {
    file: hdf5::File,
    /// The working copy.
    path: PathBuf,
    /// Where it is published.
    published: PathBuf,
    last_publish: Option<Instant>,
    /// How long the last publication took.
    publish_cost: Duration,
    /// The appendable tables: the main one (`time_s`) first, then e.g. the network's
    /// (`network_time_s`), each with its own time column.
    tables: Vec<Table>,
}

/// Time series that grow a row at a time, sharing a time column of `/timeseries`.
struct Table {
    time_name: String,
    time: hdf5::Dataset,
    series: Vec<(String, hdf5::Dataset)>,
    rows: usize,
}

/// The main table's time column.
const MAIN_TIME: &str = "time_s";

impl ResultsFile {
    /// Creates the file with its root attributes and `/units` (its working copy, then
    /// publishes it at `path`).
    pub fn create(
        path: &Path,
        kind: &str,
        case_toml: &str,
        units: &Units,
    ) -> Result<Self, RunError> {
        let work = working_path(path);
        let e = |err: hdf5::Error| io_err(&work, err);
        let file = hdf5::File::create(&work).map_err(e)?;
        let mut this = Self {
            file,
            path: work.clone(),
            published: path.to_path_buf(),
            last_publish: None,
            publish_cost: Duration::ZERO,
            tables: Vec::new(),
        };
        this.string_attr("lbdem_version", env!("CARGO_PKG_VERSION"))?;
        this.string_attr("kind", kind)?;
        this.string_attr("case_toml", case_toml)?;
        let g = this.file.create_group("units").map_err(e)?;
        for (name, v) in [
            ("dx_m", units.dx),
            ("dt_s", units.dt),
            ("rho_kg_m3", units.rho),
        ] {
            g.new_attr::<f64>()
                .create(name)
                .and_then(|a| a.write_scalar(&v))
                .map_err(e)?;
        }
        this.file.create_group("timeseries").map_err(e)?;
        this.publish()?;
        Ok(this)
    }

    /// Reopens the working copy of the results file published at `path` (written by
    /// the caller, e.g. from a checkpoint) to append to it.
    pub fn open_working(path: &Path) -> Result<Self, RunError> {
        let work = working_path(path);
        let e = |err: hdf5::Error| io_err(&work, err);
        let file = hdf5::File::open_rw(&work).map_err(e)?;
        Ok(Self {
            file,
            path: work,
            published: path.to_path_buf(),
            last_publish: None,
            publish_cost: Duration::ZERO,
            tables: Vec::new(),
        })
    }

    /// The output directory (the published file's).
    pub fn dir(&self) -> &Path {
        self.published.parent().unwrap_or(Path::new(""))
    }

    /// Rows of the main time series (`time_s`) written.
    pub fn rows(&self) -> usize {
        self.table_rows(MAIN_TIME)
    }

    /// Rows written of the table whose time column is `time_name` (those of a reopened
    /// file included).
    pub fn table_rows(&self, time_name: &str) -> usize {
        match self.tables.iter().find(|t| t.time_name == time_name) {
            Some(t) => t.rows,
            None => self
                .file
                .dataset(&format!("timeseries/{time_name}"))
                .map_or(0, |d| d.size()),
        }
    }

    /// The working copy, flushed: what a checkpoint embeds.
    pub fn flushed(&self) -> Result<Option<&Path>, RunError> {
        self.file.flush().map_err(|err| io_err(&self.path, err))?;
        Ok(Some(&self.path))
    }

    /// Publishes the working copy now: flushed, copied to a temporary sibling of the
    /// published file, synced, renamed over it.
    pub fn publish(&mut self) -> Result<(), RunError> {
        let t0 = Instant::now();
        self.file.flush().map_err(|err| io_err(&self.path, err))?;
        let work = self.path.clone();
        let tmp = self.published.with_extension("h5.tmp");
        std::fs::copy(&work, &tmp).map_err(|err| io_err(&tmp, err))?;
        sync_and_rename(&tmp, &self.published)?;
        self.last_publish = Some(Instant::now());
        self.publish_cost = t0.elapsed();
        Ok(())
    }

    /// Publishes when the last publication is older than [`PUBLISH_INTERVAL`] and than
    /// [`PUBLISH_COST_FACTOR`] times what it took.
    pub fn publish_due(&mut self) -> Result<(), RunError> {
        let wait = PUBLISH_INTERVAL.max(self.publish_cost * PUBLISH_COST_FACTOR);
        if self.last_publish.is_none_or(|t| t.elapsed() >= wait) {
            self.publish()?;
        }
        Ok(())
    }

    /// Closes the file and renames the working copy over the published one.
    pub fn close(self) -> Result<(), RunError> {
        let Self {
            file,
            path,
            published,
            tables,
            ..
        } = self;
        file.flush().map_err(|err| io_err(&path, err))?;
        drop(tables);
        drop(file);
        sync_and_rename(&path, &published)
    }

    fn string_attr(&self, name: &str, value: &str) -> Result<(), RunError> {
        let v: VarLenUnicode = value
            .parse()
            .map_err(|err| io_err(&self.path, format!("attribute {name}: {err}")))?;
        self.file
            .new_attr::<VarLenUnicode>()
            .create(name)
            .and_then(|a| a.write_scalar(&v))
            .map_err(|err| io_err(&self.path, err))
    }

    /// Appends one row: `time_s` and one value per named series (the same names, in
    /// the same order, at every call), then flushes (and publishes when due).
    pub fn append(&mut self, time_s: f64, values: &[(&str, f64)]) -> Result<(), RunError> {
        self.append_to(MAIN_TIME, time_s, values)
    }

    /// Appends one row to the table of `/timeseries` whose time column is `time_name`
    /// (e.g. `network_time_s` beside `network_*` series, at their own times): the same
    /// names in the same order at every call. A reopened file's series are found by
    /// name.
    pub fn append_to(
        &mut self,
        time_name: &str,
        time: f64,
        values: &[(&str, f64)],
    ) -> Result<(), RunError> {
        let e = |err: hdf5::Error| io_err(&self.path, err);
        let k = match self.tables.iter().position(|t| t.time_name == time_name) {
            Some(k) => k,
            None => {
                let g = self.file.group("timeseries").map_err(e)?;
                let make = |name: &str| match g.dataset(name) {
                    Ok(d) => Ok(d),
                    Err(_) => g.new_dataset::<f64>().chunk(256).shape(0..).create(name),
                };
                let time = make(time_name).map_err(e)?;
                let rows = time.size();
                let mut series = Vec::with_capacity(values.len());
                for (name, _) in values {
                    series.push((name.to_string(), make(name).map_err(e)?));
                }
                self.tables.push(Table {
                    time_name: time_name.to_string(),
                    time,
                    series,
                    rows,
                });
                self.tables.len() - 1
            }
        };
        let table = &mut self.tables[k];
        assert_eq!(
            values.len(),
            table.series.len(),
            "time-series columns changed"
        );
        let n = table.rows + 1;
        let write = |ds: &hdf5::Dataset, v: f64| -> hdf5::Result<()> {
            ds.resize(n)?;
            ds.write_slice(&[v][..], n - 1..n)
        };
        write(&table.time, time).map_err(e)?;
        for ((name, ds), (vname, v)) in table.series.iter().zip(values) {
            debug_assert_eq!(name, vname);
            write(ds, *v).map_err(e)?;
        }
        table.rows = n;
        self.file.flush().map_err(e)?;
        self.publish_due()
    }

    /// Creates the groups that hold `path` (`a` and `a/b` of `a/b/c`).
    fn groups_above(&self, path: &str) -> Result<(), RunError> {
        let mut prefix = String::new();
        let parts: Vec<&str> = path.split('/').filter(|p| !p.is_empty()).collect();
        for part in &parts[..parts.len().saturating_sub(1)] {
            if !prefix.is_empty() {
                prefix.push('/');
            }
            prefix.push_str(part);
            if !self.file.link_exists(&prefix) {
                self.file
                    .create_group(&prefix)
                    .map_err(|err| io_err(&self.path, err))?;
            }
        }
        Ok(())
    }

    /// Writes (or replaces) the fluid state as the group `group` (`fluid` for the final
    /// one), one x-plane at a time so that no
    /// field of the whole lattice is held: `plane(x, velocity, density, solid)` fills
    /// the plane's velocity (m/s, `(ny, nz, 3)` C order), density (kg/m³, `(ny, nz)`)
    /// and solid flags (1 on non-fluid nodes).
    pub fn write_fluid_planes(
        &self,
        group: &str,
        dims: [usize; 3],
        mut plane: impl FnMut(usize, &mut [f64], &mut [f64], &mut [u8]),
    ) -> Result<(), RunError> {
        use ndarray::{ArrayView2, ArrayView3, s};
        let e = |err: hdf5::Error| io_err(&self.path, err);
        if self.file.link_exists(group) {
            self.file.unlink(group).map_err(e)?;
        }
        self.groups_above(group)?;
        let g = self.file.create_group(group).map_err(e)?;
        let [nx, ny, nz] = dims;
        let velocity = g
            .new_dataset::<f64>()
            .shape([nx, ny, nz, 3])
            .create("velocity")
            .map_err(e)?;
        let density = g
            .new_dataset::<f64>()
            .shape([nx, ny, nz])
            .create("density")
            .map_err(e)?;
        let solid = g
            .new_dataset::<u8>()
            .shape([nx, ny, nz])
            .create("solid")
            .map_err(e)?;
        let (mut u, mut rho, mut flags) = (
            vec![0.0; ny * nz * 3],
            vec![0.0; ny * nz],
            vec![0u8; ny * nz],
        );
        let shape = |err: ndarray::ShapeError| io_err(&self.path, err);
        for x in 0..nx {
            plane(x, &mut u, &mut rho, &mut flags);
            velocity
                .write_slice(
                    ArrayView3::from_shape((ny, nz, 3), &u[..]).map_err(shape)?,
                    s![x, .., .., ..],
                )
                .map_err(e)?;
            density
                .write_slice(
                    ArrayView2::from_shape((ny, nz), &rho[..]).map_err(shape)?,
                    s![x, .., ..],
                )
                .map_err(e)?;
            solid
                .write_slice(
                    ArrayView2::from_shape((ny, nz), &flags[..]).map_err(shape)?,
                    s![x, .., ..],
                )
                .map_err(e)?;
        }
        self.file.flush().map_err(e)
    }

    /// Writes a scalar lattice field (x fastest in `data`) as the dataset
    /// `group/name` of shape `(nx, ny, nz)`, replacing an older one; a plane at a time,
    /// with no copy of the whole field.
    pub fn write_field(
        &self,
        group: &str,
        name: &str,
        dims: [usize; 3],
        data: &[f64],
    ) -> Result<(), RunError> {
        use ndarray::{ArrayView2, s};
        let e = |err: hdf5::Error| io_err(&self.path, err);
        let g = if self.file.link_exists(group) {
            self.file.group(group).map_err(e)?
        } else {
            self.file.create_group(group).map_err(e)?
        };
        if g.link_exists(name) {
            g.unlink(name).map_err(e)?;
        }
        let [nx, ny, nz] = dims;
        let d = g
            .new_dataset::<f64>()
            .shape([nx, ny, nz])
            .create(name)
            .map_err(e)?;
        let mut plane = vec![0.0; ny * nz];
        for x in 0..nx {
            for y in 0..ny {
                for z in 0..nz {
                    plane[y * nz + z] = data[x + nx * (y + ny * z)];
                }
            }
            let view = ArrayView2::from_shape((ny, nz), &plane[..])
                .map_err(|err| io_err(&self.path, err))?;
            d.write_slice(view, s![x, .., ..]).map_err(e)?;
        }
        self.file.flush().map_err(e)
    }

    /// Writes (or replaces) a group of columns: `(name, values, components)`, each a
    /// dataset of shape (n,) or (n, components).
    pub fn write_columns(&self, group: &str, columns: &[Column<'_>]) -> Result<(), RunError> {
        let e = |err: hdf5::Error| io_err(&self.path, err);
        if self.file.link_exists(group) {
            self.file.unlink(group).map_err(e)?;
        }
        // Intermediate groups of a nested path (e.g. snapshots/000010/particles).
        self.groups_above(group)?;
        let g = self.file.create_group(group).map_err(e)?;
        for c in columns {
            match c {
                Column::F64(name, v, k) => {
                    let b = g.new_dataset::<f64>();
                    let d = if *k == 1 {
                        b.shape([v.len()]).create(*name)
                    } else {
                        b.shape([v.len() / k, *k]).create(*name)
                    };
                    d.and_then(|d| d.write_raw(v)).map_err(e)?;
                }
                Column::U64(name, v) => {
                    g.new_dataset::<u64>()
                        .shape([v.len()])
                        .create(*name)
                        .and_then(|d| d.write_raw(v))
                        .map_err(e)?;
                }
                Column::U8(name, v) => {
                    g.new_dataset::<u8>()
                        .shape([v.len()])
                        .create(*name)
                        .and_then(|d| d.write_raw(v))
                        .map_err(e)?;
                }
            }
        }
        self.file.flush().map_err(e)
    }

    /// Sets a numeric attribute on a group (created if needed).
    pub fn set_group_attr(&self, group: &str, name: &str, value: f64) -> Result<(), RunError> {
        let e = |err: hdf5::Error| io_err(&self.path, err);
        let g = match self.file.group(group) {
            Ok(g) => g,
            Err(_) => self.file.create_group(group).map_err(e)?,
        };
        if g.attr(name).is_ok() {
            g.delete_attr(name).map_err(e)?;
        }
        g.new_attr::<f64>()
            .create(name)
            .and_then(|a| a.write_scalar(&value))
            .map_err(e)
    }

    /// Sets a numeric attribute on the root (e.g. the summary's headline numbers).
    pub fn set_attr(&self, name: &str, value: f64) -> Result<(), RunError> {
        let e = |err: hdf5::Error| io_err(&self.path, err);
        if self.file.attr(name).is_ok() {
            self.file.delete_attr(name).map_err(e)?;
        }
        self.file
            .new_attr::<f64>()
            .create(name)
            .and_then(|a| a.write_scalar(&value))
            .map_err(e)
    }
}
