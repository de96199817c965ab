//! `kind = "permeability"`: single-phase flow through a periodic structure of spheres,
//! driven by a body force; Darcy's law `k = ν ⟨ρ u_x⟩ / F` with the superficial
//! (all-node) mean, iterated to a steady `k`.

use lbm::{Geometry, Solver};
use serde::Deserialize;
use serde_json::{Map, Value, json};

use super::{Build, Guards, Kind, Model, Observation, Schedule, StepLimit};
use crate::case::{Context, Derived, FluidSection, LatticeSection, RunSection, cells, positive};
use crate::driver::{RunStats, lattice_solver, write_fluid};
use crate::engine::Engine;
use crate::error::{CaseError, RunError};
use crate::output::{OutputDir, ResultsFile};
use crate::reference;
use crate::structure::{self, Sphere};
use crate::units::{MILLIDARCY_M2, Units};

/// What the structure is.
#[derive(Clone, Copy, Debug, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum StructureType {
    /// One sphere in a periodic cubic unit cell: a simple-cubic array.
    ScArray,
    /// A list of spheres from a file, in a periodic box.
    Spheres,
}

/// `[structure]`.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StructureSection {
    /// `"sc_array"` or `"spheres"`.
    #[serde(rename = "type")]
    pub kind: StructureType,
    /// `sc_array`: edge of the cubic unit cell (m).
    pub cell_size: Option<f64>,
    /// `sc_array`: sphere radius (m); or give `solid_fraction`.
    pub radius: Option<f64>,
    /// `sc_array`: sphere radius in lattice units (Δx); or `radius` or `solid_fraction`.
    pub radius_cells: Option<f64>,
    /// `sc_array`: solid volume fraction of the array, `4πr³/(3L³)`.
    pub solid_fraction: Option<f64>,
    /// `spheres`: a CSV file with columns `x, y, z, r` (m), or an lbdem `results.h5`
    /// with `/particles/position` and `/particles/radius`; relative to the case file.
    pub file: Option<String>,
    /// `spheres`: lower corner of the periodic box (m); `[0, 0, 0]` by default.
    pub box_min: Option<[f64; 3]>,
    /// `spheres`: upper corner of the periodic box (m).
    pub box_max: Option<[f64; 3]>,
}

/// A structure on the lattice.
#[derive(Clone, Debug)]
pub struct Voxels {
    /// Lattice size.
    pub dims: [usize; 3],
    /// Solid mask, x fastest.
    pub solid: Vec<bool>,
    /// Fluid fraction.
    pub porosity: f64,
    /// Number of spheres.
    pub sphere_count: usize,
    /// Mean sphere diameter (lattice units).
    pub mean_diameter: f64,
    /// `sc_array`: the nominal solid fraction.
    pub nominal_solid_fraction: Option<f64>,
    /// `sc_array`: sphere radius in lattice units.
    pub radius_cells: Option<f64>,
    /// `sc_array`: Zick & Homsy (1982) permeability (lattice units).
    pub reference_permeability: Option<f64>,
}

