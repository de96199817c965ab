//! Snapshots of a particle run, taken as it goes (docs/output.md, docs/paraview.md):
//! the state in `results.h5` (`/snapshots/<step>/{particles, bonds, contacts, walls,
//! fragments}`, attribute `time_s`), the force-chain network of its live contacts
//! appended to `/timeseries/network_*` (the row `lbdem network` computes from the same
//! snapshot), and ParaView files in `paraview/` with a `.pvd` collection each.
//!
//! The same [`Recorder`] serves every particle kind; what it remembers between
//! snapshots (the previous contacts, the collections' frames) is part of a checkpoint.

use std::collections::BTreeMap;
use std::path::Path;

use dem::{DemSystem, Fragments};
use network::{Contact, NetworkOptions};
use serde::Deserialize;

use crate::case::Context;
use crate::error::{CaseError, RunError};
use crate::output::vtk::{self, Array, Values};
use crate::output::{Column, ResultsFile};

/// The folder of the ParaView files in the output directory.
pub const PARAVIEW_DIR: &str = "paraview";

/// `[snapshots]`: what a particle run records besides its time series.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SnapshotSection {
    /// Time between snapshots (s), rounded to a whole number of output intervals;
    /// `sand_production`: duration / 10; `dem`: every output interval.
    pub interval: Option<f64>,
    /// `sand_production`: the fluid's velocity and density with every n-th snapshot
    /// (and the last); 5.
    pub fluid_every: Option<u64>,
    /// `sand_production`: the sample's absolute permeability with every n-th snapshot
    /// (and the last); 0 for never; 5 (the first, the middle and the last by default).
    pub permeability_every: Option<u64>,
    /// `sand_production`: tolerance of the permeability's steady state (relative change
    /// of k between checks of 100 steps); 1e-5.
    pub permeability_tolerance: Option<f64>,
    /// The force-chain network of every snapshot into `/timeseries/network_*`; true.
    #[serde(default = "yes")]
    pub network: bool,
    /// A contact is strong above this factor times the mean normal force; 1.
    #[serde(default = "one")]
    pub strong_factor: f64,
    /// ParaView files of every snapshot in `paraview/`; true.
    #[serde(default = "yes")]
    pub paraview: bool,
}

fn yes() -> bool {
    true
}
fn one() -> f64 {
    1.0
}

impl Default for SnapshotSection {
    fn default() -> Self {
        Self {
            interval: None,
            fluid_every: None,
            permeability_every: None,
            permeability_tolerance: None,
            network: true,
            strong_factor: 1.0,
            paraview: true,
        }
    }
}

impl SnapshotSection {
    /// Checks the values; `kind_keys`: which of the optional keys the kind reads (the
    /// others are refused).
    pub fn validate(&self, ctx: &Context, kind_keys: &[&str]) -> Result<(), CaseError> {
        let given = [
            ("interval", self.interval.is_some()),
            ("fluid_every", self.fluid_every.is_some()),
            ("permeability_every", self.permeability_every.is_some()),
            (
                "permeability_tolerance",
                self.permeability_tolerance.is_some(),
            ),
        ];
        for (key, is) in given {
            if is && !kind_keys.contains(&key) {
                return Err(ctx.invalid(
                    &format!("snapshots.{key}"),
                    "(given)".into(),
                    format!(
                        "this kind does not read it; it reads {}",
                        if kind_keys.is_empty() {
                            "snapshots.paraview only".to_string()
                        } else {
                            kind_keys
                                .iter()
                                .map(|k| format!("snapshots.{k}"))
                                .collect::<Vec<_>>()
                                .join(", ")
                        }
                    ),
                ));
            }
        }
        if let Some(v) = self.interval
            && !(v.is_finite() && v > 0.0)
        {
            return Err(ctx.invalid(
                "snapshots.interval",
                v.to_string(),
                "must be positive (s)".into(),
            ));
        }
        if self.fluid_every == Some(0) {
            return Err(ctx.invalid(
                "snapshots.fluid_every",
                "0".into(),
                "must be ≥ 1 (the fluid with every n-th snapshot)".into(),
            ));
        }
        if let Some(t) = self.permeability_tolerance
            && !(t > 0.0 && t < 1.0)
        {
            return Err(ctx.invalid(
                "snapshots.permeability_tolerance",
                t.to_string(),
                "must be in (0, 1)".into(),
            ));
        }
        if !(self.strong_factor.is_finite() && self.strong_factor > 0.0) {
            return Err(ctx.invalid(
                "snapshots.strong_factor",
                self.strong_factor.to_string(),
                "must be positive (1: strong above the mean normal force)".into(),
            ));
        }
        Ok(())
    }

