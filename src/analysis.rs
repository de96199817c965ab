//! `lbdem network`: force-chain metrics of the contact snapshots in a results file.
//!
//! Snapshots are read from `/snapshots/<name>/contacts` (in name order, each with an
//! optional `time_s` attribute and `particles/id`) or, when there is none, from the
//! root `/contacts` (and `/particles/id`). A contacts group holds 1-D `i`, `j` (particle
//! ids), `normal_force` and `tangential_force` (N, magnitudes, or (N, 3) vectors whose
//! norms are taken) and `bonded` (u8). The metrics' time series go back into the file
//! as `/timeseries/network_time_s` and `/timeseries/network_<metric>`, or into a
//! sibling `<name>.network.h5` when the file cannot be written.

use std::path::{Path, PathBuf};

use network::{Contact, Evolution, Metrics, NetworkOptions};

use crate::error::RunError;
use crate::output::io_err;

/// One snapshot's contacts.
#[derive(Clone, Debug)]
pub struct Snapshot {
    /// Its name in the file (`"contacts"` for the root snapshot).
    pub name: String,
    /// Simulated time (s), when recorded.
    pub time_s: f64,
    /// All particle ids, when recorded.
    pub particles: Option<Vec<u64>>,
    /// The contacts.
    pub contacts: Vec<Contact>,
}

/// The metrics of every analysed snapshot and the changes between consecutive ones.
#[derive(Clone, Debug)]
pub struct NetworkReport {
    /// The analysed snapshots' names and times.
    pub snapshots: Vec<(String, f64)>,
    /// Metrics per snapshot.
    pub metrics: Vec<Metrics>,
    /// Changes from snapshot k−1 to k (`None` for the first).
    pub evolution: Vec<Option<Evolution>>,
    /// Where the time series were written.
    pub written_to: Option<PathBuf>,
}

#[cfg(feature = "hdf5")]
fn read_contacts(g: &hdf5::Group, path: &Path) -> Result<Vec<Contact>, RunError> {
    let e = |what: &str, err: hdf5::Error| io_err(path, format!("{}/{what}: {err}", g.name()));
    let ids = |name: &str| -> Result<Vec<u64>, RunError> {
        g.dataset(name)
            .and_then(|d| d.read_raw::<u64>())
            .map_err(|err| e(name, err))
    };
    let (i, j) = (ids("i")?, ids("j")?);
    let n = i.len();
    let force = |name: &str| -> Result<Vec<f64>, RunError> {
        let d = g.dataset(name).map_err(|err| e(name, err))?;
        let v: Vec<f64> = d.read_raw().map_err(|err| e(name, err))?;
        match d.shape().as_slice() {
            [m] if *m == n => Ok(v),
            [m, 3] if *m == n => Ok(v
                .chunks(3)
                .map(|c| (c[0] * c[0] + c[1] * c[1] + c[2] * c[2]).sqrt())
                .collect()),
            s => Err(io_err(
                path,
                format!(
                    "{}/{name}: shape {s:?}, expected ({n},) or ({n}, 3)",
                    g.name()
                ),
            )),
        }
    };
    let (fn_, ft) = (force("normal_force")?, force("tangential_force")?);
    let bonded: Vec<u8> = match g.dataset("bonded") {
        Ok(d) => d.read_raw().map_err(|err| e("bonded", err))?,
        Err(_) => vec![0; n],
    };
    if j.len() != n || bonded.len() != n {
        return Err(io_err(
            path,
            format!("{}: i, j and bonded differ in length", g.name()),
        ));
    }
    Ok((0..n)
        .map(|k| Contact {
            i: i[k],
            j: j[k],
            normal_force: fn_[k],
            tangential_force: ft[k],
            bonded: bonded[k] != 0,
        })
        .collect())
}

/// The `network_*` time-series row of one snapshot: its metrics, and the changes since
/// the snapshot before it (zeros for the first). The in-run series
/// ([`crate::snapshots`]) and `lbdem network` write the same row.
pub fn network_row(m: &Metrics, e: Option<&Evolution>) -> Vec<(String, f64)> {
    let mut row: Vec<(String, f64)> = m
        .scalars()
        .into_iter()
        .map(|(name, v)| (format!("network_{name}"), v))
        .collect();
    let count = |f: &dyn Fn(&Evolution) -> usize| e.map_or(0.0, |e| f(e) as f64);
    row.push(("network_ruptures".into(), count(&|e| e.ruptures())));
    row.push((
        "network_reorganisations".into(),
        count(&|e| e.reorganisations()),
    ));
    row.push((
        "network_new_contacts".into(),
        count(&|e| e.new_contacts.len()),
    ));
    row.push((
        "network_lost_contacts".into(),
        count(&|e| e.lost_contacts.len()),
    ));
    row
}