impl StructureSection {
    /// The key an error about the structure as a whole names.
    pub fn key(&self) -> &'static str {
        match self.kind {
            StructureType::ScArray => "structure.radius",
            StructureType::Spheres => "structure.file",
        }
    }

    /// Reads and voxelises the structure at spacing `dx` (checking that a lattice
    /// of `extra_bytes` per cell beyond the single-phase solver's, with a state of
    /// `state_bytes` per cell, fits in memory, and that the structure leaves fluid).
    pub fn voxels(
        &self,
        ctx: &Context,
        dx: f64,
        extra_bytes: usize,
        state_bytes: usize,
    ) -> Result<Voxels, CaseError> {
        let s = self;
        let (dims, spheres, box_min, nominal, radius_cells, reference_k) = match s.kind {
            StructureType::ScArray => {
                for key in ["file", "box_min", "box_max"] {
                    let given = match key {
                        "file" => s.file.is_some(),
                        "box_min" => s.box_min.is_some(),
                        _ => s.box_max.is_some(),
                    };
                    if given {
                        return Err(ctx.invalid(
                            &format!("structure.{key}"),
                            "(given)".into(),
                            "only applies to structure.type = \"spheres\"".into(),
                        ));
                    }
                }
                let size = s.cell_size.ok_or_else(|| {
                    ctx.invalid(
                        "structure.cell_size",
                        "(missing)".into(),
                        "an sc_array needs the edge of its cubic unit cell in m".into(),
                    )
                })?;
                let l = cells(ctx, "structure.cell_size", size, dx, 4)?;
                let r = match (s.radius, s.solid_fraction, s.radius_cells) {
                    (Some(r), None, None) => {
                        positive(ctx, "structure.radius", r, "m")?;
                        r
                    }
                    (None, None, Some(rc)) => {
                        positive(ctx, "structure.radius_cells", rc, "lattice units")?;
                        rc * dx
                    }
                    (None, Some(c), None) => {
                        if !(c > 0.0 && c < 0.7) {
                            return Err(ctx.invalid(
                                "structure.solid_fraction",
                                c.to_string(),
                                "must be in (0, 0.7): beyond ~0.72 the spheres' overlap closes the pores".into(),
                            ));
                        }
                        size * (3.0 * c / (4.0 * std::f64::consts::PI)).cbrt()
                    }
                    _ => {
                        return Err(ctx.invalid(
                            "structure.radius",
                            "(missing or doubled)".into(),
                            "give exactly one of structure.radius (m), structure.radius_cells (Δx) or structure.solid_fraction".into(),
                        ));
                    }
                };
                let l_m = l as f64 * dx;
                let c = 4.0 * std::f64::consts::PI * r.powi(3) / (3.0 * l_m.powi(3));
                let reference = reference::zick_homsy_sc(c)
                    .map(|kd| reference::sphere_array_permeability(r / dx, c, kd));
                let centre = 0.5 * l_m;
                (
                    [l, l, l],
                    vec![Sphere {
                        centre: [centre; 3],
                        radius: r,
                    }],
                    [0.0; 3],
                    Some(c),
                    Some(r / dx),
                    reference,
                )
            }
            StructureType::Spheres => {
                for (key, given) in [
                    ("cell_size", s.cell_size.is_some()),
                    ("radius", s.radius.is_some()),
                    ("radius_cells", s.radius_cells.is_some()),
                    ("solid_fraction", s.solid_fraction.is_some()),
                ] {
                    if given {
                        return Err(ctx.invalid(
                            &format!("structure.{key}"),
                            "(given)".into(),
                            "only applies to structure.type = \"sc_array\"".into(),
                        ));
                    }
                }
                let file = s.file.as_ref().ok_or_else(|| {
                    ctx.invalid(
                        "structure.file",
                        "(missing)".into(),
                        "a spheres structure needs a CSV (x, y, z, r in m) or results.h5 file"
                            .into(),
                    )
                })?;
                let path = ctx.resolve(file);
                let spheres = structure::read_spheres(&path)
                    .map_err(|e| ctx.invalid("structure.file", format!("\"{file}\""), e))?;
                let lo = s.box_min.unwrap_or([0.0; 3]);
                let hi = s.box_max.ok_or_else(|| {
                    ctx.invalid(
                        "structure.box_max",
                        "(missing)".into(),
                        "the periodic box's upper corner [x, y, z] in m is needed".into(),
                    )
                })?;
                let mut dims = [0; 3];
                for d in 0..3 {
                    dims[d] = cells(ctx, "structure.box_max", hi[d] - lo[d], dx, 4)?;
                }
                (dims, spheres, lo, None, None, None)
            }
        };
        crate::case::lattice_fits_with(ctx, "lattice.dx", dx, dims, extra_bytes, state_bytes)?;
        let solid = structure::voxelize(&spheres, box_min, dx, dims);
        let n = solid.len();
        let solid_count = solid.iter().filter(|&&b| b).count();
        let key = self.key();
        if solid_count == n {
            return Err(ctx.invalid(
                key,
                "(structure)".into(),
                "the geometry leaves no fluid node: use smaller spheres or a finer lattice.dx"
                    .into(),
            ));
        }
        let mean_diameter =
            2.0 * spheres.iter().map(|s| s.radius).sum::<f64>() / spheres.len() as f64 / dx;
        Ok(Voxels {
            dims,
            porosity: 1.0 - solid_count as f64 / n as f64,
            solid,
            sphere_count: spheres.len(),
            mean_diameter,
            nominal_solid_fraction: nominal,
            radius_cells,
            reference_permeability: reference_k,
        })
    }
}

/// A permeability case file.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PermeabilityCase {
    /// `"permeability"`.
    pub kind: String,
    /// The fluid (only sets Δt and the SI velocities; k does not depend on it).
    #[serde(default)]
    pub fluid: FluidSection,
    /// Resolution and collision model.
    pub lattice: LatticeSection,
    /// The porous structure.
    pub structure: StructureSection,
    /// Run control; `run.force_lattice` defaults to 1e-5.
    #[serde(default)]
    pub run: RunSection,
    /// When the run saves its state (`[checkpoint]`, read by [`crate::Case`]).
    #[serde(default)]
    pub checkpoint: crate::case::CheckpointSection,
}