    /// The network options of the in-run metrics.
    pub fn network_options(&self) -> NetworkOptions {
        NetworkOptions {
            strong_factor: self.strong_factor,
            ..NetworkOptions::default()
        }
    }
}

/// What a [`Recorder`] carries from one snapshot to the next (a checkpoint holds it).
#[derive(Clone, Debug, Default, serde::Serialize, serde::Deserialize)]
pub struct RecorderState {
    /// Snapshots taken.
    pub count: u64,
    /// The step of the last one.
    pub last_step: Option<u64>,
    /// The previous snapshot's contacts, for the ruptures and reorganisations.
    previous: Option<Vec<Contact>>,
    /// The frames `(time, file)` of each ParaView collection, by its name.
    frames: BTreeMap<String, Vec<(f64, String)>>,
}

/// Takes the snapshots of a run.
#[derive(Clone, Debug)]
pub struct Recorder {
    /// Network metrics into the time series.
    pub network: bool,
    /// ParaView files.
    pub paraview: bool,
    /// The network's options.
    pub options: NetworkOptions,
    /// What is carried between snapshots.
    pub state: RecorderState,
}

/// The name of the snapshot at `step` (names sort in time order).
pub fn snapshot_name(step: u64) -> String {
    format!("{step:09}")
}

/// The contacts of `sys` as the network crate takes them.
pub fn contacts_of(sys: &DemSystem) -> Vec<Contact> {
    sys.contacts()
        .into_iter()
        .map(|c| Contact {
            i: c.i,
            j: c.j,
            normal_force: c.normal_force,
            tangential_force: c.tangential_force,
            bonded: c.bonded,
        })
        .collect()
}

impl Recorder {
    /// A recorder of `section`'s choices.
    pub fn new(section: &SnapshotSection) -> Self {
        Self {
            network: section.network,
            paraview: section.paraview,
            options: section.network_options(),
            state: RecorderState::default(),
        }
    }

    /// Takes a snapshot of `sys` at `step`, `time`: the state into `results.h5`, the
    /// network row into the time series, the ParaView files; returns the snapshot's
    /// name. Nothing (`None`) when the last snapshot was of this step already (a run
    /// stopped at a snapshot).
    pub fn take(
        &mut self,
        results: &mut ResultsFile,
        step: u64,
        time: f64,
        sys: &DemSystem,
    ) -> Result<Option<String>, RunError> {
        if self.state.last_step == Some(step) {
            return Ok(None);
        }
        self.state.last_step = Some(step);
        let name = snapshot_name(step);
        let group = format!("snapshots/{name}");
        crate::output::write_dem_state(results, &format!("{group}/"), sys)?;
        results.set_group_attr(&group, "time_s", time)?;
        let fragments = Fragments::of(&sys.particles, &sys.bonds);
        let sizes: Vec<u64> = fragments.sizes.iter().map(|&s| s as u64).collect();
        results.write_columns(
            &format!("{group}/fragments"),
            &[
                Column::U64("size", &sizes),
                Column::F64("mass_kg", &fragments.masses, 1),
            ],
        )?;
        let contacts = contacts_of(sys);
        let mut threshold = None;
        if self.network {
            let m = network::metrics(Some(&sys.particles.id), &contacts, &self.options);
            let ev = self
                .state
                .previous
                .as_ref()
                .map(|b| network::evolution(b, &contacts, &self.options));
            let row = crate::analysis::network_row(&m, ev.as_ref());
            let row: Vec<(&str, f64)> = row.iter().map(|(k, v)| (k.as_str(), *v)).collect();
            results.append_to("network_time_s", time, &row)?;
            let hist: Vec<u64> = m.degree.histogram.iter().map(|&h| h as u64).collect();
            // The strong contacts ruptured (lost or weakened) and the contacts that
            // turned strong (from weak or new) since the previous snapshot, by ids.
            let pairs = |lists: &[&Vec<(u64, u64)>]| -> (Vec<u64>, Vec<u64>) {
                lists.iter().flat_map(|l| l.iter().copied()).unzip()
            };
            let (ri, rj, oi, oj) = match &ev {
                Some(e) => {
                    let (ri, rj) = pairs(&[&e.ruptured_lost, &e.ruptured_weakened]);
                    let (oi, oj) = pairs(&[&e.reorganised_from_weak, &e.reorganised_new]);
                    (ri, rj, oi, oj)
                }
                None => Default::default(),
            };
            results.write_columns(
                &format!("{group}/network"),
                &[
                    Column::U64("degree_histogram", &hist),
                    Column::U64("ruptured_i", &ri),
                    Column::U64("ruptured_j", &rj),
                    Column::U64("reorganised_i", &oi),
                    Column::U64("reorganised_j", &oj),
                ],
            )?;
            threshold = Some(m.chains.strong_threshold);
        }
        if self.paraview {
            let threshold = threshold.unwrap_or_else(|| strong_threshold(&contacts, &self.options));
            self.write_particles(
                results.dir(),
                &name,
                time,
                sys,
                &contacts,
                threshold,
                &fragments,
            )?;
        }
        if self.network {
            self.state.previous = Some(contacts);
        }
        self.state.count += 1;
        Ok(Some(name))
    }

