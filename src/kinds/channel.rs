//! `kind = "channel"`: body-force-driven flow between two plates or in a square duct,
//! run to a steady state and compared with the exact profile (docs/validation.md).

use lbm::{Face, Geometry, Node, Solver};
use serde::Deserialize;
use serde_json::{Map, Value, json};

use super::{Build, Guards, Kind, Model, Observation, Schedule, StepLimit};
use crate::case::{Context, Derived, FluidSection, LatticeSection, RunSection, cells};
use crate::driver::{RunStats, lattice_solver, write_fluid};
use crate::engine::Engine;
use crate::error::{CaseError, RunError};
use crate::output::{OutputDir, ResultsFile};
use crate::reference;
use crate::units::Units;

/// Cross-section of the channel.
#[derive(Clone, Copy, Debug, Default, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "lowercase")]
pub enum ChannelShape {
    /// Two parallel plates normal to z, periodic in x and y.
    #[default]
    Plates,
    /// A square duct with walls normal to y and z, periodic in x.
    Duct,
}

/// `[channel]`.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ChannelSection {
    /// `"plates"` (default) or `"duct"`.
    #[serde(default)]
    pub shape: ChannelShape,
    /// Gap between the plates, or side of the duct (m), a whole number of cells.
    pub width: f64,
    /// Periodic length along the flow, x (m); one cell by default.
    pub length: Option<f64>,
    /// Body acceleration along x (m/s²); or give `run.force_lattice`.
    pub acceleration: Option<f64>,
}

/// A channel case file.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ChannelCase {
    /// `"channel"`.
    pub kind: String,
    /// The fluid.
    #[serde(default)]
    pub fluid: FluidSection,
    /// Resolution and collision model.
    pub lattice: LatticeSection,
    /// Geometry and driving.
    pub channel: ChannelSection,
    /// Run control.
    #[serde(default)]
    pub run: RunSection,
    /// When the run saves its state (`[checkpoint]`, read by [`crate::Case`]).
    #[serde(default)]
    pub checkpoint: crate::case::CheckpointSection,
}

/// Everything a channel run needs, derived from the case.
#[derive(Clone, Debug)]
pub struct ChannelSetup {
    /// Lattice size `[nx, ny, nz]` including the wall layers.
    pub dims: [usize; 3],
    /// Fluid nodes across the channel, `H`.
    pub width_cells: usize,
    /// Unit conversion.
    pub units: Units,
    /// Body force density along x (lattice units).
    pub force: f64,
    /// Lattice viscosity.
    pub nu: f64,
    /// Peak velocity of plane Poiseuille flow `F H² / (8ν)` (lattice), an upper bound
    /// for the duct.
    pub plates_peak_velocity: f64,
}

impl ChannelCase {
    fn setup_checked(&self, ctx: &Context) -> Result<ChannelSetup, CaseError> {
        self.fluid.validate(ctx)?;
        self.lattice.validate(ctx)?;
        self.run.validate(ctx)?;
        let dx = self.lattice.dx;
        let h = cells(ctx, "channel.width", self.channel.width, dx, 2)?;
        let nx = match self.channel.length {
            Some(l) => cells(ctx, "channel.length", l, dx, 1)?,
            None => 1,
        };
        let units =
            Units::from_viscosity(dx, self.lattice.tau, self.fluid.nu(), self.fluid.density);
        let force = match (self.channel.acceleration, self.run.force_lattice) {
            (Some(_), Some(_)) => {
                return Err(ctx.invalid(
                    "run.force_lattice",
                    format!("{}", self.run.force_lattice.unwrap()),
                    "give either channel.acceleration (m/s²) or run.force_lattice, not both".into(),
                ));
            }
            (Some(g), None) => {
                if !(g.is_finite() && g > 0.0) {
                    return Err(ctx.invalid(
                        "channel.acceleration",
                        g.to_string(),
                        "must be a positive acceleration along x in m/s²".into(),
                    ));
                }
                units.acceleration_to_lattice(g)
            }
            (None, Some(f)) => f,
            (None, None) => {
                return Err(ctx.invalid(
                    "channel.acceleration",
                    "(missing)".into(),
                    "the flow needs a driving force: set channel.acceleration (m/s²) or run.force_lattice".into(),
                ));
            }
        };
        let nu = self.lattice.nu_lattice();
        let peak = force * (h * h) as f64 / (8.0 * nu);
        let mach = peak * 3f64.sqrt();
        if mach > self.lattice.max_mach {
            let key = if self.channel.acceleration.is_some() {
                "channel.acceleration"
            } else {
                "run.force_lattice"
            };
            let scale = self.lattice.max_mach / mach;
            return Err(ctx.invalid(
                key,
                format!("{}", self.channel.acceleration.unwrap_or(force)),
                format!(
                    "gives a peak velocity of Mach {mach:.3} > lattice.max_mach = {}; reduce it by at least {:.1}× (or raise lattice.tau / refine lattice.dx)",
                    self.lattice.max_mach,
                    1.0 / scale
                ),
            ));
        }
        let dims = match self.channel.shape {
            ChannelShape::Plates => [nx, 1, h + 2],
            ChannelShape::Duct => [nx, h + 2, h + 2],
        };
        crate::case::lattice_fits(ctx, "lattice.dx", dx, dims)?;
        Ok(ChannelSetup {
            dims,
            width_cells: h,
            units,
            force,
            nu,
            plates_peak_velocity: peak,
        })
    }

