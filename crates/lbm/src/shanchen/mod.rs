//! Shan–Chen two-component flow (docs/model.md §3; the paper's Eqs. 13–20): two
//! populations σ = 0 (wetting, "water") and 1 (non-wetting, "oil") on D3Q19, each with
//! its own τ_σ; a common velocity (Eq. 16) shifted by each component's force (the
//! velocity-shift forcing of Eq. 15); the fluid–fluid force with coupling `G` (Eq. 19,
//! ψ = ρ) and the fluid–solid adhesion `G_s^σ` (Eq. 20); an external acceleration per
//! component. Periodic in every direction, halfway bounce-back on solid nodes.
//!
//! Each step is one sweep over the lattice (`kernel`): the populations stored as
//! structure of arrays (both components interleaved in each direction's array) and
//! streamed in place by the AA pattern, as the single-phase engine's; bulk nodes in
//! vector bundles of the instruction set found at run time; the next step's densities
//! summed behind the sweep while its planes are in cache. No reduction crosses nodes,
//! so the result does not depend on the thread count.

use std::sync::Arc;

use rayon::prelude::*;

use crate::Real;
use crate::field::PopulationField;
use crate::lattice::{C, CS2, OPP, Q, W};
use crate::streaming::Isa;

mod kernel;

/// The two components' parameters (lattice units).
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct TwoComponentParams {
    /// Relaxation times τ_σ (ν_σ = c_s² (τ_σ − ½)).
    pub tau: [Real; 2],
    /// Fluid–fluid coupling G = G₀₁ = G₁₀ (G_σσ = 0), Eq. 19; positive: the components
    /// repel.
    pub g: Real,
    /// Adhesion G_s^σ of each component to the solid, Eq. 20: negative attracts.
    pub g_solid: [Real; 2],
    /// External acceleration of each component (a force density ρ_σ a_σ).
    pub acceleration: [[Real; 3]; 2],
    /// How the forces enter the collision.
    #[serde(default)]
    pub forcing: Forcing,
    /// Which relaxation time a component relaxes with where both are present.
    #[serde(default)]
    pub relaxation: Relaxation,
}

/// Which relaxation time each component relaxes with (the same when `τ₀ = τ₁`).
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Relaxation {
    /// Its own, τ_σ (the paper's Eqs. 13–14). With τ₀ ≠ τ₁ the mixture's viscous
    /// stress is `Σ_σ (τ_σ − ½) c_s² ∂(ρ_σ u)`: where ρ_σ changes across an interface
    /// the part `u Σ_σ ν_σ ∂ρ_σ` does not cancel, a stress proportional to the velocity,
    /// and layered flow misses its analytical solution at any resolution
    /// (docs/validation.md, "Layered co-current flow").
    #[default]
    Component,
    /// Both components at a node relax with one τ, `τ₀ + x̂ (τ₁ − τ₀)`, where
    /// `x̂ = (x₁ − d)/(1 − 2d)` clamped to [0, 1], `x₁ = ρ₁/(ρ₀ + ρ₁)` and `d` the
    /// dissolved fraction of a bulk phase: each bulk phase, with its dissolved share of
    /// the other component, has exactly its own τ_σ, and the interface a mixture of
    /// both. With the explicit forcing the stress is then `ρν(∂u + ∂uᵀ)` across the
    /// interface too.
    Mixture {
        /// The fraction `d` of the other component in a bulk phase (the coexisting
        /// minority density over the total).
        dissolved: Real,
    },
}

/// How the forces enter the collision.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub enum Forcing {
    /// The paper's Eq. 15: each component relaxes to an equilibrium at the common
    /// velocity shifted by `τ_σ F_σ / ρ_σ`. Its coexisting densities depend on τ
    /// (docs/validation.md, "Surface tension against τ and G").
    #[default]
    VelocityShift,
    /// Explicit forcing (Guo's source term per component, Porter et al. 2012): every
    /// component relaxes to an equilibrium at the barycentric velocity
    /// `u = (Σ j_σ + ½ Σ F_σ)/ρ`, plus `(1 − 1/(2τ_σ)) w_q [3(c − u) + 9(c·u) c]·F_σ`.
    /// An experiment: not the paper's scheme.
    Explicit,
}

