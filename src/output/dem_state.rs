//! The DEM state as `results.h5` groups: `particles`, `bonds`, `contacts` and
//! `walls`, and the logs `removed` and `breaks` (docs/output.md).

use dem::DemSystem;

use super::{Column, ResultsFile};
use crate::error::RunError;

/// The particle state under `prefix` (`""` for the root, or e.g. `snapshots/000001/`).
pub(crate) fn write_dem_state(
    results: &ResultsFile,
    prefix: &str,
    sys: &DemSystem,
) -> Result<(), RunError> {
    let path = |name: &str| format!("{prefix}{name}");
    let p = &sys.particles;
    let flat =
        |v: &[dem::math::Vec3]| -> Vec<f64> { v.iter().flat_map(|x| [x.x, x.y, x.z]).collect() };
    let (pos, vel, ang) = (
        flat(&p.position),
        flat(&p.velocity),
        flat(&p.angular_velocity),
    );
    results.write_columns(
        &path("particles"),
        &[
            Column::U64("id", &p.id),
            Column::F64("position", &pos, 3),
            Column::F64("radius", &p.radius, 1),
            Column::F64("velocity", &vel, 3),
            Column::F64("angular_velocity", &ang, 3),
            Column::F64("mass", &p.mass, 1),
        ],
    )?;
    let b = &sys.bonds;
    let ids = |f: &dyn Fn(&dem::Bond) -> u64| b.iter().map(f).collect::<Vec<u64>>();
    let val = |f: &dyn Fn(&dem::Bond) -> f64| b.iter().map(f).collect::<Vec<f64>>();
    let (bi, bj) = (ids(&|x| x.i), ids(&|x| x.j));
    let (rl, kn, ks, ft, fs, fnow) = (
        val(&|x| x.rest_length),
        val(&|x| x.kn),
        val(&|x| x.ks),
        val(&|x| x.max_tension),
        val(&|x| x.max_shear),
        val(&|x| x.normal_force),
    );
    let (cn, cs, fsh) = (
        val(&|x| x.normal_damping),
        val(&|x| x.shear_damping),
        val(&|x| x.shear_force),
    );
    let shear = flat(&b.iter().map(|x| x.shear).collect::<Vec<_>>());
    let intact: Vec<u8> = b.iter().map(|x| u8::from(x.intact)).collect();
    results.write_columns(
        &path("bonds"),
        &[
            Column::U64("i", &bi),
            Column::U64("j", &bj),
            Column::F64("rest_length", &rl, 1),
            Column::F64("normal_stiffness", &kn, 1),
            Column::F64("shear_stiffness", &ks, 1),
            Column::F64("max_tension", &ft, 1),
            Column::F64("max_shear", &fs, 1),
            Column::F64("normal_force", &fnow, 1),
            Column::F64("shear_force", &fsh, 1),
            Column::F64("shear_displacement", &shear, 3),
            Column::F64("normal_damping", &cn, 1),
            Column::F64("shear_damping", &cs, 1),
            Column::U8("intact", &intact),
        ],
    )?;
    let c = sys.contacts();
    let (ci, cj): (Vec<u64>, Vec<u64>) = c.iter().map(|x| (x.i, x.j)).unzip();
    let cn: Vec<f64> = c.iter().map(|x| x.normal_force).collect();
    let ct: Vec<f64> = c.iter().map(|x| x.tangential_force).collect();
    let cb: Vec<u8> = c.iter().map(|x| u8::from(x.bonded)).collect();
    results.write_columns(
        &path("contacts"),
        &[
            Column::U64("i", &ci),
            Column::U64("j", &cj),
            Column::F64("normal_force", &cn, 1),
            Column::F64("tangential_force", &ct, 1),
            Column::U8("bonded", &cb),
        ],
    )?;
    let wp: Vec<f64> = sys
        .walls
        .iter()
        .flat_map(|w| [w.point.x, w.point.y, w.point.z])
        .collect();
    let wn: Vec<f64> = sys
        .walls
        .iter()
        .flat_map(|w| [w.normal.x, w.normal.y, w.normal.z])
        .collect();
    let ws: Vec<f64> = sys.walls.iter().map(|w| w.stress()).collect();
    let wf: Vec<f64> = sys.walls.iter().map(|w| w.normal_force()).collect();
    let wa: Vec<f64> = sys
        .walls
        .iter()
        .map(|w| w.area.unwrap_or(f64::NAN))
        .collect();
    results.write_columns(
        &path("walls"),
        &[
            Column::F64("point", &wp, 3),
            Column::F64("normal", &wn, 3),
            Column::F64("stress", &ws, 1),
            Column::F64("force_n", &wf, 1),
            Column::F64("area_m2", &wa, 1),
        ],
    )
}

/// `/removed` (the particles that left through a hole: id, time, mass, radius, where
/// they crossed and their velocity) and `/breaks` (the bonds that failed), replaced
/// whole at each call.
pub(crate) fn write_dem_records(results: &ResultsFile, sys: &DemSystem) -> Result<(), RunError> {
    let r = &sys.removed;
    let ids: Vec<u64> = r.iter().map(|x| x.id).collect();
    let t: Vec<f64> = r.iter().map(|x| x.time).collect();
    let m: Vec<f64> = r.iter().map(|x| x.mass).collect();
    let rad: Vec<f64> = r.iter().map(|x| x.radius).collect();
    let pos: Vec<f64> = r
        .iter()
        .flat_map(|x| [x.position.x, x.position.y, x.position.z])
        .collect();
    let vel: Vec<f64> = r
        .iter()
        .flat_map(|x| [x.velocity.x, x.velocity.y, x.velocity.z])
        .collect();
    results.write_columns(
        "removed",
        &[
            Column::U64("id", &ids),
            Column::F64("time_s", &t, 1),
            Column::F64("mass_kg", &m, 1),
            Column::F64("radius_m", &rad, 1),
            Column::F64("position", &pos, 3),
            Column::F64("velocity", &vel, 3),
        ],
    )?;
    write_breaks(results, "breaks", &sys.breaks)
}

/// A broken-bond log as the group `name`: `{i, j, time_s, position (n, 3), shear (u8:
/// 1 shear, 0 tension), normal_force, shear_force}`, replaced whole.
pub(crate) fn write_breaks(
    results: &ResultsFile,
    name: &str,
    b: &[dem::BreakRecord],
) -> Result<(), RunError> {
    let (bi, bj): (Vec<u64>, Vec<u64>) = b.iter().map(|x| (x.i, x.j)).unzip();
    let bt: Vec<f64> = b.iter().map(|x| x.time).collect();
    let bp: Vec<f64> = b
        .iter()
        .flat_map(|x| [x.position.x, x.position.y, x.position.z])
        .collect();
    let bm: Vec<u8> = b
        .iter()
        .map(|x| u8::from(x.mode == dem::BreakMode::Shear))
        .collect();
    let bn: Vec<f64> = b.iter().map(|x| x.normal_force).collect();
    let bs: Vec<f64> = b.iter().map(|x| x.shear_force).collect();
    results.write_columns(
        name,
        &[
            Column::U64("i", &bi),
            Column::U64("j", &bj),
            Column::F64("time_s", &bt, 1),
            Column::F64("position", &bp, 3),
            Column::U8("shear", &bm),
            Column::F64("normal_force", &bn, 1),
            Column::F64("shear_force", &bs, 1),
        ],
    )
}
