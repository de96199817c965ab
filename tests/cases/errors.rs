//! Bad case files are refused before anything runs, naming the key, its line and the fix.

use lbdem::Case;

use crate::error_of;

const GOOD: &str = r#"kind = "channel"

[lattice]
dx = 1.0e-4
tau = 0.8

[channel]
width = 1.6e-3
acceleration = 1.0e-4
"#;

#[test]
fn the_reference_case_is_accepted() {
    Case::parse(GOOD, None).unwrap();
}

#[test]
fn tau_of_one_half_is_refused_with_key_line_and_reason() {
    let e = error_of(&GOOD.replace("tau = 0.8", "tau = 0.5"));
    assert!(
        e.contains(
            "<case>:5: lattice.tau = 0.5: must be > 0.5 (viscosity ν = c_s²(τ − ½) would be zero"
        ),
        "{e}"
    );
}

#[test]
fn unknown_keys_and_wrong_types_name_the_line() {
    let e = error_of(&GOOD.replace("tau = 0.8", "tau = 0.8\ntua = 1.0"));
    assert!(
        e.contains("unknown field `tua`") && e.contains("line 6"),
        "{e}"
    );
    let e = error_of(&GOOD.replace("tau = 0.8", "tau = \"fast\""));
    assert!(e.contains("line 5") && e.contains("tau"), "{e}");
}

#[test]
fn kind_must_be_known() {
    let e = error_of(&GOOD.replace("kind = \"channel\"", "kind = \"chanel\""));
    assert!(
        e.contains(
            "kind = \"chanel\": must be one of \"channel\", \"dem\", \"fixed_sphere_drag\", \"packing\", \"permeability\", \"relative_permeability\", \"sand_production\", \"settling_sphere\""
        ),
        "{e}"
    );
    let e = error_of(&GOOD.replace("kind = \"channel\"\n", ""));
    assert!(e.contains("kind = (missing)"), "{e}");
}

#[test]
fn a_force_beyond_the_mach_limit_is_refused_with_the_factor() {
    let e = error_of(&GOOD.replace("acceleration = 1.0e-4", "acceleration = 100.0"));
    assert!(
        e.contains("channel.acceleration = 100")
            && e.contains("Mach")
            && e.contains("reduce it by at least"),
        "{e}"
    );
}

#[test]
fn sizes_must_be_positive_whole_cells() {
    let e = error_of(&GOOD.replace("width = 1.6e-3", "width = -1.0"));
    assert!(
        e.contains("channel.width = -1: must be a positive size in m"),
        "{e}"
    );
    let e = error_of(&GOOD.replace("width = 1.6e-3", "width = 1.65e-3"));
    assert!(
        e.contains("channel.width") && e.contains("whole number of cells"),
        "{e}"
    );
    let e = error_of(&GOOD.replace("dx = 1.0e-4", "dx = 0.0"));
    assert!(e.contains("lattice.dx = 0"), "{e}");
}

#[test]
fn a_structure_that_leaves_no_fluid_is_refused() {
    let text = r#"kind = "permeability"
[lattice]
dx = 1.0e-5
[structure]
type = "sc_array"
cell_size = 1.6e-4
radius = 1.5e-4
"#;
    let e = error_of(text);
    assert!(
        e.contains("structure.radius") && e.contains("no fluid node"),
        "{e}"
    );
    let e = error_of(&text.replace("radius = 1.5e-4", "radius = 1.0e-4\nfile = \"x.csv\""));
    assert!(
        e.contains("structure.file") && e.contains("only applies"),
        "{e}"
    );
    let e = error_of(
        &text
            .replace("type = \"sc_array\"", "type = \"spheres\"")
            .replace(
                "cell_size = 1.6e-4\nradius = 1.5e-4\n",
                "file = \"missing.csv\"\nbox_max = [1e-4, 1e-4, 1e-4]\n",
            ),
    );
    assert!(
        e.contains("structure.file") && e.contains("cannot read"),
        "{e}"
    );
}

const SETTLING: &str = r#"kind = "settling_sphere"

[fluid]
kinematic_viscosity = 1e-4

[lattice]
dx = 1e-4
tau = 1.0

[domain]
size = [4e-3, 1.6e-2, 1.6e-2]

[sphere]
diameter = 1e-3

[material]
density = 3426.0
"#;

