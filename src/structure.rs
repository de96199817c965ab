//! Sphere structures: reading sphere lists and voxelising them onto a lattice.

use std::path::Path;

/// A sphere (SI units).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Sphere {
    /// Centre (m).
    pub centre: [f64; 3],
    /// Radius (m).
    pub radius: f64,
}

/// Reads spheres from a CSV file (`x, y, z, r` in m, an optional header line, `#`
/// comments) or, by extension `.h5`, from an lbdem results file's `/particles`.
pub fn read_spheres(path: &Path) -> Result<Vec<Sphere>, String> {
    let ext = path.extension().and_then(|e| e.to_str()).unwrap_or("");
    let spheres = if ext == "h5" || ext == "hdf5" {
        read_h5(path)?
    } else {
        let text = std::fs::read_to_string(path)
            .map_err(|e| format!("cannot read {}: {e}", path.display()))?;
        parse_csv(&text).map_err(|e| format!("{}: {e}", path.display()))?
    };
    if spheres.is_empty() {
        return Err(format!("{} holds no sphere", path.display()));
    }
    Ok(spheres)
}

/// Parses `x, y, z, r` rows (comma or whitespace separated).
pub fn parse_csv(text: &str) -> Result<Vec<Sphere>, String> {
    let mut out = Vec::new();
    for (i, line) in text.lines().enumerate() {
        let line = line.trim();
        if line.is_empty() || line.starts_with('#') {
            continue;
        }
        let fields: Vec<&str> = line
            .split(|c: char| c == ',' || c.is_whitespace())
            .filter(|s| !s.is_empty())
            .collect();
        let nums: Result<Vec<f64>, _> = fields.iter().map(|s| s.parse::<f64>()).collect();
        match nums {
            Ok(v) if v.len() == 4 => {
                if !(v[3] > 0.0) || v.iter().any(|x| !x.is_finite()) {
                    return Err(format!(
                        "line {}: radius must be positive and values finite",
                        i + 1
                    ));
                }
                out.push(Sphere {
                    centre: [v[0], v[1], v[2]],
                    radius: v[3],
                });
            }
            Ok(v) => {
                return Err(format!(
                    "line {}: expected 4 columns x, y, z, r, found {}",
                    i + 1,
                    v.len()
                ));
            }
            Err(_) if out.is_empty() => continue, // a header line
            Err(_) => return Err(format!("line {}: not a number row: {line}", i + 1)),
        }
    }
    Ok(out)
}

/// Dataset `name` of `file` (read from `path`), flat.
#[cfg(feature = "hdf5")]
fn read_dataset<T: hdf5::H5Type>(
    file: &hdf5::File,
    path: &Path,
    name: &str,
) -> Result<Vec<T>, String> {
    file.dataset(name)
        .and_then(|d| d.read_raw())
        .map_err(|e| format!("{}: /{name}: {e}", path.display()))
}

#[cfg(feature = "hdf5")]
fn read_h5(path: &Path) -> Result<Vec<Sphere>, String> {
    let file =
        hdf5::File::open(path).map_err(|e| format!("cannot open {}: {e}", path.display()))?;
    let pos: Vec<f64> = read_dataset(&file, path, "particles/position")?;
    let rad: Vec<f64> = read_dataset(&file, path, "particles/radius")?;
    if pos.len() != 3 * rad.len() {
        return Err(format!(
            "{}: /particles/position is not (N, 3) for N radii",
            path.display()
        ));
    }
    Ok(rad
        .iter()
        .enumerate()
        .map(|(i, &r)| Sphere {
            centre: [pos[3 * i], pos[3 * i + 1], pos[3 * i + 2]],
            radius: r,
        })
        .collect())
}

#[cfg(not(feature = "hdf5"))]
fn read_h5(path: &Path) -> Result<Vec<Sphere>, String> {
    Err(format!(
        "{}: this build has no HDF5 support (feature `hdf5`)",
        path.display()
    ))
}