/// Everything a permeability run needs, derived from the case.
#[derive(Clone, Debug)]
pub struct PermeabilitySetup {
    /// Lattice size.
    pub dims: [usize; 3],
    /// Solid mask, x fastest.
    pub solid: Vec<bool>,
    /// Unit conversion.
    pub units: Units,
    /// Body force density along x (lattice units).
    pub force: f64,
    /// Lattice viscosity.
    pub nu: f64,
    /// Fluid fraction of the voxelised structure.
    pub porosity: f64,
    /// Number of spheres.
    pub sphere_count: usize,
    /// Mean sphere diameter (lattice units).
    pub mean_diameter: f64,
    /// `sc_array`: the nominal solid fraction `4πr³/(3L³)`.
    pub nominal_solid_fraction: Option<f64>,
    /// `sc_array`: sphere radius in lattice units.
    pub radius_cells: Option<f64>,
    /// `sc_array`: Zick & Homsy (1982) permeability at the nominal solid fraction
    /// (lattice units), log-interpolated between the table's entries.
    pub reference_permeability: Option<f64>,
    /// Kozeny–Carman estimate of the peak velocity (lattice units), for the Mach check.
    pub estimated_peak_velocity: f64,
}

impl PermeabilityCase {
    /// Lattice force density along x: `run.force_lattice`, 1e-5 by default.
    pub fn force(&self) -> f64 {
        self.run.force_lattice.unwrap_or(1e-5)
    }

    fn setup_checked(&self, ctx: &Context) -> Result<PermeabilitySetup, CaseError> {
        self.fluid.validate(ctx)?;
        self.lattice.validate(ctx)?;
        self.run.validate(ctx)?;
        let dx = self.lattice.dx;
        let v = self
            .structure
            .voxels(ctx, dx, 0, crate::case::STATE_BYTES_PER_CELL)?;
        if v.solid.iter().all(|&b| !b) {
            return Err(ctx.invalid(
                self.structure.key(),
                "(structure)".into(),
                "no lattice node is inside a sphere: a body-force-driven periodic flow without solid has no steady state; refine lattice.dx".into(),
            ));
        }
        let Voxels {
            dims,
            solid,
            porosity,
            sphere_count,
            mean_diameter,
            nominal_solid_fraction: nominal,
            radius_cells,
            reference_permeability: reference_k,
            ..
        } = v;
        let units =
            Units::from_viscosity(dx, self.lattice.tau, self.fluid.nu(), self.fluid.density);
        let force = self.force();
        let nu = self.lattice.nu_lattice();
        // Kozeny–Carman: k = φ³ d² / (180 (1 − φ)²); peak ≈ 3 × interstitial mean.
        let phi = porosity;
        let k_kc = phi.powi(3) * mean_diameter.powi(2) / (180.0 * (1.0 - phi).powi(2));
        let peak = 3.0 * k_kc * force / nu / phi;
        let mach = peak * 3f64.sqrt();
        if mach > self.lattice.max_mach {
            return Err(ctx.invalid(
                "run.force_lattice",
                force.to_string(),
                format!(
                    "the estimated peak velocity (Kozeny–Carman) is Mach {mach:.3} > lattice.max_mach = {}; use run.force_lattice ≤ {:.2e}",
                    self.lattice.max_mach,
                    force * self.lattice.max_mach / mach
                ),
            ));
        }
        Ok(PermeabilitySetup {
            dims,
            solid,
            units,
            force,
            nu,
            porosity,
            sphere_count,
            mean_diameter,
            nominal_solid_fraction: nominal,
            radius_cells,
            reference_permeability: reference_k,
            estimated_peak_velocity: peak,
        })
    }

    /// The table of `lbdem check`.
    fn derived_table(&self, s: &PermeabilitySetup) -> Derived {
        let mut d = Derived::default();
        d.lattice_rows(&s.units, &self.lattice, self.fluid.nu(), s.dims);
        d.push("spheres", None, Some(s.sphere_count as f64));
        d.push(
            "mean sphere diameter",
            Some((s.mean_diameter * s.units.dx, "m")),
            Some(s.mean_diameter),
        );
        d.push("porosity (voxelised)", None, Some(s.porosity));
        if let Some(c) = s.nominal_solid_fraction {
            d.push("nominal solid fraction 4πr³/3L³", None, Some(c));
        }
        if let Some(k) = s.reference_permeability {
            d.push(
                "Zick & Homsy (1982) permeability",
                Some((s.units.area_to_si(k), "m²")),
                Some(k),
            );
        }
        d.push(
            "body force density along x",
            Some((s.units.force_density_to_si(s.force), "N/m³")),
            Some(s.force),
        );
        let u = s.estimated_peak_velocity;
        d.push(
            "estimated peak velocity (Kozeny–Carman)",
            Some((s.units.velocity_to_si(u), "m/s")),
            Some(u),
        );
        d.push(
            "lattice Mach number (estimate)",
            None,
            Some(u * 3f64.sqrt()),
        );
        d.push(
            "Reynolds number u_peak d / ν (estimate)",
            None,
            Some(u * s.mean_diameter / s.nu),
        );
        d
    }
}

