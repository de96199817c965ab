//! `kind = "fixed_sphere_drag"`: a sphere held (optionally spinning) in a periodic box
//! of fluid driven by a body force, through the PSM coupling
//! ([`coupling::HeldSystem`]): its drag against Zick & Homsy's simple-cubic array,
//! its torque against Stokes with the periodic images (docs/validation.md).

use std::f64::consts::PI;

use coupling::{Coupler, CouplerParams, HeldSystem};
use dem::Particles;
use dem::math::Vec3;
use lbm::Geometry;
use serde::Deserialize;
use serde_json::{Map, Value, json};

use super::{Build, Guards, Kind, Model, Observation, Schedule, StepLimit};
use crate::case::{
    Context, CouplingSection, Derived, FluidSection, LatticeSection, RunSection, cells, positive,
};
use crate::driver::{RunStats, lattice_solver, write_fluid};
use crate::engine::Engine;
use crate::error::{CaseError, RunError};
use crate::output::{OutputDir, ResultsFile};
use crate::reference;
use crate::units::Units;

/// `[domain]` of a fixed-sphere case: a periodic cube.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DragDomain {
    /// Side of the periodic cube (m), whole cells.
    pub size: f64,
}

/// `[flow]` of a fixed-sphere case.
#[derive(Clone, Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DragFlow {
    /// Body acceleration of the fluid along x (m/s²); 0 with a spinning sphere.
    #[serde(default)]
    pub acceleration: f64,
    /// The sphere's angular velocity (rad/s); `[0, 0, 0]`.
    #[serde(default)]
    pub angular_velocity: [f64; 3],
}

/// `[sphere]` of a fixed-sphere case (at the centre of the cube).
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FixedSphere {
    /// Diameter (m).
    pub diameter: f64,
    /// Offset of the centre from the cube's centre (m); `[0, 0, 0]`.
    #[serde(default)]
    pub offset: [f64; 3],
}

/// A fixed-sphere drag case file.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FixedSphereDragCase {
    /// `"fixed_sphere_drag"`.
    pub kind: String,
    /// The fluid.
    #[serde(default)]
    pub fluid: FluidSection,
    /// Resolution and collision.
    pub lattice: LatticeSection,
    /// The periodic cube.
    pub domain: DragDomain,
    /// The sphere.
    pub sphere: FixedSphere,
    /// Driving.
    #[serde(default)]
    pub flow: DragFlow,
    /// Coupling settings.
    #[serde(default)]
    pub coupling: CouplingSection,
    /// Run control (steady state of the drag).
    #[serde(default)]
    pub run: RunSection,
    /// When the run saves its state (`[checkpoint]`, read by [`crate::Case`]).
    #[serde(default)]
    pub checkpoint: crate::case::CheckpointSection,
}

/// Derived parameters of a fixed-sphere case.
#[derive(Clone, Debug)]
pub struct DragSetup {
    /// Cells per side.
    pub n: usize,
    /// Units.
    pub units: Units,
    /// Body force density (lattice).
    pub force: f64,
    /// Nominal solid fraction `(4π/3) a³ / L³`.
    pub solid_fraction: f64,
    /// Cells per diameter.
    pub cells_per_diameter: f64,
}

impl FixedSphereDragCase {
    fn validate(&self, ctx: &Context) -> Result<DragSetup, CaseError> {
        self.fluid.validate(ctx)?;
        self.lattice.validate(ctx)?;
        self.coupling.validate(ctx)?;
        self.run.validate(ctx)?;
        self.setup_checked(ctx)
    }