/// A DEM sample read back from an lbdem results file: `/particles`, `/bonds` (with
/// their state; a file written before the bonds' shear state was recorded gives zero
/// shear and no damping) and `/walls`, with the kind and the case text that wrote it.
#[derive(Clone, Debug)]
pub struct DemSample {
    /// The root attribute `kind`.
    pub kind: String,
    /// The root attribute `case_toml`: the case as run.
    pub case_toml: String,
    /// Ids.
    pub id: Vec<u64>,
    /// Centres (m).
    pub position: Vec<[f64; 3]>,
    /// Radii (m).
    pub radius: Vec<f64>,
    /// Masses (kg).
    pub mass: Vec<f64>,
    /// Velocities (m/s).
    pub velocity: Vec<[f64; 3]>,
    /// Angular velocities (rad/s).
    pub angular_velocity: Vec<[f64; 3]>,
    /// The bonds, broken ones included.
    pub bonds: Vec<dem::Bond>,
    /// The walls: `(point, outward normal into the sample)`.
    pub walls: Vec<([f64; 3], [f64; 3])>,
}

/// Reads the DEM sample of a results file (`packing`, `dem`, …).
#[cfg(feature = "hdf5")]
pub fn read_dem_sample(path: &Path) -> Result<DemSample, String> {
    use hdf5::types::VarLenUnicode;
    let file =
        hdf5::File::open(path).map_err(|e| format!("cannot open {}: {e}", path.display()))?;
    let attr = |name: &str| -> Result<String, String> {
        file.attr(name)
            .and_then(|a| a.read_scalar::<VarLenUnicode>())
            .map(|v| v.as_str().to_string())
            .map_err(|e| format!("{}: the attribute {name}: {e}", path.display()))
    };
    let has = |name: &str| file.link_exists(name);
    let f64s = |name: &str| read_dataset::<f64>(&file, path, name);
    let u64s = |name: &str| read_dataset::<u64>(&file, path, name);
    let triples = |name: &str, n: usize| -> Result<Vec<[f64; 3]>, String> {
        let v = f64s(name)?;
        if v.len() != 3 * n {
            return Err(format!(
                "{}: /{name} has {} values, not (n, 3) for n = {n}",
                path.display(),
                v.len()
            ));
        }
        Ok(v.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect())
    };
    let same = |name: &str, len: usize, n: usize| -> Result<(), String> {
        if len == n {
            Ok(())
        } else {
            Err(format!(
                "{}: /{name} has {len} rows, not {n}",
                path.display()
            ))
        }
    };
    let (kind, case_toml) = (attr("kind")?, attr("case_toml")?);
    let id = u64s("particles/id")?;
    let n = id.len();
    let radius = f64s("particles/radius")?;
    same("particles/radius", radius.len(), n)?;
    let mass = f64s("particles/mass")?;
    same("particles/mass", mass.len(), n)?;
    let position = triples("particles/position", n)?;
    let velocity = triples("particles/velocity", n)?;
    let angular_velocity = triples("particles/angular_velocity", n)?;
    let mut bonds = Vec::new();
    if has("bonds") && has("bonds/i") {
        let (bi, bj) = (u64s("bonds/i")?, u64s("bonds/j")?);
        let m = bi.len();
        same("bonds/j", bj.len(), m)?;
        let column = |name: &str| -> Result<Vec<f64>, String> {
            let v = f64s(&format!("bonds/{name}"))?;
            same(&format!("bonds/{name}"), v.len(), m)?;
            Ok(v)
        };
        let optional = |name: &str| -> Result<Vec<f64>, String> {
            if has(&format!("bonds/{name}")) {
                column(name)
            } else {
                Ok(vec![0.0; m])
            }
        };
        let (rl, kn, ks) = (
            column("rest_length")?,
            column("normal_stiffness")?,
            column("shear_stiffness")?,
        );
        let (ft, fs, fnow) = (
            column("max_tension")?,
            column("max_shear")?,
            column("normal_force")?,
        );
        let (cn, cs, fsh) = (
            optional("normal_damping")?,
            optional("shear_damping")?,
            optional("shear_force")?,
        );
        let shear = if has("bonds/shear_displacement") {
            triples("bonds/shear_displacement", m)?
        } else {
            vec![[0.0; 3]; m]
        };
        let intact: Vec<u8> = read_dataset(&file, path, "bonds/intact")?;
        same("bonds/intact", intact.len(), m)?;
        for k in 0..m {
            bonds.push(dem::Bond {
                i: bi[k],
                j: bj[k],
                rest_length: rl[k],
                kn: kn[k],
                ks: ks[k],
                max_tension: ft[k],
                max_shear: fs[k],
                normal_damping: cn[k],
                shear_damping: cs[k],
                shear: dem::math::Vec3::from(shear[k]),
                normal_force: fnow[k],
                shear_force: fsh[k],
                intact: intact[k] != 0,
            });
        }
    }
    let walls = if has("walls") && has("walls/point") {
        let points = f64s("walls/point")?;
        let w = points.len() / 3;
        let points = triples("walls/point", w)?;
        let normals = triples("walls/normal", w)?;
        points.into_iter().zip(normals).collect()
    } else {
        Vec::new()
    };
    Ok(DemSample {
        kind,
        case_toml,
        id,
        position,
        radius,
        mass,
        velocity,
        angular_velocity,
        bonds,
        walls,
    })
}