impl Forcing {
    /// The measured `cos θ` of a wall over Huang et al.'s (2007) estimate
    /// `(G_s¹ − G_s⁰) / (G (ρ_major − ρ_minor)/2)`, with this forcing's calibrated set:
    /// 1 for the velocity shift (its menisci are within 0.8° of the estimate), 1.556 for
    /// the explicit forcing (G = 1.5: its menisci on a 40-node channel, fitted through
    /// the origin over 37°–108°, each within 0.8°; docs/validation.md, "Contact angle
    /// with the explicit forcing").
    pub fn angle_calibration(self) -> Real {
        match self {
            Self::VelocityShift => 1.0,
            Self::Explicit => 1.556,
        }
    }
}

/// What a checkpoint of a two-component lattice holds: the populations of both
/// components (`node * 19 + q`, as stored) and the steps done. The densities are
/// derived from them.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct TwoComponentState {
    /// Steps done.
    pub steps: u64,
    /// Post-streaming populations of each component.
    pub populations: [Vec<Real>; 2],
}

/// A two-component lattice.
pub struct TwoComponent {
    dims: [usize; 3],
    solid: Vec<bool>,
    plan: kernel::Plan,
    /// Both components' populations, interleaved (`f[a * stride + 2 node + σ]`), in the
    /// AA pattern's layout (`kernel`).
    f: PopulationField,
    /// Whether the layout is the swapped one (after an odd number of sweeps since the
    /// last (re)initialisation).
    swapped: bool,
    /// Densities of the current state (0 on solid nodes), interleaved as the populations
    /// (`rho[2 node + σ]`).
    rho: Vec<Real>,
    /// The next step's densities, written behind the sweep.
    next_rho: Vec<Real>,
    params: TwoComponentParams,
    steps: u64,
    isa: Isa,
    pool: Option<Arc<rayon::ThreadPool>>,
}

/// The lattice velocities as reals.
const CF: [[Real; 3]; Q] = {
    let mut c = [[0.0; 3]; Q];
    let mut q = 0;
    while q < Q {
        c[q] = [C[q][0] as Real, C[q][1] as Real, C[q][2] as Real];
        q += 1;
    }
    c
};

/// `w_q c_q`: the weights of the force sums.
const WC: [[Real; 3]; Q] = {
    let mut c = [[0.0; 3]; Q];
    let mut q = 0;
    while q < Q {
        c[q] = [W[q] * CF[q][0], W[q] * CF[q][1], W[q] * CF[q][2]];
        q += 1;
    }
    c
};

/// The equilibrium of density `rho` and velocity `u` in direction `q`.
#[inline(always)]
fn feq(q: usize, rho: Real, u: [Real; 3]) -> Real {
    let c = CF[q];
    let cu = c[0] * u[0] + c[1] * u[1] + c[2] * u[2];
    let uu = u[0] * u[0] + u[1] * u[1] + u[2] * u[2];
    W[q] * rho * (1.0 + 3.0 * cu + 4.5 * cu * cu - 1.5 * uu)
}

/// A raw pointer that may cross threads (the sweeps touch disjoint locations).
#[derive(Clone, Copy)]
struct Ptr(*mut Real);
// SAFETY: used only for disjoint writes from different threads (see its uses).
unsafe impl Send for Ptr {}
unsafe impl Sync for Ptr {}

impl TwoComponent {
    /// A lattice of `dims` with solid nodes `solid` (x fastest), the components at rest
    /// with the densities `density(node) = [ρ₀, ρ₁]` (ignored on solid nodes).
    pub fn new(
        dims: [usize; 3],
        solid: Vec<bool>,
        params: TwoComponentParams,
        density: impl Fn(usize) -> [Real; 2] + Sync,
    ) -> Self {
        let n = dims[0] * dims[1] * dims[2];
        assert_eq!(solid.len(), n, "one solid flag per node");
        assert!(
            n < u32::MAX as usize,
            "lattice too large for 32-bit node indices"
        );
        let f = PopulationField::new(2 * n);
        let mut this = Self {
            dims,
            plan: kernel::Plan::new(dims, &solid, f.stride()),
            f,
            swapped: false,
            rho: vec![0.0; 2 * n],
            next_rho: vec![0.0; 2 * n],
            solid,
            params,
            steps: 0,
            isa: Isa::detect(),
            pool: None,
        };
        this.initialise(density);
        this
    }