/// Reads every contact snapshot of a results file.
#[cfg(feature = "hdf5")]
pub fn read_snapshots(path: &Path) -> Result<Vec<Snapshot>, RunError> {
    let file = hdf5::File::open(path).map_err(|e| io_err(path, e))?;
    let particles = |g: &hdf5::Group| {
        g.dataset("particles/id")
            .and_then(|d| d.read_raw::<u64>())
            .ok()
    };
    let mut out = Vec::new();
    if let Ok(snaps) = file.group("snapshots") {
        let mut names = snaps.member_names().map_err(|e| io_err(path, e))?;
        names.sort();
        for name in names {
            let g = snaps.group(&name).map_err(|e| io_err(path, e))?;
            let Ok(c) = g.group("contacts") else { continue };
            let time_s = g
                .attr("time_s")
                .and_then(|a| a.read_scalar::<f64>())
                .unwrap_or(f64::NAN);
            out.push(Snapshot {
                name,
                time_s,
                particles: particles(&g),
                contacts: read_contacts(&c, path)?,
            });
        }
    }
    if out.is_empty() {
        let c = file.group("contacts").map_err(|_| {
            io_err(path, "no /contacts and no /snapshots/*/contacts: this file holds no contact network (run a kind that writes particles, e.g. packing)")
        })?;
        let time_s = file
            .attr("time_s")
            .and_then(|a| a.read_scalar::<f64>())
            .unwrap_or(0.0);
        out.push(Snapshot {
            name: "contacts".into(),
            time_s,
            particles: particles(&file),
            contacts: read_contacts(&c, path)?,
        });
    }
    Ok(out)
}

/// Analyses the snapshots of `path` (only number `only` when given; negative counts
/// from the end) and writes the time series.
#[cfg(feature = "hdf5")]
pub fn analyse(
    path: &Path,
    only: Option<i64>,
    options: &NetworkOptions,
) -> Result<NetworkReport, RunError> {
    let mut snaps = read_snapshots(path)?;
    if let Some(k) = only {
        let n = snaps.len() as i64;
        let idx = if k < 0 { n + k } else { k };
        if !(0..n).contains(&idx) {
            return Err(io_err(
                path,
                format!(
                    "--snapshot {k}: the file has {n} snapshot(s), 0 to {}",
                    n - 1
                ),
            ));
        }
        snaps = vec![snaps.swap_remove(idx as usize)];
    }
    let metrics: Vec<Metrics> = snaps
        .iter()
        .map(|s| network::metrics(s.particles.as_deref(), &s.contacts, options))
        .collect();
    let evolution: Vec<Option<Evolution>> = (0..snaps.len())
        .map(|k| {
            (k > 0).then(|| network::evolution(&snaps[k - 1].contacts, &snaps[k].contacts, options))
        })
        .collect();
    let mut report = NetworkReport {
        snapshots: snaps.iter().map(|s| (s.name.clone(), s.time_s)).collect(),
        metrics,
        evolution,
        written_to: None,
    };
    report.written_to = Some(write_series(path, &report)?);
    Ok(report)
}

#[cfg(feature = "hdf5")]
fn write_series(path: &Path, r: &NetworkReport) -> Result<PathBuf, RunError> {
    let (file, target) = match hdf5::File::open_rw(path) {
        Ok(f) => (f, path.to_path_buf()),
        Err(_) => {
            let sibling = path.with_extension("network.h5");
            (
                hdf5::File::create(&sibling).map_err(|e| io_err(&sibling, e))?,
                sibling,
            )
        }
    };
    let e = |err: hdf5::Error| io_err(&target, err);
    let ts = match file.group("timeseries") {
        Ok(g) => g,
        Err(_) => file.create_group("timeseries").map_err(e)?,
    };
    let mut columns: Vec<(String, Vec<f64>)> = vec![(
        "network_time_s".into(),
        r.snapshots.iter().map(|s| s.1).collect(),
    )];
    for (k, m) in r.metrics.iter().enumerate() {
        for (i, (name, v)) in network_row(m, r.evolution[k].as_ref())
            .into_iter()
            .enumerate()
        {
            if k == 0 {
                columns.push((name, Vec::new()));
            }
            columns[i + 1].1.push(v);
        }
    }
    for (name, values) in columns {
        if ts.link_exists(&name) {
            ts.unlink(&name).map_err(e)?;
        }
        ts.new_dataset_builder()
            .with_data(&values[..])
            .create(name.as_str())
            .map_err(e)?;
    }
    file.flush().map_err(e)?;
    Ok(target)
}

/// Without HDF5 there is nothing to read.
#[cfg(not(feature = "hdf5"))]
pub fn analyse(
    path: &Path,
    _only: Option<i64>,
    _options: &NetworkOptions,
) -> Result<NetworkReport, RunError> {
    Err(io_err(
        path,
        "this build has no HDF5 support (feature `hdf5`)",
    ))
}
