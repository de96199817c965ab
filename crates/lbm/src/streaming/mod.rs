//! In-place streaming by the AA pattern (Bailey et al. 2009), fused with the collision.
//!
//! One array of populations, structure of arrays (`f[a * stride + node]`, x fastest), and two
//! alternating sweeps:
//! - **even** (natural layout in): each node reads its own `f_a`, collides, and stores
//!   `f*_a` into its own slot `ā` — no neighbour is touched;
//! - **odd**: each node reads `f_a` from slot `ā` of node `x − e_a` (the even sweep's
//!   output, streamed), collides, and stores `f*_a` into slot `a` of node `x + e_a`,
//!   which leaves the natural layout again.
//!
//! Both sweeps read and write the same 19 locations per node, so the traffic is
//! 2 × 19 × 8 = 304 bytes per node update with no write-allocate, and the sets of
//! different nodes are disjoint (`x ↦ x + e_a` is a bijection on the periodic lattice).
//! Links into non-fluid nodes are closed by [`LinkRule`]s: in the even sweep the rule's
//! value goes into the boundary node's slot `a` (read back by the odd sweep as the
//! streamed population), in the odd sweep into the node's own slot `ā`.
//!
//! Bulk nodes (all 18 neighbours fluid, not on the x seam) run in vector bundles of
//! 4 or 8 with the instruction set picked at run time; the rest run one by one.

use crate::Real;
use crate::boundary::LinkRule;
use crate::collision::{Pops, Rates, collide, collide_psm};
use crate::geometry::Geometry;
use crate::lanes::Lanes;
use crate::lattice::{C, OPP, Q};
use crate::psm::PlaneCells;

mod gather;
mod isa;
mod kernel;
mod plan;

use gather::*;
pub use isa::Isa;
use isa::*;
use kernel::*;
pub(crate) use kernel::{Populations, Sweep};
use plan::*;
pub(crate) use plan::{Plan, RunCutter, neighbour, wrap};