#[cfg(not(feature = "hdf5"))]
pub fn read_dem_sample(path: &Path) -> Result<DemSample, String> {
    Err(format!(
        "{}: this build has no HDF5 support (feature `hdf5`)",
        path.display()
    ))
}

/// Solid mask (x fastest) of a periodic box of `dims` cells of size `dx` whose lower
/// corner is `origin`: a node is solid when its centre `origin + (i + ½)Δx` lies inside
/// a sphere or one of its periodic images.
pub fn voxelize(spheres: &[Sphere], origin: [f64; 3], dx: f64, dims: [usize; 3]) -> Vec<bool> {
    let [nx, ny, nz] = dims;
    let mut solid = vec![false; nx * ny * nz];
    for s in spheres {
        let r = s.radius / dx;
        let r2 = r * r;
        // Per axis, the nodes the sphere can reach and their offset from its centre: the
        // nodes of its span, or, when the span covers the period, every node once at its
        // nearest image (so that a huge sphere costs one pass over the box, no more).
        let axis = |d: usize, n: usize| -> Vec<(usize, f64)> {
            let c = (s.centre[d] - origin[d]) / dx - 0.5; // in node-index coordinates
            let (lo, hi) = ((c - r).floor(), (c + r).ceil());
            if hi - lo + 1.0 >= n as f64 || !(hi - lo).is_finite() {
                let nf = n as f64;
                (0..n)
                    .map(|x| {
                        let d = (x as f64 - c).rem_euclid(nf);
                        (x, if d > 0.5 * nf { d - nf } else { d })
                    })
                    .collect()
            } else {
                (lo as i64..=hi as i64)
                    .map(|i| (i.rem_euclid(n as i64) as usize, i as f64 - c))
                    .collect()
            }
        };
        let (ax, ay, az) = (axis(0, nx), axis(1, ny), axis(2, nz));
        for &(z, dz) in &az {
            for &(y, dy) in &ay {
                for &(x, dxx) in &ax {
                    if dxx * dxx + dy * dy + dz * dz < r2 {
                        solid[x + nx * (y + ny * z)] = true;
                    }
                }
            }
        }
    }
    solid
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A DEM state written to a results file reads back whole: every particle and bond
    /// field the run keeps (the bonds' shear spring and dampers included), bit for bit.
    #[cfg(feature = "hdf5")]
    #[test]
    fn a_written_dem_state_reads_back_bit_for_bit() {
        use dem::math::Vec3;
        let mut p = dem::Particles::new();
        for k in 0..3 {
            let i = p
                .insert(
                    10 + 2 * k,
                    Vec3::new(1e-3 * k as f64, 2e-3, 3e-3),
                    5e-4,
                    1e-6,
                    0,
                )
                .unwrap();
            p.velocity[i] = Vec3::new(0.1, -0.2, 0.3 * k as f64);
            p.angular_velocity[i] = Vec3::new(1.0, 2.0, 3.0 + k as f64);
        }
        let material = dem::Material {
            density: 2650.0,
            young: 1e9,
            poisson: 0.3,
            friction: 0.45,
            restitution: 0.5,
            rolling_friction: 0.0,
        };
        let walls = vec![dem::Wall::new(Vec3::zeros(), Vec3::z(), material)];
        let mut sys =
            dem::DemSystem::new(p, vec![material], walls, dem::DemParams::default()).unwrap();
        let bond = |i, j, intact| dem::Bond {
            i,
            j,
            rest_length: 1.0001e-3,
            kn: 1.5e5,
            ks: 6e4,
            max_tension: 0.4,
            max_shear: 0.3,
            normal_damping: 1.25e-2,
            shear_damping: 7.5e-3,
            shear: Vec3::new(1e-9, -2e-9, 3e-10),
            normal_force: -0.01,
            shear_force: 0.02,
            intact,
        };
        sys.add_bonds(vec![bond(10, 12, true), bond(12, 14, false)])
            .unwrap();
        assert!(
            sys.add_bonds(vec![bond(10, 12, true)]).is_err(),
            "a pair twice"
        );
        assert!(
            sys.add_bonds(vec![bond(10, 99, true)]).is_err(),
            "no such grain"
        );
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("results.h5");
        let units = crate::units::Units {
            dx: 0.0,
            dt: 1e-7,
            rho: 2650.0,
        };
        let f = crate::output::ResultsFile::create(&path, "packing", "kind = \"packing\"", &units)
            .unwrap();
        crate::output::write_dem_state(&f, "", &sys).unwrap();
        f.close().unwrap();
        let back = read_dem_sample(&path).unwrap();
        assert_eq!(
            (back.kind.as_str(), back.case_toml.as_str()),
            ("packing", "kind = \"packing\"")
        );
        let q = &sys.particles;
        assert_eq!(back.id, q.id);
        assert_eq!(back.radius, q.radius);
        assert_eq!(back.mass, q.mass);
        let arr = |v: &[Vec3]| v.iter().map(|x| [x.x, x.y, x.z]).collect::<Vec<_>>();
        assert_eq!(back.position, arr(&q.position));
        assert_eq!(back.velocity, arr(&q.velocity));
        assert_eq!(back.angular_velocity, arr(&q.angular_velocity));
        assert_eq!(back.bonds.len(), 2);
        assert_eq!(back.bonds, sys.bonds);
        assert_eq!(back.walls, vec![([0.0; 3], [0.0, 0.0, 1.0])]);
    }

    #[test]
    fn csv_with_header_and_comments() {
        let s = parse_csv("x,y,z,r\n# a comment\n1e-3, 2e-3, 3e-3, 5e-4\n0 0 0 1\n").unwrap();
        assert_eq!(s.len(), 2);
        assert_eq!(s[0].radius, 5e-4);
        assert!(parse_csv("1,2,3\n").is_err());
    }

    #[test]
    fn voxel_volume_converges_to_the_sphere_volume_and_wraps() {
        let r = 10.0;
        let n = 32;
        let m = voxelize(
            &[Sphere {
                centre: [16.0; 3],
                radius: r,
            }],
            [0.0; 3],
            1.0,
            [n, n, n],
        );
        let v = m.iter().filter(|&&b| b).count() as f64;
        let exact = 4.0 / 3.0 * std::f64::consts::PI * r.powi(3);
        assert!((v / exact - 1.0).abs() < 0.01, "{v} vs {exact}");
        // A sphere centred on the corner is split over the eight corners, same volume.
        let w = voxelize(
            &[Sphere {
                centre: [0.0; 3],
                radius: r,
            }],
            [0.0; 3],
            1.0,
            [n, n, n],
        );
        assert_eq!(w.iter().filter(|&&b| b).count() as f64, v);
    }
}