#[test]
fn settling_cases_refuse_fast_coarse_or_misplaced_spheres() {
    Case::parse(SETTLING, None).unwrap();
    // A heavy sphere at a large τ outruns the lattice Mach limit.
    let e = error_of(
        &SETTLING
            .replace("density = 3426.0", "density = 30000.0")
            .replace("tau = 1.0", "tau = 3.0"),
    );
    assert!(
        e.contains("lattice.tau = 3") && e.contains("lower lattice.tau"),
        "{e}"
    );
    // Fewer than 3 cells per diameter.
    let e = error_of(&SETTLING.replace("diameter = 1e-3", "diameter = 2e-4"));
    assert!(
        e.contains("sphere.diameter") && e.contains("at least 3"),
        "{e}"
    );
    // A closed box needs a start position, inside the walls.
    let boxed = SETTLING.replace(
        "size = [4e-3, 1.6e-2, 1.6e-2]",
        "size = [4e-3, 4e-3, 4e-3]\nwalls = \"box\"",
    );
    let e = error_of(&boxed);
    assert!(
        e.contains("sphere.position") && e.contains("start position"),
        "{e}"
    );
    let e = error_of(&boxed.replace(
        "diameter = 1e-3",
        "diameter = 1e-3\nposition = [2e-3, 2e-3, 3.8e-3]",
    ));
    assert!(
        e.contains("sphere.position") && e.contains("inside the walls"),
        "{e}"
    );
    // Sub-steps that make the DEM step unstable.
    let e = error_of(&SETTLING.replace("[material]", "[coupling]\nsubsteps = 1\n\n[material]"));
    assert!(
        e.contains("coupling.substeps = 1") && e.contains("Rayleigh"),
        "{e}"
    );
    // Unknown weighting names the allowed ones.
    let e = error_of(&SETTLING.replace(
        "[material]",
        "[coupling]\nweighting = \"fancy\"\n\n[material]",
    ));
    assert!(
        e.contains("noble_torczynski") && e.contains("solid_fraction"),
        "{e}"
    );
}

#[test]
fn fixed_sphere_cases_need_a_driving_and_a_sphere_that_fits() {
    let good = "kind = \"fixed_sphere_drag\"\n[lattice]\ndx = 1e-4\n[domain]\nsize = 3.2e-3\n[sphere]\ndiameter = 1.6e-3\n[flow]\nacceleration = 1e-4\n";
    Case::parse(good, None).unwrap();
    let e = error_of(&good.replace("acceleration = 1e-4", "acceleration = 0.0"));
    assert!(
        e.contains("flow.acceleration") && e.contains("nothing drives the flow"),
        "{e}"
    );
    let e = error_of(&good.replace("diameter = 1.6e-3", "diameter = 4e-3"));
    assert!(
        e.contains("sphere.diameter") && e.contains("smaller than the cube"),
        "{e}"
    );
    let e = error_of(&good.replace("acceleration = 1e-4", "acceleration = 10.0"));
    assert!(e.contains("flow.acceleration") && e.contains("Mach"), "{e}");
}

/// docs/errors.md's table of case-file errors is what the program says: each row's
/// change, made in its example, is refused with every excerpt the row quotes.
#[test]
fn docs_errors_table_is_true() {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
    let doc = std::fs::read_to_string(root.join("docs/errors.md")).unwrap();
    let section = doc
        .split("## Case files")
        .nth(1)
        .unwrap()
        .split("\n## ")
        .next()
        .unwrap();
    // The backticked spans of a cell.
    let quoted = |cell: &str| -> Vec<String> {
        cell.split('`')
            .enumerate()
            .filter(|(i, _)| i % 2 == 1)
            .map(|(_, s)| s.to_string())
            .collect()
    };
    let mut rows = 0;
    for line in section
        .lines()
        .filter(|l| l.starts_with("| ") && !l.starts_with("| input"))
    {
        let cells: Vec<&str> = line.split(" | ").collect();
        assert_eq!(cells.len(), 4, "{line}");
        let example = &quoted(cells[1])[0];
        let change = quoted(cells[2]);
        let (old, new) = match change.as_slice() {
            // A key the example does not set: a line added after the quoted one.
            [old, added] if cells[2].contains("(line added after)") => {
                (old.clone(), format!("{old}\n{added}"))
            }
            [old, new] => (old.clone(), new.clone()),
            [old] if cells[2].contains("(deleted)") => (old.clone(), String::new()),
            _ => panic!("{line}"),
        };
        let path = root.join("examples").join(example);
        let text = std::fs::read_to_string(&path).unwrap();
        // The last occurrence (comments above may quote the key).
        let at = text
            .rfind(&old)
            .unwrap_or_else(|| panic!("{example} lacks {old}"));
        let changed = format!("{}{new}{}", &text[..at], &text[at + old.len()..]);
        let e = match Case::parse(&changed, Some(&path)) {
            Ok(_) => panic!("{example}: {old} → {new} was accepted"),
            Err(e) => e.to_string(),
        };
        for excerpt in quoted(cells[3].trim_end_matches(" |").trim_end_matches('|')) {
            assert!(
                e.contains(&excerpt),
                "{example}: {old} → {new}:\n{e}\nlacks: {excerpt}"
            );
        }
        rows += 1;
    }
    assert!(rows >= 20, "{rows} rows");
}

/// A `[snapshots]` key a kind does not read is refused, naming it and what it reads.
#[test]
fn snapshot_keys_a_kind_does_not_read_are_refused() {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
    let packing = std::fs::read_to_string(root.join("examples/packing_small.toml")).unwrap();
    let e = error_of(&format!("{packing}\n[snapshots]\ninterval = 0.01\n"));
    assert!(
        e.contains("snapshots.interval") && e.contains("reads snapshots.paraview only"),
        "{e}"
    );
    let ok = format!("{packing}\n[snapshots]\nparaview = false\n");
    Case::parse(&ok, None).unwrap();
}