    /// The table of `lbdem check`.
    fn derived_table(&self, s: &ChannelSetup) -> Derived {
        let mut d = Derived::default();
        d.lattice_rows(&s.units, &self.lattice, self.fluid.nu(), s.dims);
        d.push(
            "fluid nodes across the channel H",
            Some((self.channel.width, "m")),
            Some(s.width_cells as f64),
        );
        d.push(
            "body force density along x",
            Some((s.units.force_density_to_si(s.force), "N/m³")),
            Some(s.force),
        );
        let u = s.plates_peak_velocity;
        d.push(
            "peak velocity (plates bound)",
            Some((s.units.velocity_to_si(u), "m/s")),
            Some(u),
        );
        d.push("lattice Mach number", None, Some(u * 3f64.sqrt()));
        d.push(
            "Reynolds number u_max H / ν",
            None,
            Some(u * s.width_cells as f64 / s.nu),
        );
        d
    }

    /// The channel's lattice: walls on the z faces (and the y faces for a duct).
    fn geometry(&self, s: &ChannelSetup) -> Geometry {
        let [nx, ny, nz] = s.dims;
        let mut g = Geometry::new(nx, ny, nz);
        g.set_face(Face::ZMin, |_, _| Node::Wall);
        g.set_face(Face::ZMax, |_, _| Node::Wall);
        if self.channel.shape == ChannelShape::Duct {
            g.set_face(Face::YMin, |_, _| Node::Wall);
            g.set_face(Face::YMax, |_, _| Node::Wall);
        }
        g
    }

    /// The key that sets the driving force.
    fn force_key(&self) -> &'static str {
        if self.channel.acceleration.is_some() {
            "channel.acceleration"
        } else {
            "run.force_lattice"
        }
    }
}

impl Kind for ChannelCase {
    const NAME: &'static str = "channel";
    type Setup = ChannelSetup;

    fn setup(&self, ctx: &Context) -> Result<ChannelSetup, CaseError> {
        self.setup_checked(ctx)
    }

    fn derived(&self, setup: &ChannelSetup) -> Derived {
        self.derived_table(setup)
    }

    fn step_limit(&self, _: &ChannelSetup, steps: u64) -> Vec<StepLimit> {
        self.run.step_limit(steps)
    }

    fn build(&self, setup: &ChannelSetup, env: &Build) -> Result<Box<dyn Model>, RunError> {
        let solver = lattice_solver(self.geometry(setup), &self.lattice, setup.force, env.pool)?;
        Ok(Box::new(ChannelModel {
            case: self.clone(),
            setup: setup.clone(),
            solver,
        }))
    }
}

/// A channel being run.
struct ChannelModel {
    case: ChannelCase,
    setup: ChannelSetup,
    solver: Solver,
}