    fn setup_checked(&self, ctx: &Context) -> Result<DragSetup, CaseError> {
        let dx = self.lattice.dx;
        let n = cells(ctx, "domain.size", self.domain.size, dx, 4)?;
        crate::case::lattice_fits(ctx, "lattice.dx", dx, [n; 3])?;
        let d = self.sphere.diameter;
        positive(ctx, "sphere.diameter", d, "m")?;
        if d >= self.domain.size {
            return Err(ctx.invalid(
                "sphere.diameter",
                d.to_string(),
                format!(
                    "must be smaller than the cube (domain.size = {})",
                    self.domain.size
                ),
            ));
        }
        let cpd = d / dx;
        if cpd < 3.0 {
            return Err(ctx.invalid(
                "sphere.diameter",
                d.to_string(),
                format!("spans {cpd:.2} lattice spacings; at least 3 are needed"),
            ));
        }
        let nu = self.fluid.nu();
        let units = Units::from_viscosity(dx, self.lattice.tau, nu, self.fluid.density);
        let a = &self.flow;
        if !a.acceleration.is_finite() || a.angular_velocity.iter().any(|w| !w.is_finite()) {
            return Err(ctx.invalid(
                "flow.acceleration",
                a.acceleration.to_string(),
                "must be finite".into(),
            ));
        }
        if a.acceleration == 0.0 && a.angular_velocity == [0.0; 3] {
            return Err(ctx.invalid(
                "flow.acceleration",
                "0".into(),
                "nothing drives the flow: give flow.acceleration (m/s²) or flow.angular_velocity (rad/s)".into(),
            ));
        }
        let force = units.acceleration_to_lattice(a.acceleration);
        // Peak speeds: the spinning surface, and twice the mean Stokes flow past the
        // array with its drag factor K ≥ 1 left out, U ≤ g L³ / (6π ν a).
        let w = a.angular_velocity.iter().map(|v| v * v).sum::<f64>().sqrt();
        let surface = units.velocity_to_lattice(w * 0.5 * d);
        let nl = self.lattice.nu_lattice();
        let flow =
            2.0 * force.abs() * (n as f64).powi(3) / (6.0 * std::f64::consts::PI * nl * 0.5 * cpd);
        let mach = surface.max(flow) * 3f64.sqrt();
        if mach > self.lattice.max_mach {
            return Err(ctx.invalid(
                if surface > flow {
                    "flow.angular_velocity"
                } else {
                    "flow.acceleration"
                },
                format!("{}", if surface > flow { w } else { a.acceleration }),
                format!(
                    "gives an estimated lattice Mach number {mach:.3} > lattice.max_mach = {}; reduce it",
                    self.lattice.max_mach
                ),
            ));
        }
        let solid_fraction = std::f64::consts::PI / 6.0 * cpd.powi(3) / (n as f64).powi(3);
        Ok(DragSetup {
            n,
            units,
            force,
            solid_fraction,
            cells_per_diameter: cpd,
        })
    }

    /// The table `lbdem check` prints.
    fn derived_table(&self, s: &DragSetup) -> Derived {
        let mut d = Derived::default();
        d.lattice_rows(&s.units, &self.lattice, self.fluid.nu(), [s.n; 3]);
        d.push("cells per diameter", None, Some(s.cells_per_diameter));
        d.push("solid fraction c", None, Some(s.solid_fraction));
        d.push(
            "body force density",
            Some((self.flow.acceleration * self.fluid.density, "N/m³")),
            Some(s.force),
        );
        d
    }
}

impl Kind for FixedSphereDragCase {
    const NAME: &'static str = "fixed_sphere_drag";
    type Setup = DragSetup;

    fn setup(&self, ctx: &Context) -> Result<DragSetup, CaseError> {
        self.validate(ctx)
    }

    fn derived(&self, setup: &DragSetup) -> Derived {
        self.derived_table(setup)
    }

    fn step_limit(&self, _: &DragSetup, steps: u64) -> Vec<StepLimit> {
        self.run.step_limit(steps)
    }

    fn build(&self, s: &DragSetup, env: &Build) -> Result<Box<dyn Model>, RunError> {
        let (units, n) = (s.units, s.n);
        let solver = lattice_solver(Geometry::new(n, n, n), &self.lattice, s.force, env.pool)?;
        let side = self.domain.size;
        let o = self.sphere.offset;
        let mut particles = Particles::new();
        particles.add(
            Vec3::new(0.5 * side + o[0], 0.5 * side + o[1], 0.5 * side + o[2]),
            0.5 * self.sphere.diameter,
            1.0,
            0,
        );
        particles.angular_velocity[0] = Vec3::from(self.flow.angular_velocity);
        let coupler = Coupler::new(
            [n; 3],
            units,
            self.lattice.tau,
            CouplerParams {
                weighting: self.coupling.weighting(),
                surface_point: self.coupling.surface_point(),
                depth: self.coupling.depth,
                map_grid: self.coupling.map_grid(0.0),
                periodic: [true; 3],
                origin: [0.5 * units.dx; 3],
            },
        );
        Ok(Box::new(FixedModel {
            case: self.clone(),
            setup: s.clone(),
            sys: HeldSystem::new(solver, coupler, particles, env.pool.cloned()),
        }))
    }
}

/// A held sphere being run.
struct FixedModel {
    case: FixedSphereDragCase,
    setup: DragSetup,
    sys: HeldSystem,
}