    /// Puts both components at rest with the densities `density(node)` (ignored on
    /// solid nodes), keeping the step count: the start of another run on the same
    /// lattice.
    pub fn initialise(&mut self, density: impl Fn(usize) -> [Real; 2] + Sync) {
        let n = self.solid.len();
        let stride = self.plan.stride;
        let solid = &self.solid;
        let f = &mut self.f;
        let run = || {
            f.as_mut_slice()
                .par_chunks_mut(stride)
                .enumerate()
                .for_each(|(q, dir)| {
                    for (i, v) in dir.iter_mut().enumerate() {
                        let (node, s) = (i / 2, i % 2);
                        *v = if node >= n || solid[node] {
                            0.0
                        } else {
                            feq(q, density(node)[s], [0.0; 3])
                        };
                    }
                });
        };
        install_on(self.pool.as_ref(), run);
        self.swapped = false;
        self.densities();
    }

    /// Runs on `pool` instead of rayon's global pool.
    pub fn with_pool(mut self, pool: Arc<rayon::ThreadPool>) -> Self {
        self.pool = Some(pool);
        self
    }

    /// Forces an instruction set for the vector path (tests and benchmarks).
    ///
    /// # Panics
    /// If the processor lacks it.
    pub fn with_isa(mut self, isa: Isa) -> Self {
        assert!(
            isa.is_supported(),
            "instruction set {isa:?} not supported here"
        );
        self.isa = isa;
        self
    }

    /// Lattice size.
    pub fn dims(&self) -> [usize; 3] {
        self.dims
    }

    /// Steps done.
    pub fn steps(&self) -> u64 {
        self.steps
    }

    /// The parameters.
    pub fn params(&self) -> &TwoComponentParams {
        &self.params
    }

    /// Whether node `i` is solid.
    pub fn is_solid(&self, i: usize) -> bool {
        self.solid[i]
    }

    /// The index of node (x, y, z).
    pub fn index(&self, x: usize, y: usize, z: usize) -> usize {
        x + self.dims[0] * (y + self.dims[1] * z)
    }

    /// The neighbour of node `i` along `c` on a periodic lattice of `dims`.
    #[inline(always)]
    pub fn neighbour(dims: [usize; 3], i: usize, c: [i32; 3]) -> usize {
        let [nx, ny, nz] = dims;
        let (x, y, z) = (i % nx, (i / nx) % ny, i / (nx * ny));
        let w = |v: usize, d: i32, n: usize| ((v as i64 + d as i64).rem_euclid(n as i64)) as usize;
        w(x, c[0], nx) + nx * (w(y, c[1], ny) + ny * w(z, c[2], nz))
    }

    /// The (post-streaming) population `f_q` of component `s` at fluid node `i`, wherever
    /// the layout keeps it; 0 on solid nodes.
    #[inline]
    pub fn population(&self, s: usize, q: usize, i: usize) -> Real {
        if self.solid[i] {
            return 0.0;
        }
        let n = self.plan.stride;
        let f = self.f.as_slice();
        if self.swapped {
            let from = Self::neighbour(self.dims, i, C[OPP[q]]);
            f[kernel::slot(n, OPP[q], from, s)]
        } else {
            f[kernel::slot(n, q, i, s)]
        }
    }

    /// The state a checkpoint holds.
    pub fn export_state(&self) -> TwoComponentState {
        let n = self.solid.len();
        let populations = [0, 1].map(|s| {
            let mut out = vec![0.0; n * Q];
            out.par_chunks_mut(Q).enumerate().for_each(|(i, node)| {
                for (q, v) in node.iter_mut().enumerate() {
                    *v = self.population(s, q, i);
                }
            });
            out
        });
        TwoComponentState {
            steps: self.steps,
            populations,
        }
    }