impl Model for ChannelModel {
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
        Guards::lattice(self.case.lattice.max_mach, self.case.force_key())
    }
    fn schedule(&self) -> Schedule {
        Schedule::steady(&self.case.run)
    }
    fn observe(&mut self, sums: Option<&lbm::FluidSums>, _: u64) -> Result<Observation, RunError> {
        let sums = sums.expect("a fluid");
        let u = &self.setup.units;
        let mean = sums.velocity[0] / sums.nodes as f64;
        Ok(Observation {
            row: vec![
                ("max_velocity_m_s", u.velocity_to_si(sums.max_speed)),
                ("mean_velocity_m_s", u.velocity_to_si(mean)),
            ],
            monitor: Some(sums.max_speed),
            ..Observation::default()
        })
    }
    fn finish(
        &mut self,
        results: &ResultsFile,
        _: &OutputDir,
        stats: &RunStats,
    ) -> Result<Map<String, Value>, RunError> {
        let (case, s, solver) = (&self.case, &self.setup, &self.solver);
        let units = s.units;
        write_fluid(results, solver, &units)?;
        let h = s.width_cells;
        let sums = solver.fluid_sums();
        let mean = sums.velocity[0] / sums.nodes as f64;
        let mut m = Map::new();
        m.insert(
            "shape".into(),
            json!(match case.channel.shape {
                ChannelShape::Plates => "plates",
                ChannelShape::Duct => "duct",
            }),
        );
        m.insert("width_cells".into(), json!(h));
        m.insert(
            "max_velocity_m_s".into(),
            json!(units.velocity_to_si(sums.max_speed)),
        );
        m.insert(
            "mean_velocity_m_s".into(),
            json!(units.velocity_to_si(mean)),
        );
        m.insert("mach_max".into(), json!(stats.mach));
        m.insert(
            "reynolds_number".into(),
            json!(sums.max_speed * h as f64 / s.nu),
        );
        let k = s.nu * mean / s.force;
        m.insert("permeability_lattice".into(), json!(k));
        m.insert("permeability_m2".into(), json!(units.area_to_si(k)));
        let hf = h as f64;
        let analytic_mean = match case.channel.shape {
            ChannelShape::Plates => s.force * hf * hf / (12.0 * s.nu),
            ChannelShape::Duct => reference::duct_mean_velocity(s.force, s.nu, hf, hf),
        };
        let k_exact = s.nu * analytic_mean / s.force;
        m.insert(
            "analytic_permeability_m2".into(),
            json!(units.area_to_si(k_exact)),
        );
        m.insert("permeability_error_rel".into(), json!(k / k_exact - 1.0));
        if case.channel.shape == ChannelShape::Plates {
            // Node-wise comparison with the parabola, walls halfway between nodes.
            let peak = reference::plates_velocity(s.force, s.nu, hf, 0.5 * hf);
            let magic = case.lattice.collision().magic(case.lattice.tau);
            let slip = reference::bounce_back_slip(s.force, s.nu, magic);
            // The exact steady solution of the scheme (the parabola at the nodes plus the
            // uniform slip) has the mean F(H² + 8Λ − 1)/(12ν): k = (H² + 8Λ − 1)/12.
            let k_discrete = (hf * hf + 8.0 * magic - 1.0) / 12.0;
            m.insert(
                "discrete_permeability_m2".into(),
                json!(units.area_to_si(k_discrete)),
            );
            m.insert(
                "permeability_error_discrete_rel".into(),
                json!(k / k_discrete - 1.0),
            );
            let (mut err, mut err_slip) = (0.0f64, 0.0f64);
            for j in 1..=h {
                let exact = reference::plates_velocity(s.force, s.nu, hf, j as f64 - 0.5);
                let u = solver.moments(solver.geometry().index(0, 0, j)).1[0];
                err = err.max((u - exact).abs() / peak);
                err_slip = err_slip.max((u - exact - slip).abs() / peak);
            }
            m.insert(
                "analytic_max_velocity_m_s".into(),
                json!(units.velocity_to_si(peak)),
            );
            m.insert("profile_error_rel".into(), json!(err));
            m.insert(
                "bounce_back_slip_m_s".into(),
                json!(units.velocity_to_si(slip)),
            );
            m.insert("profile_error_after_slip_rel".into(), json!(err_slip));
        }
        Ok(m)
    }
}