impl Model for FixedModel {
    fn engine(&self) -> &dyn Engine {
        &self.sys
    }
    fn engine_mut(&mut self) -> &mut dyn Engine {
        &mut self.sys
    }
    fn units(&self) -> Option<&Units> {
        Some(&self.setup.units)
    }
    fn guards(&self) -> Guards {
        Guards::lattice(self.case.lattice.max_mach, "flow.acceleration")
    }
    fn schedule(&self) -> Schedule {
        Schedule::steady(&self.case.run)
    }
    /// The drag (or, on a spinning sphere, the torque about its axis) is watched.
    fn observe(&mut self, sums: Option<&lbm::FluidSums>, _: u64) -> Result<Observation, RunError> {
        let sums = sums.expect("a fluid");
        let n = self.setup.n;
        let u = self
            .setup
            .units
            .velocity_to_si(sums.velocity[0] / (n * n * n) as f64);
        let (f, t) = (self.sys.force[0], self.sys.torque[0]);
        let omega = Vec3::from(self.case.flow.angular_velocity);
        let watched = if omega.norm() > 0.0 {
            t.dot(&omega.normalize())
        } else {
            f.x
        };
        Ok(Observation {
            row: vec![
                ("drag_x_n", f.x),
                ("drag_y_n", f.y),
                ("drag_z_n", f.z),
                ("torque_x_n_m", t.x),
                ("torque_y_n_m", t.y),
                ("torque_z_n_m", t.z),
                ("superficial_velocity_m_s", u),
            ],
            monitor: Some(watched),
            ..Observation::default()
        })
    }
    fn finish(
        &mut self,
        results: &ResultsFile,
        _: &OutputDir,
        _: &RunStats,
    ) -> Result<Map<String, Value>, RunError> {
        let (case, s) = (&self.case, &self.setup);
        let (units, n) = (s.units, s.n);
        let (solver, coupler) = (&self.sys.lbm, &self.sys.coupler);
        write_fluid(results, solver, &units)?;
        results.write_field(
            "fluid",
            "solid_fraction",
            [n; 3],
            &coupler.solid_fraction_field(),
        )?;
        let r = 0.5 * case.sphere.diameter;
        let nu = case.fluid.nu();
        let mu = nu * case.fluid.density;
        let omega = Vec3::from(case.flow.angular_velocity);
        let (force, torque) = (self.sys.force[0], self.sys.torque[0]);
        let sums = solver.fluid_sums();
        let u = units.velocity_to_si(sums.velocity[0] / (n * n * n) as f64);
        let mut m = Map::new();
        m.insert("cells_per_diameter".into(), json!(s.cells_per_diameter));
        m.insert("solid_fraction".into(), json!(s.solid_fraction));
        let covered: f64 = coupler.solid_fractions().sum();
        m.insert(
            "covered_volume_rel".into(),
            json!(covered / (4.0 / 3.0 * PI * (r / units.dx).powi(3))),
        );
        m.insert("drag_force_n".into(), json!([force.x, force.y, force.z]));
        m.insert("torque_n_m".into(), json!([torque.x, torque.y, torque.z]));
        m.insert("superficial_velocity_m_s".into(), json!(u));
        if case.flow.acceleration != 0.0 {
            let k = force.x / reference::stokes_drag(mu, r, u);
            m.insert("dimensionless_drag".into(), json!(k));
            let zh = reference::zick_homsy_sc(s.solid_fraction);
            m.insert("zick_homsy_drag".into(), json!(zh));
            m.insert(
                "sangani_acrivos_drag".into(),
                json!(reference::sangani_acrivos_sc(s.solid_fraction)),
            );
            m.insert("drag_error_rel".into(), json!(zh.map(|z| k / z - 1.0)));
            // Steady state: the body force on the fluid, Σ (1 − B) g per cell, is the drag.
            let fluid_cells = (n * n * n) as f64 - coupler.cells().weights().sum::<f64>();
            let body = units.force_to_si(s.force * fluid_cells);
            m.insert(
                "momentum_balance_error_rel".into(),
                json!(force.x / body - 1.0),
            );
        }
        let w = omega.norm();
        if w > 0.0 {
            let t = torque.dot(&omega.normalize());
            let stokes = reference::stokes_torque(mu, r, w);
            m.insert("stokes_torque_n_m".into(), json!(stokes));
            m.insert("torque_ratio".into(), json!(-t / stokes));
            // The periodic images: a periodic flow has zero mean vorticity, so the fluid
            // turns back at −2ωc/(1 − c) and Faxén's torque law adds 1/(1 − c).
            let periodic = 1.0 / (1.0 - s.solid_fraction);
            m.insert("periodic_torque_factor".into(), json!(periodic));
            m.insert(
                "torque_error_rel".into(),
                json!(-t / (stokes * periodic) - 1.0),
            );
        }
        Ok(m)
    }
}