    /// [`TwoComponent::export_state`] borrowed: it serialises as the state does, without
    /// a copy of the populations.
    pub fn state_view(&self) -> TwoComponentStateView<'_> {
        TwoComponentStateView { lattice: self }
    }

    /// Restores an exported state into a lattice of the same size; bit for bit.
    pub fn import_state(&mut self, state: &TwoComponentState) -> Result<(), String> {
        let n = self.solid.len();
        if state.populations.iter().any(|p| p.len() != n * Q) {
            return Err(format!(
                "the two-component state has {} and {} populations, this lattice {}",
                state.populations[0].len(),
                state.populations[1].len(),
                n * Q
            ));
        }
        let stride = self.plan.stride;
        let src = &state.populations;
        self.f
            .as_mut_slice()
            .par_chunks_mut(stride)
            .enumerate()
            .for_each(|(q, dir)| {
                for (i, v) in dir.iter_mut().enumerate() {
                    let (node, s) = (i / 2, i % 2);
                    *v = if node < n { src[s][node * Q + q] } else { 0.0 };
                }
            });
        self.swapped = false;
        self.steps = state.steps;
        self.densities();
        Ok(())
    }

    /// The density of both components at node `i` (0 on solid nodes), as of the last
    /// step.
    #[inline]
    pub fn density_at(&self, i: usize) -> [Real; 2] {
        [self.rho[2 * i], self.rho[2 * i + 1]]
    }

    /// The density of `component` at every node (0 on solid nodes), as of the last step:
    /// a copy (the lattice keeps both components' densities interleaved).
    pub fn density(&self, component: usize) -> Vec<Real> {
        (0..self.solid.len())
            .map(|i| self.density_at(i)[component])
            .collect()
    }

    /// Total mass of each component (the densities summed in node order, so that the
    /// sum does not depend on the thread count).
    pub fn mass(&self) -> [Real; 2] {
        let n = self.solid.len();
        [0, 1].map(|s| (0..n).map(|i| self.density_at(i)[s]).sum())
    }

    /// Sums the densities of the current state into `rho`.
    fn densities(&mut self) {
        let (plan, isa, swapped) = (&self.plan, self.isa, self.swapped);
        let f = Ptr(self.f.as_slice().as_ptr() as *mut Real);
        let out = Ptr(self.rho.as_mut_ptr());
        let nz = self.dims[2];
        let run = || {
            (0..nz).into_par_iter().for_each(|z| {
                let (f, out) = (f, out);
                // SAFETY: planes write disjoint densities and only read populations.
                unsafe { kernel::densities_for(isa, plan, f.0 as *const Real, out.0, z, swapped) };
            });
        };
        install_on(self.pool.as_ref(), run);
    }

    /// The force on each component at fluid node `i` (Eqs. 19–20 and the external
    /// one), from the current densities.
    pub fn forces(&self, i: usize) -> [[Real; 3]; 2] {
        let (mut other, mut wall) = ([[0.0; 3]; 2], [0.0; 3]);
        for q in 1..Q {
            let j = Self::neighbour(self.dims, i, C[q]);
            let ([a, b], s) = (self.density_at(j), if self.solid[j] { 1.0 } else { 0.0 });
            for d in 0..3 {
                let e = WC[q][d];
                other[0][d] += e * a;
                other[1][d] += e * b;
                wall[d] += e * s;
            }
        }
        let p = &self.params;
        let mut out = [[0.0; 3]; 2];
        for s in 0..2 {
            let r = self.density_at(i)[s];
            let o = other[1 - s];
            for d in 0..3 {
                out[s][d] = -r * (p.g * o[d] + p.g_solid[s] * wall[d]) + r * p.acceleration[s][d];
            }
        }
        out
    }

    /// The whole fluid's density and velocity at node `i` (Eqs. 17–18):
    /// `u = (Σ_σ ρ_σ u_σ + ½ Σ_σ F_σ) / ρ`; zeros on solid nodes.
    pub fn velocity(&self, i: usize) -> (Real, [Real; 3]) {
        if self.solid[i] {
            return (0.0, [0.0; 3]);
        }
        let f = self.forces(i);
        let [a, b] = self.density_at(i);
        let rho = a + b;
        let mut u = [0.0; 3];
        for s in 0..2 {
            let j = self.momentum(s, i);
            for d in 0..3 {
                u[d] += j[d] + 0.5 * f[s][d];
            }
        }
        (rho, u.map(|v| v / rho))
    }

    /// `Σ_q f_σ c_q` of component `s` at node `i`.
    pub fn momentum(&self, s: usize, i: usize) -> [Real; 3] {
        let mut j = [0.0; 3];
        for q in 0..Q {
            let v = self.population(s, q, i);
            for d in 0..3 {
                j[d] += v * CF[q][d];
            }
        }
        j
    }

    /// The pressure at node `i`: `c_s² (ρ₀ + ρ₁) + c_s² G ρ₀ ρ₁`.
    pub fn pressure(&self, i: usize) -> Real {
        let [a, b] = self.density_at(i);
        CS2 * (a + b) + CS2 * self.params.g * a * b
    }

    /// One step: the collision of every fluid node with the forces of the current
    /// densities, streaming and bounce-back in place, and the new densities.
    pub fn step(&mut self) {
        let nz = self.dims[2];
        let threads = match &self.pool {
            Some(p) => p.current_num_threads(),
            None => rayon::current_num_threads(),
        };
        let slabs = threads.clamp(1, nz);
        let bounds: Vec<(usize, usize)> = (0..slabs)
            .map(|k| (k * nz / slabs, (k + 1) * nz / slabs))
            .collect();
        let (isa, swapped) = (self.isa, self.swapped);
        let f = self.f.as_mut_slice().as_mut_ptr();
        let sweep = kernel::Sweep {
            plan: &self.plan,
            k: kernel::Consts::new(&self.params),
            p: kernel::Shared {
                f,
                rho: self.rho.as_ptr(),
                next: self.next_rho.as_mut_ptr(),
            },
            swapped,
        };
        let sweep = &sweep; // captured whole: its raw pointers are shared as `Shared`
        let run = || {
            // The slabs, with the next densities of their inner planes.
            bounds.par_iter().for_each(|&(z0, z1)| {
                // SAFETY: slabs are disjoint sets of planes; a sweep touches only its
                // nodes' own slots and writes only its own planes' next densities.
                unsafe { kernel::slab_for(isa, sweep, z0, z1) };
            });
            // The next densities of each slab's first and last planes, now that their
            // neighbouring slabs have swept.
            bounds.par_iter().for_each(|&(z0, z1)| {
                let f = sweep.p.f as *const Real;
                let ends = [z0, z1 - 1];
                let ends = if z1 - 1 == z0 { &ends[..1] } else { &ends[..] };
                for &z in ends {
                    // SAFETY: the sweep is over; planes write disjoint densities.
                    unsafe { kernel::densities_for(isa, sweep.plan, f, sweep.p.next, z, !swapped) };
                }
            });
        };
        install_on(self.pool.as_ref(), run);
        std::mem::swap(&mut self.rho, &mut self.next_rho);
        self.swapped = !self.swapped;
        self.steps += 1;
    }
}

