//! How a covered cell is weighted: the PSM weight `B(γ)` (docs/model.md §4, Eq. 22)
//! and the point of the cell whose rigid-body velocity it is given.

/// How the PSM weight `B` follows from the solid fraction `γ`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Weighting {
    /// `B = γ (τ − ½) / ((1 − γ) + (τ − ½))` (Noble & Torczynski 1998, Eq. 22).
    #[default]
    NobleTorczynski,
    /// `B = γ`.
    SolidFraction,
}

impl Weighting {
    /// `B(γ)` at relaxation time `tau`.
    pub fn weight(self, gamma: f64, tau: f64) -> f64 {
        match self {
            Weighting::NobleTorczynski => {
                let t = tau - 0.5;
                gamma * t / ((1.0 - gamma) + t)
            }
            Weighting::SolidFraction => gamma,
        }
    }
}

/// Where in a covered cell the particle's rigid motion is taken: the point `x` of the
/// surface velocity `v + ω × (x − x_p)` given to the cell, and of the arm `x − x_p` of
/// the cell's share of the torque (the two kept the same, so the power the particle
/// gives the cells is `F · v + T · ω`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum SurfacePoint {
    /// The node (cell centre), Eq. 25 as written.
    #[default]
    Node,
    /// The centroid of the cell's covered part, from `γ` and the outward normal as for
    /// a slab of the cell: `x_n − n (1 − γ) Δx / 2` (the node where `γ = 1`). The mean
    /// of the rigid motion over the covered part; halves the torque error of a
    /// spinning sphere (docs/validation.md).
    Centroid,
}

impl SurfacePoint {
    /// The arm `x − x_p` of a cell whose node is at arm `node` and whose solid
    /// fraction (own share) is `gamma`.
    #[inline(always)]
    pub fn arm(self, node: [f64; 3], gamma: f64) -> [f64; 3] {
        match self {
            SurfacePoint::Node => node,
            SurfacePoint::Centroid if gamma < 1.0 => {
                let r2 = node[0] * node[0] + node[1] * node[1] + node[2] * node[2];
                if r2 == 0.0 {
                    return node;
                }
                let k = 1.0 - 0.5 * (1.0 - gamma) / r2.sqrt();
                node.map(|x| x * k)
            }
            SurfacePoint::Centroid => node,
        }
    }
}