impl Kind for PermeabilityCase {
    const NAME: &'static str = "permeability";
    type Setup = PermeabilitySetup;

    fn setup(&self, ctx: &Context) -> Result<PermeabilitySetup, CaseError> {
        self.setup_checked(ctx)
    }

    fn derived(&self, setup: &PermeabilitySetup) -> Derived {
        self.derived_table(setup)
    }

    fn step_limit(&self, _: &PermeabilitySetup, steps: u64) -> Vec<StepLimit> {
        self.run.step_limit(steps)
    }

    fn build(&self, s: &PermeabilitySetup, env: &Build) -> Result<Box<dyn Model>, RunError> {
        let [nx, ny, nz] = s.dims;
        let geometry = Geometry::from_solid_mask(nx, ny, nz, &s.solid);
        let solver = lattice_solver(geometry, &self.lattice, s.force, env.pool)?;
        Ok(Box::new(PermeabilityModel {
            case: self.clone(),
            setup: s.clone(),
            solver,
            last: (0.0, 0.0),
        }))
    }
}

/// A permeability case being run.
struct PermeabilityModel {
    case: PermeabilityCase,
    setup: PermeabilitySetup,
    solver: Solver,
    /// `k` and the superficial velocity (lattice) at the last check.
    last: (f64, f64),
}

impl Model for PermeabilityModel {
    fn engine(&self) -> &dyn Engine {
        &self.solver
    }
    fn engine_mut(&mut self) -> &mut dyn Engine {
        &mut self.solver
    }
    fn units(&self) -> Option<&Units> {
        Some(&self.setup.units)
    }
    fn guards(&self) -> Guards {
        Guards::lattice(self.case.lattice.max_mach, "run.force_lattice")
    }
    fn schedule(&self) -> Schedule {
        Schedule::steady(&self.case.run)
    }
    fn extra_state(&self) -> Vec<u8> {
        crate::checkpoint::encode(&self.last)
    }
    fn restore_extra(&mut self, bytes: &[u8]) -> Result<(), RunError> {
        self.last = crate::checkpoint::decode(bytes)?;
        Ok(())
    }
    fn observe(&mut self, sums: Option<&lbm::FluidSums>, _: u64) -> Result<Observation, RunError> {
        let sums = sums.expect("a fluid");
        let s = &self.setup;
        let n = s.solid.len() as f64;
        let k = s.nu * sums.momentum[0] / n / s.force;
        self.last = (k, sums.velocity[0] / n);
        let u = &s.units;
        Ok(Observation {
            row: vec![
                ("permeability_m2", u.area_to_si(k)),
                ("superficial_velocity_m_s", u.velocity_to_si(self.last.1)),
                ("max_velocity_m_s", u.velocity_to_si(sums.max_speed)),
            ],
            monitor: Some(k),
            ..Observation::default()
        })
    }
    fn finish(
        &mut self,
        results: &ResultsFile,
        _: &OutputDir,
        stats: &RunStats,
    ) -> Result<Map<String, Value>, RunError> {
        let s = &self.setup;
        let units = s.units;
        write_fluid(results, &self.solver, &units)?;
        let (k, u_sup) = self.last;
        let k_m2 = units.area_to_si(k);
        let mut m = Map::new();
        m.insert("permeability_lattice".into(), json!(k));
        m.insert("permeability_m2".into(), json!(k_m2));
        m.insert("permeability_um2".into(), json!(k_m2 * 1e12));
        m.insert("permeability_mD".into(), json!(k_m2 / MILLIDARCY_M2));
        m.insert("porosity".into(), json!(s.porosity));
        m.insert("iterations".into(), json!(stats.steps));
        m.insert(
            "superficial_velocity_m_s".into(),
            json!(units.velocity_to_si(u_sup)),
        );
        m.insert("mach_max".into(), json!(stats.mach));
        m.insert(
            "reynolds_number".into(),
            json!(u_sup * s.mean_diameter / s.nu),
        );
        m.insert("sphere_count".into(), json!(s.sphere_count));
        m.insert("mean_diameter_m".into(), json!(s.mean_diameter * units.dx));
        if let Some(c) = s.nominal_solid_fraction {
            m.insert("nominal_solid_fraction".into(), json!(c));
        }
        if let Some(r) = s.radius_cells {
            m.insert("radius_cells".into(), json!(r));
        }
        if let Some(kr) = s.reference_permeability {
            m.insert(
                "reference_permeability_m2".into(),
                json!(units.area_to_si(kr)),
            );
            m.insert("reference_error_rel".into(), json!(k / kr - 1.0));
        }
        results.set_attr("permeability_m2", k_m2)?;
        Ok(m)
    }
}
