//! The input: contacts between particles, and the analysis options.

/// One contact of a snapshot.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Contact {
    /// Id of the first particle.
    pub i: u64,
    /// Id of the second particle.
    pub j: u64,
    /// Magnitude of the normal force (N); the edge weight `w_ij` (Eq. 28).
    pub normal_force: f64,
    /// Magnitude of the tangential force (N).
    pub tangential_force: f64,
    /// Whether the pair is cemented by an intact bond.
    pub bonded: bool,
}

impl Contact {
    /// The contact's key: its two ids, smaller first.
    pub fn key(&self) -> (u64, u64) {
        if self.i <= self.j {
            (self.i, self.j)
        } else {
            (self.j, self.i)
        }
    }
}

/// What counts as an edge and as a strong contact.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct NetworkOptions {
    /// A contact is an edge when its normal force exceeds this (N); 0 by default
    /// (every contact that carries force, bonded or not).
    pub force_threshold: f64,
    /// A contact is strong when its normal force exceeds this factor times the mean
    /// normal force of the edges; 1 by default (Radjai's strong network).
    pub strong_factor: f64,
}

impl Default for NetworkOptions {
    fn default() -> Self {
        Self {
            force_threshold: 0.0,
            strong_factor: 1.0,
        }
    }
}