/// A [`TwoComponentState`] borrowed from its lattice: it serialises as the state does
/// (the populations node by node), without a copy of them.
#[derive(Clone, Copy)]
pub struct TwoComponentStateView<'a> {
    lattice: &'a TwoComponent,
}

impl serde::Serialize for TwoComponentStateView<'_> {
    fn serialize<S: serde::Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        use serde::ser::{SerializeSeq, SerializeStruct, SerializeTuple};
        struct Component<'b>(&'b TwoComponent, usize);
        impl serde::Serialize for Component<'_> {
            fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
                let n = self.0.solid.len();
                let mut seq = s.serialize_seq(Some(n * Q))?;
                for i in 0..n {
                    for q in 0..Q {
                        seq.serialize_element(&self.0.population(self.1, q, i))?;
                    }
                }
                seq.end()
            }
        }
        struct Both<'b>(&'b TwoComponent);
        impl serde::Serialize for Both<'_> {
            fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
                let mut t = s.serialize_tuple(2)?;
                t.serialize_element(&Component(self.0, 0))?;
                t.serialize_element(&Component(self.0, 1))?;
                t.end()
            }
        }
        let mut st = serializer.serialize_struct("TwoComponentState", 2)?;
        st.serialize_field("steps", &self.lattice.steps)?;
        st.serialize_field("populations", &Both(self.lattice))?;
        st.end()
    }
}

/// Runs `op` on `pool`, or on rayon's global pool.
fn install_on<R: Send>(pool: Option<&Arc<rayon::ThreadPool>>, op: impl FnOnce() -> R + Send) -> R {
    match pool {
        Some(p) => p.install(op),
        None => op(),
    }
}