    /// ParaView files of `sys` alone (no snapshot in `results.h5`, no network row):
    /// a kind's final state, or a frame per check.
    pub fn paraview_frame(
        &mut self,
        out: &Path,
        step: u64,
        time: f64,
        sys: &DemSystem,
    ) -> Result<(), RunError> {
        if !self.paraview {
            return Ok(());
        }
        let contacts = contacts_of(sys);
        let threshold = strong_threshold(&contacts, &self.options);
        let fragments = Fragments::of(&sys.particles, &sys.bonds);
        self.write_particles(
            out,
            &snapshot_name(step),
            time,
            sys,
            &contacts,
            threshold,
            &fragments,
        )
    }

    /// Adds frame `file` at `time` to the collection `collection` and rewrites its
    /// `.pvd`.
    fn frame(
        &mut self,
        dir: &Path,
        collection: &str,
        time: f64,
        file: String,
    ) -> Result<(), RunError> {
        let frames = self.state.frames.entry(collection.to_string()).or_default();
        frames.retain(|(_, f)| *f != file);
        frames.push((time, file));
        vtk::write_collection(&dir.join(format!("{collection}.pvd")), frames)
    }

    #[allow(clippy::too_many_arguments)]
    fn write_particles(
        &mut self,
        out: &Path,
        name: &str,
        time: f64,
        sys: &DemSystem,
        contacts: &[Contact],
        strong_threshold: f64,
        fragments: &Fragments,
    ) -> Result<(), RunError> {
        let dir = out.join(PARAVIEW_DIR);
        vtk::ensure_dir(&dir)?;
        let p = &sys.particles;
        let n = p.len();
        let flat = |v: &[dem::math::Vec3]| -> Vec<f64> {
            v.iter().flat_map(|x| [x.x, x.y, x.z]).collect()
        };
        let points = flat(&p.position);
        let mut bond_count = vec![0i32; n];
        let mut bond_lines = Vec::new();
        let (mut b_fn, mut b_fs, mut b_load) = (Vec::new(), Vec::new(), Vec::new());
        for b in sys.bonds.iter().filter(|b| b.intact) {
            if let (Some(i), Some(j)) = (p.index_of(b.i), p.index_of(b.j)) {
                bond_count[i] += 1;
                bond_count[j] += 1;
                bond_lines.push([i as u32, j as u32]);
                b_fn.push(b.normal_force);
                b_fs.push(b.shear_force);
                b_load.push(
                    (b.normal_force.max(0.0) / b.max_tension).max(b.shear_force / b.max_shear),
                );
            }
        }
        let ids: Vec<i64> = p.id.iter().map(|&i| i as i64).collect();
        let labels: Vec<i32> = fragments.label.iter().map(|&l| l as i32).collect();
        let (vel, force, ang) = (flat(&p.velocity), flat(&p.force), flat(&p.angular_velocity));
        let file = format!("particles_{name}.vtp");
        vtk::write_poly_data(
            &dir.join(&file),
            &points,
            None,
            &[
                Array::scalar("radius", Values::F64(&p.radius)),
                Array::scalar("id", Values::I64(&ids)),
                Array::vector("velocity", &vel),
                Array::vector("angular_velocity", &ang),
                Array::vector("force", &force),
                Array::scalar("bonds", Values::I32(&bond_count)),
                Array::scalar("fragment", Values::I32(&labels)),
            ],
            &[],
        )?;
        self.frame(&dir, "particles", time, file)?;
        // Contacts between particles present, as lines between their centres.
        let mut lines = Vec::with_capacity(contacts.len());
        let (mut cn, mut ct, mut strong, mut bonded) =
            (Vec::new(), Vec::new(), Vec::new(), Vec::new());
        for c in contacts {
            if let (Some(i), Some(j)) = (p.index_of(c.i), p.index_of(c.j)) {
                lines.push([i as u32, j as u32]);
                cn.push(c.normal_force);
                ct.push(c.tangential_force);
                strong.push(u8::from(c.normal_force > strong_threshold));
                bonded.push(u8::from(c.bonded));
            }
        }
        let file = format!("contacts_{name}.vtp");
        vtk::write_poly_data(
            &dir.join(&file),
            &points,
            Some(&lines),
            &[],
            &[
                Array::scalar("normal_force", Values::F64(&cn)),
                Array::scalar("tangential_force", Values::F64(&ct)),
                Array::scalar("strong", Values::U8(&strong)),
                Array::scalar("bonded", Values::U8(&bonded)),
            ],
        )?;
        self.frame(&dir, "contacts", time, file)?;
        let file = format!("bonds_{name}.vtp");
        vtk::write_poly_data(
            &dir.join(&file),
            &points,
            Some(&bond_lines),
            &[],
            &[
                Array::scalar("normal_force", Values::F64(&b_fn)),
                Array::scalar("shear_force", Values::F64(&b_fs)),
                Array::scalar("load", Values::F64(&b_load)),
            ],
        )?;
        self.frame(&dir, "bonds", time, file)
    }

