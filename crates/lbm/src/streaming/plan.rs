//! The sweep plan: which nodes of each row run in vector bundles and which, next to
//! a non-fluid node or on the periodic seam, through the gathered path.

use super::*;

/// A node that needs the general (scalar) path: next to a non-fluid node or on the
/// periodic seam of x.
#[derive(Clone, Debug)]
pub(crate) struct Special {
    pub idx: usize,
    /// Linear index of `x + e_a`, periodic.
    pub nbr: [usize; Q],
    /// Bit `a` set when link `a` is closed by a rule.
    pub link_mask: u32,
    /// Range into [`Plan::links`].
    pub links: (u32, u32),
}

/// What each sweep does, row by row, precomputed from the geometry.
#[derive(Clone, Debug)]
pub(crate) struct Plan {
    pub dims: [usize; 3],
    /// Distance between two directions' arrays ([`crate::field::PopulationField`]).
    pub stride: usize,
    pub(crate) row_runs: Vec<u32>,
    pub(crate) runs: Vec<(u32, u32)>,
    pub(crate) row_specials: Vec<u32>,
    pub specials: Vec<Special>,
    pub links: Vec<(u8, LinkRule)>,
}

/// Cuts a row's nodes into runs of consecutive bulk nodes `(start, end)`.
#[derive(Default)]
pub(crate) struct RunCutter {
    start: Option<usize>,
}

impl RunCutter {
    /// Node x of the row is (`bulk`) or is not in a run.
    #[inline]
    pub(crate) fn node(&mut self, x: usize, bulk: bool, runs: &mut Vec<(u32, u32)>) {
        match (bulk, self.start) {
            (true, None) => self.start = Some(x),
            (false, Some(s)) => {
                runs.push((s as u32, x as u32));
                self.start = None;
            }
            _ => {}
        }
    }

    /// Closes the row of `nx` nodes.
    #[inline]
    pub(crate) fn end(self, nx: usize, runs: &mut Vec<(u32, u32)>) {
        if let Some(s) = self.start {
            runs.push((s as u32, nx as u32));
        }
    }
}

/// `i + c` on a periodic axis of length `len`, for `c ∈ {−1, 0, 1}`.
#[inline(always)]
pub(crate) fn wrap(i: usize, c: i32, len: usize) -> usize {
    match c {
        0 => i,
        1 => {
            if i + 1 == len {
                0
            } else {
                i + 1
            }
        }
        _ => {
            if i == 0 {
                len - 1
            } else {
                i - 1
            }
        }
    }
}

/// Linear index of the periodic neighbour `x + e_a` (no integer division: the sweeps'
/// gathered paths call it per node).
#[inline(always)]
pub(crate) fn neighbour(dims: [usize; 3], x: usize, y: usize, z: usize, a: usize) -> usize {
    let [nx, ny, nz] = dims;
    wrap(x, C[a][0], nx) + nx * (wrap(y, C[a][1], ny) + ny * wrap(z, C[a][2], nz))
}

impl Plan {
    pub(crate) fn new(geometry: &Geometry) -> Self {
        let dims = geometry.dims();
        let [nx, ny, nz] = dims;
        let mut plan = Plan {
            dims,
            stride: crate::field::stride_for(nx * ny * nz),
            row_runs: vec![0],
            runs: Vec::new(),
            row_specials: vec![0],
            specials: Vec::new(),
            links: Vec::new(),
        };
        for z in 0..nz {
            for y in 0..ny {
                let mut cut = RunCutter::default();
                for x in 0..nx {
                    let idx = geometry.index(x, y, z);
                    let mut bulk = false;
                    if geometry.is_fluid(idx) {
                        let mut nbr = [0usize; Q];
                        let mut link_mask = 0u32;
                        let first = plan.links.len() as u32;
                        for a in 0..Q {
                            nbr[a] = neighbour(dims, x, y, z, a);
                            if let Some(rule) = LinkRule::for_node(geometry.node(nbr[a])) {
                                link_mask |= 1 << a;
                                plan.links.push((a as u8, rule));
                            }
                        }
                        if link_mask == 0 && x >= 1 && x + 1 < nx {
                            bulk = true;
                        } else {
                            plan.specials.push(Special {
                                idx,
                                nbr,
                                link_mask,
                                links: (first, plan.links.len() as u32),
                            });
                        }
                    }
                    cut.node(x, bulk, &mut plan.runs);
                }
                cut.end(nx, &mut plan.runs);
                plan.row_runs.push(plan.runs.len() as u32);
                plan.row_specials.push(plan.specials.len() as u32);
            }
        }
        plan
    }

    pub(crate) fn runs_of(&self, row: usize) -> &[(u32, u32)] {
        &self.runs[self.row_runs[row] as usize..self.row_runs[row + 1] as usize]
    }

    pub(crate) fn specials_of(&self, row: usize) -> &[Special] {
        &self.specials[self.row_specials[row] as usize..self.row_specials[row + 1] as usize]
    }
}
