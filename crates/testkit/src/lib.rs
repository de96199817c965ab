//! What lbdem's tests and benchmarks share: one seeded random generator, the median of
//! repeated timings, and the memory-bandwidth reference of the lattice roofline. A
//! dev-dependency only: no library crate depends on it.

use std::time::Instant;

use rayon::prelude::*;

/// Knuth's MMIX linear congruential generator: a reproducible stream for test and
/// benchmark inputs (not for the physics: the packing generator has its own).
#[derive(Clone, Debug)]
pub struct Lcg(u64);

impl Lcg {
    /// A generator started from `seed`.
    pub fn new(seed: u64) -> Self {
        Self(seed)
    }

    /// The next value, uniform in `[0, 1)` (the top 53 bits of the state).
    pub fn uniform(&mut self) -> f64 {
        self.0 = self
            .0
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (self.0 >> 11) as f64 / (1u64 << 53) as f64
    }

    /// The next value, uniform in `[−½, ½)`.
    pub fn centred(&mut self) -> f64 {
        self.uniform() - 0.5
    }
}

/// The environment variable `name` parsed as a `T`, or `default` when it is unset or
/// does not parse (the benches' knobs).
pub fn env_or<T: std::str::FromStr>(name: &str, default: T) -> T {
    std::env::var(name)
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(default)
}

/// The median of `v` (the upper one of an even count).
///
/// # Panics
/// If `v` is empty or holds a NaN.
pub fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(|a, b| a.partial_cmp(b).expect("no NaN"));
    v[v.len() / 2]
}

/// The memory-bandwidth reference of the D3Q19 roofline: an in-place update
/// `a[i] = a[i]·s + t` of 19 arrays at once, laid out as the lattice's populations
/// (one allocation, arrays a stride of the node count rounded up to 4 KiB plus three
/// cache lines apart), each thread streaming its range of nodes through all 19 in
/// blocks of 8 nodes — the access of the AA pattern, 19 streams in flight, 2 × 19 × 8
/// bytes per node and no write-allocate traffic.
pub struct Bandwidth {
    data: Vec<f64>,
    nodes: usize,
    stride: usize,
}

impl Bandwidth {
    /// Arrays of 19 directions.
    pub const ARRAYS: usize = 19;
    /// Nodes per array: 19 × 2²³ × 8 bytes = 1.19 GiB in all, far beyond any cache.
    pub const NODES: usize = 1 << 23;
    /// Nodes per parallel chunk.
    const CHUNK: usize = 1 << 12;

    /// The arrays, filled.
    pub fn new() -> Self {
        let nodes = Self::NODES;
        let stride = nodes.div_ceil(512) * 512 + 24;
        Self {
            data: vec![1.0; Self::ARRAYS * stride],
            nodes,
            stride,
        }
    }

    /// One pass on the threads of `pool`; returns GB/s (16 bytes per value: one read,
    /// one write).
    pub fn sample(&mut self, pool: &rayon::ThreadPool) -> f64 {
        let (nodes, stride) = (self.nodes, self.stride);
        let t0 = Instant::now();
        // Chunk c of every array, gathered so that one task streams all 19.
        let mut chunks: Vec<Vec<&mut [f64]>> = (0..nodes.div_ceil(Self::CHUNK))
            .map(|_| Vec::new())
            .collect();
        for array in self.data.chunks_mut(stride) {
            for (c, part) in array[..nodes].chunks_mut(Self::CHUNK).enumerate() {
                chunks[c].push(part);
            }
        }
        pool.install(|| {
            chunks.par_iter_mut().for_each(|arrays| {
                // Node blocks of 8 through all 19 arrays, as the kernel's bundles go:
                // 19 streams in flight at once.
                let len = arrays[0].len();
                for b in (0..len).step_by(8) {
                    let e = (b + 8).min(len);
                    for a in arrays.iter_mut() {
                        for v in a[b..e].iter_mut() {
                            *v = *v * 0.999_999 + 1e-7;
                        }
                    }
                }
            })
        });
        let dt = t0.elapsed().as_secs_f64();
        std::hint::black_box(&self.data);
        (Self::ARRAYS * nodes) as f64 * 16.0 / dt / 1e9
    }
}

impl Default for Bandwidth {
    fn default() -> Self {
        Self::new()
    }
}