    /// The fluid of snapshot `name` as image data (`fluid_<name>.vti`, single
    /// precision): velocity (m/s), density (kg/m³), the wall flags and the particles'
    /// solid fraction; node (0, 0, 0) at `origin` (m), `dx` apart, x fastest.
    #[allow(clippy::too_many_arguments)]
    pub fn write_fluid(
        &mut self,
        out: &Path,
        name: &str,
        time: f64,
        dims: [usize; 3],
        origin: [f64; 3],
        dx: f64,
        fields: &FluidFields,
    ) -> Result<(), RunError> {
        if !self.paraview {
            return Ok(());
        }
        let dir = out.join(PARAVIEW_DIR);
        vtk::ensure_dir(&dir)?;
        let file = format!("fluid_{name}.vti");
        let mut arrays = vec![
            Array {
                name: "velocity",
                components: 3,
                values: Values::F32(&fields.velocity),
            },
            Array::scalar("density", Values::F32(&fields.density)),
            Array::scalar("wall", Values::U8(&fields.wall)),
        ];
        if let Some(g) = &fields.solid_fraction {
            arrays.push(Array::scalar("solid_fraction", Values::F32(g)));
        }
        vtk::write_image_data(&dir.join(&file), dims, origin, dx, &arrays)?;
        self.frame(&dir, "fluid", time, file)
    }
}

/// A fluid field for ParaView, x fastest, single precision.
pub struct FluidFields {
    /// Velocity (m/s), 3 per node.
    pub velocity: Vec<f32>,
    /// Density (kg/m³).
    pub density: Vec<f32>,
    /// 1 on wall nodes.
    pub wall: Vec<u8>,
    /// The particles' solid fraction γ.
    pub solid_fraction: Option<Vec<f32>>,
}

impl FluidFields {
    /// The fields of `solver` in SI.
    pub fn of(solver: &lbm::Solver, units: &crate::units::Units, gamma: Option<&[f64]>) -> Self {
        let (rho, u) = solver.macroscopic();
        let g = solver.geometry();
        Self {
            velocity: u
                .iter()
                .flat_map(|v| v.map(|c| units.velocity_to_si(c) as f32))
                .collect(),
            density: rho.iter().map(|&r| units.density_to_si(r) as f32).collect(),
            wall: (0..g.len()).map(|i| u8::from(!g.is_fluid(i))).collect(),
            solid_fraction: gamma.map(|g| g.iter().map(|&x| x as f32).collect()),
        }
    }
}

/// The strong-contact threshold of the network crate (`strong_factor` × the mean normal
/// force of the graph's edges), when the metrics are not computed.
fn strong_threshold(contacts: &[Contact], options: &NetworkOptions) -> f64 {
    let graph = network::ContactGraph::new(None, contacts, options);
    network::force_chains(&graph, options).strong_threshold
}
