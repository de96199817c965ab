"""The Python API: cases, runs, results, network metrics, errors and plots."""

import pathlib
import subprocess

import h5py
import networkx as nx
import numpy as np
import pytest

import lbdem
from conftest import SETTLING

SMALL = """kind = "permeability"

[lattice]
dx = 1.0e-5
tau = 1.0

[structure]
type = "sc_array"
cell_size = 1.6e-4
solid_fraction = 0.125

[run]
max_steps = 300
check_interval = 50
"""


def test_case_from_toml_check_and_text(root):
    path = root / "examples" / "permeability_sc_array.toml"
    case = lbdem.Case.from_toml(path)
    assert case.kind == "permeability"
    d = case.check()
    assert d["time step Δt"]["unit"] == "s" and d["time step Δt"]["si"] > 0
    assert d["relaxation time τ"]["lattice"] > 0.5
    assert case.to_toml() == path.read_text()
    assert set(lbdem.KINDS) >= {"permeability", "settling_sphere", "fixed_sphere_drag"}


def test_case_from_dict_round_trips():
    d = {
        "kind": "channel",
        "lattice": {"dx": 1e-4, "tau": np.float64(0.8)},
        "channel": {"width": 1.6e-3, "acceleration": 1e-4},
    }
    case = lbdem.Case.from_dict(d)
    assert case.kind == "channel"
    again = lbdem.Case.from_str(case.to_toml())
    assert again.check() == case.check()


def test_a_limited_case_says_what_it_runs(tmp_path):
    case = lbdem.Case.from_str(SMALL)
    short = case.limited(100)
    assert "max_steps = 100" in short.to_toml() and "max_steps = 300" in case.to_toml()
    assert "check_interval = 50" in short.to_toml()
    res = lbdem.run(short, tmp_path / "short", progress=False)
    assert res.summary["steps"] == 100
    assert (tmp_path / "short" / "case.toml").read_text() == short.to_toml()
    with h5py.File(tmp_path / "short" / "results.h5") as f:
        assert f.attrs["case_toml"] == short.to_toml()


def test_bad_input_raises_case_error_naming_the_key():
    d = {"kind": "channel", "lattice": {"dx": 1e-4, "tau": 0.5}, "channel": {"width": 1.6e-3, "acceleration": 1e-4}}
    with pytest.raises(lbdem.CaseError, match=r"lattice\.tau = 0\.5"):
        lbdem.Case.from_dict(d)
    with pytest.raises(lbdem.LbdemError, match="must be one of"):
        lbdem.Case.from_dict({"kind": "nope"})
    with pytest.raises(lbdem.CaseError, match="unknown field") as file_error:
        lbdem.Case.from_str(SMALL.replace("tau = 1.0", "tau = 1.0\ntaux = 2"))
    # A file's error names the dotted key and its line; a dict's, the key and no line.
    assert "key 'lattice.taux'" in str(file_error.value) and "line 6" in str(file_error.value)
    with pytest.raises(lbdem.CaseError, match=r"key 'lattice\.tua'") as dict_error:
        lbdem.Case.from_dict({**d, "lattice": {"dx": 1e-4, "tua": 0.8}})
    assert "line" not in str(dict_error.value) and "column" not in str(dict_error.value)
    with pytest.raises(lbdem.CaseError) as dict_invalid:
        lbdem.Case.from_dict(d)
    assert str(dict_invalid.value).startswith("<case from dict>: lattice.tau = 0.5")
    with pytest.raises(lbdem.CaseError):
        lbdem.Case.from_toml("/does/not/exist.toml")
    # A lattice that would not fit in memory is refused before anything is allocated.
    with pytest.raises(lbdem.CaseError, match=r"lattice\.dx = .*would not fit|lattice\.dx = .*needs an estimated"):
        lbdem.Case.from_str(SMALL.replace("dx = 1.0e-5", "dx = 1.0e-9"))


def test_run_results_shapes_units_and_the_cli_agree(tmp_path, lbdem_binary):
    case = lbdem.Case.from_str(SMALL)
    res = lbdem.run(case, tmp_path / "py", threads=2, progress=False)
    s = res.summary
    assert s["kind"] == "permeability" and s["steps"] == 300
    assert s["permeability_m2"] > 0
    ts = res.timeseries(as_frame=False)
    assert ts["time_s"].dtype == np.float64 and len(ts["time_s"]) == len(ts["permeability_m2"])
    fluid = res.fluid()
    n = 16
    assert fluid["velocity"].shape == (n, n, n, 3) and fluid["velocity"].dtype == np.float64
    assert fluid["density"].shape == (n, n, n)
    assert fluid["solid"].dtype == np.uint8
    assert abs(res.units["dx_m"] - 1e-5) < 1e-18
    assert res.case.kind == "permeability"
    # The same case through the CLI gives the same fields, bit for bit.
    (tmp_path / "case.toml").write_text(SMALL)
    subprocess.run([str(lbdem_binary), "run", str(tmp_path / "case.toml"), "--out", str(tmp_path / "cli"), "--threads", "1"],
                   check=True, capture_output=True)
    with h5py.File(tmp_path / "cli" / "results.h5", "r", locking=False) as f:
        assert np.array_equal(f["fluid/velocity"][...], fluid["velocity"])
    # An existing folder is refused.
    with pytest.raises(lbdem.SolverError, match="exists"):
        lbdem.run(case, tmp_path / "py", progress=False)
    # One class per error variant, not by message.
    with pytest.raises(lbdem.OutputExistsError):
        lbdem.run(case, tmp_path / "py", progress=False)
    assert issubclass(lbdem.OutputExistsError, lbdem.OutputError)
    assert issubclass(lbdem.UnstableError, lbdem.SolverError)


def _geometric_graph(n=400, radius=0.09, seed=3):
    rng = np.random.default_rng(seed)
    x = rng.random((n, 3))
    d = np.linalg.norm(x[:, None, :] - x[None, :, :], axis=2)
    i, j = np.nonzero(np.triu(d < radius, 1))
    f = rng.random(len(i)) + 0.1
    return i.astype(np.uint64), j.astype(np.uint64), f


def test_network_metrics_equal_networkx():
    i, j, f = _geometric_graph()
    m = lbdem.network_metrics({"i": i, "j": j, "normal_force": f})
    g = lbdem.to_networkx({"i": i, "j": j, "normal_force": f})
    assert m["edges"] == g.number_of_edges()
    assert m["mean_degree"] == pytest.approx(2 * g.number_of_edges() / g.number_of_nodes(), rel=1e-12)
    assert m["average_clustering"] == pytest.approx(nx.average_clustering(g), rel=1e-9)
    lcc = g.subgraph(max(nx.connected_components(g), key=len))
    assert m["mean_shortest_path_lcc"] == pytest.approx(nx.average_shortest_path_length(lcc), rel=1e-9)
    assert g.edges[int(i[0]), int(j[0])]["normal_force"] == pytest.approx(f[0])


def test_permeability_from_an_array_matches_the_sc_array_kind(tmp_path):
    # One sphere in a periodic cell: the free function against the sc_array kind.
    cell, r = 1.6e-4, 1.6e-4 * (3 * 0.125 / (4 * np.pi)) ** (1 / 3)
    spheres = np.array([[cell / 2, cell / 2, cell / 2, r]])
    run = {"max_steps": 300, "check_interval": 50}
    s = lbdem.permeability(spheres, box_max=[cell] * 3, dx=1e-5, run=run)
    ref = lbdem.run(lbdem.Case.from_str(SMALL.replace("solid_fraction = 0.125", f"radius = {r!r}")),
                    tmp_path / "ref", progress=False).summary
    assert s["permeability_m2"] == pytest.approx(ref["permeability_m2"], rel=1e-12)
    with pytest.raises(lbdem.CaseError, match="N, 4"):
        lbdem.permeability(np.zeros((3, 3)), box_max=[cell] * 3, dx=1e-5)


def test_relative_permeability_from_an_array_equals_its_results_and_plots(tmp_path):
    # One sphere in a walled box: the free function, the results' curve group and CSV
    # agree, and Fig. 10b renders.
    import matplotlib

    matplotlib.use("Agg")
    from lbdem import plot

    spheres = np.array([[6e-5, 6e-5, 6e-5, 3.5e-5]])
    out = tmp_path / "rp"
    s = lbdem.relative_permeability(spheres, [0.3, 0.7], dx=1e-5, box_max=[1.2e-4] * 3,
                                    contact_angle=60.0, out=out,
                                    run={"max_steps": 600, "check_interval": 200})
    assert s["kind"] == "relative_permeability" and s["saturations_done"] == 2
    assert s["contact_angle_deg"] == pytest.approx(60.0, abs=1e-9)
    res = lbdem.Results(out)
    c = res.relative_permeability()
    np.testing.assert_array_equal(c["k_rw"], s["k_rw"])
    np.testing.assert_array_equal(c["water_saturation"], s["water_saturation"])
    assert c["absolute_permeability_m2"] == pytest.approx(s["absolute_permeability_m2"], rel=1e-15)
    csv = np.loadtxt(out / "relative_permeability.csv", delimiter=",", skiprows=1)
    np.testing.assert_array_equal(csv[:, 3], s["k_ro"])
    fig = plot.relative_permeability([res, s], labels=["results", "summary"])
    fig.savefig(tmp_path / "fig10b.png")
    assert (tmp_path / "fig10b.png").stat().st_size > 1000
    with pytest.raises(lbdem.CaseError, match="box_max"):
        lbdem.relative_permeability(spheres, [0.5], dx=1e-5)
    with pytest.raises(lbdem.CaseError, match="saturations"):
        lbdem.relative_permeability(spheres, [1.2], dx=1e-5, box_max=[1.2e-4] * 3)


def test_plots_render_to_png(tmp_path):
    import matplotlib

    matplotlib.use("Agg")
    from lbdem import plot

    case = lbdem.Case.from_dict({**SETTLING, "run": {"max_steps": 200, "check_interval": 20}})
    res = lbdem.run(case, tmp_path / "settle", progress=False)
    assert res.summary["steps"] == 200
    ts = res.timeseries(as_frame=False)
    assert ts["velocity_z_m_s"][-1] < 0  # falling
    figs = {
        "history": plot.settling_history([res], ["6 cells"]),
        "fig5b": plot.cumulative_error([
            {"cells_per_diameter": 6, "re": 0.1, "cumulative_error": 3.0},
            {"cells_per_diameter": 6, "re": 1.0, "cumulative_error": 4.0},
        ]),
    }
    i, j, f = _geometric_graph(n=80, radius=0.25)
    figs["degree"] = plot.degree_distribution({"i": i, "j": j})
    pos = np.random.default_rng(0).random((80, 3))
    figs["chains"] = plot.force_chains({"id": np.arange(80), "position": pos}, {"i": i, "j": j, "normal_force": f})
    for name, fig in figs.items():
        out = tmp_path / f"{name}.png"
        fig.savefig(out)
        assert out.stat().st_size > 1000, name


def test_run_reports_progress_to_a_callback(tmp_path):
    # What the notebook bar of lbdem.run shows: (steps done, step budget) as it moves.
    seen = []
    lbdem._lbdem.run(lbdem.Case.from_str(SMALL)._inner, str(tmp_path / "p"), 1, False, False,
                     lambda done, total: seen.append((done, total)))
    assert seen[-1] == (300, 300)
    assert all(total == 300 for _, total in seen)
    assert [d for d, _ in seen] == sorted(d for d, _ in seen)


def test_a_rigid_wall_from_a_dict_gives_the_hertz_impact(tmp_path):
    """Chung & Ooi's test 2 (aluminium alloy) as a dict: the largest force on the rigid
    wall is Hertz's 4/3 E* √R δ_max^{3/2}, δ_max = (15 m v² / (16 E* √R))^{2/5}."""
    rho, young, nu, r, v = 2699.0, 7.0e10, 0.3, 0.1, 0.2
    case = lbdem.Case.from_dict({
        "kind": "dem",
        "material": {"density": rho, "young": young, "poisson": nu, "friction": 0.0, "restitution": 1.0},
        "particles": [{"position": [0.0, 0.0, r], "radius": r, "velocity": [0.0, 0.0, -v]}],
        "walls": [{"point": [0.0, 0.0, 0.0], "normal": [0.0, 0.0, 1.0], "material": "rigid"}],
        "run": {"duration": 9e-4, "dt": 2e-7, "output_interval": 2e-7, "snapshots": False},
    })
    res = lbdem.run(case, tmp_path / "impact", progress=False)
    ts = res.timeseries(as_frame=False)
    m = rho * 4.0 / 3.0 * np.pi * r**3
    e_star = young / (1.0 - nu**2)
    delta = (15.0 * m * v**2 / (16.0 * e_star * np.sqrt(r))) ** 0.4
    force = 4.0 / 3.0 * e_star * np.sqrt(r) * delta**1.5
    assert abs(ts["wall_0_force_n"].max() / force - 1.0) < 0.01
    assert abs(ts["max_overlap_m"].max() / delta - 1.0) < 0.01
    with h5py.File(tmp_path / "impact" / "results.h5") as f:
        assert np.isnan(f["walls/area_m2"][0]) and np.isnan(f["walls/stress"][0])


def test_a_stopped_run_resumes_bit_for_bit(tmp_path, lbdem_binary):
    """SIGTERM a CLI run, resume it from Python: the run that was not stopped, bit for bit;
    a changed case raises ResumeError unless force."""
    import signal
    import time

    text = (SMALL.replace("dx = 1.0e-5", "dx = 4.0e-6").replace("cell_size = 1.6e-4", "cell_size = 2.0e-4")
            .replace("max_steps = 300", "max_steps = 600").replace("check_interval = 50", "check_interval = 20")
            + "tolerance = 1e-30\nforce_lattice = 2e-6\n")
    case = lbdem.Case.from_str(text)
    whole = lbdem.run(case, tmp_path / "whole", threads=2, progress=False)
    (tmp_path / "case.toml").write_text(text)
    out = tmp_path / "stopped"
    p = subprocess.Popen([str(lbdem_binary), "run", str(tmp_path / "case.toml"), "--out", str(out)],
                         stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    t0 = time.time()
    while not (out / "results.h5").exists() and time.time() - t0 < 60:
        time.sleep(0.01)
    time.sleep(0.3)
    p.send_signal(signal.SIGTERM)
    assert p.wait() == 0
    assert (out / "checkpoint.lbdem").exists()
    changed = lbdem.Case.from_str(text.replace("max_steps = 600", "max_steps = 500"))
    with pytest.raises(lbdem.ResumeError, match="run.max_steps: 600 → 500"):
        lbdem.run(changed, out, progress=False, resume=True)
    res = lbdem.run(None, out, threads=1, progress=False, resume=True)
    assert res.summary["steps"] == 600 and 0 < res.summary["resumed_from_step"] < 600
    a, b = whole.timeseries(as_frame=False), res.timeseries(as_frame=False)
    assert a.keys() == b.keys()
    for k in a:
        assert np.array_equal(a[k].view(np.uint64), b[k].view(np.uint64)), k
    assert np.array_equal(whole.fluid()["velocity"], res.fluid()["velocity"])
    with pytest.raises(lbdem.ResumeError, match="no checkpoint"):
        lbdem.run(None, out, progress=False, resume=True)


def test_a_sand_case_starts_from_a_packing_made_from_a_dict(tmp_path):
    packing = {
        "kind": "packing",
        "material": {"density": 2650.0, "young": 1e10, "friction": 0.45},
        "sample": {"count": 110, "radius_min": 4.5e-4, "radius_max": 5.5e-4,
                   "box": [0.012, 0.005, 0.005]},
        "compaction": {"stress": 8e5, "confinement": "axial", "tolerance": 0.02},
    }
    made = lbdem.run(packing, tmp_path / "sample", progress=False)
    assert made.summary["box_y_m"] == 0.005 and made.summary["particle_count"] == 110
    sand = {
        "kind": "sand_production",
        "preparation": {"from": str(tmp_path / "sample" / "results.h5")},
        "domain": {"length": 0.008, "width": 0.005, "outlet_diameter": 0.003},
        "injection": {"rate": 1.25e-7},
        "lattice": {"dx": 2.5e-4},
        "run": {"duration": 0.004},
    }
    d = lbdem.Case.from_dict(sand).check()
    assert d["grains"]["lattice"] == 110
    with pytest.raises(lbdem.CaseError, match="grains"):
        lbdem.Case.from_dict({**sand, "grains": {"count": 50}})


def test_parallel_bonds_from_a_dict(tmp_path):
    sand = {
        "kind": "sand_production",
        "domain": {"length": 0.008, "width": 0.005, "sample_length": 0.004,
                   "outlet_diameter": 0.003},
        "bonds": {"tensile_strength": 5e5, "model": "parallel"},
        "injection": {"rate": 1.25e-7},
        "lattice": {"dx": 2.5e-4},
        "run": {"duration": 0.0005},
        "snapshots": {"permeability_every": 0, "network": False, "paraview": False},
    }
    res = lbdem.run(sand, tmp_path / "sand", progress=False)
    assert res.summary["bond_model"] == "parallel"
    assert res.summary["bond_count"] > 100
    with pytest.raises(lbdem.CaseError, match="bonds.model"):
        lbdem.Case.from_dict({**sand, "bonds": {"tensile_strength": 5e5, "model": "glued"}})


def test_saturations_side_by_side_give_the_same_curves(tmp_path):
    slit = {"kind": "relative_permeability", "lattice": {"dx": 1e-5},
            "structure": {"type": "slit", "height": 1.6e-4},
            "relative_permeability": {"saturations": [0.3, 0.5, 0.7]},
            "run": {"check_interval": 100, "max_steps": 300}}
    one = lbdem.run(slit, tmp_path / "one", progress=False)
    two = lbdem.run(slit, tmp_path / "two", progress=False, jobs=2)
    assert two.summary["k_rw"] == one.summary["k_rw"] and two.summary["k_ro"] == one.summary["k_ro"]
    assert two.summary["steps"] < one.summary["steps"]
    with pytest.raises(ValueError, match="jobs"):
        lbdem.run(slit, tmp_path / "none", progress=False, jobs=0)


def test_a_viscosity_ratio_needs_the_explicit_forcing(tmp_path):
    slit = {"kind": "relative_permeability", "lattice": {"dx": 1e-5},
            "structure": {"type": "slit", "height": 4.0e-4},
            "two_phase": {"tau_oil": 1.6},
            "relative_permeability": {"saturations": [0.3]},
            "run": {"check_interval": 500, "tolerance": 1e-5, "max_steps": 60000}}
    with pytest.raises(lbdem.CaseError, match="two_phase.forcing"):
        lbdem.Case.from_dict(slit).check()
    slit["two_phase"]["forcing"] = "explicit"
    s = lbdem.run(slit, tmp_path / "m", progress=False).summary
    assert s["forcing"] == "explicit" and s["relaxation"] == "mixture"
    assert abs(s["viscosity_ratio"] - 2.2) < 1e-12 and s["converged"] == [True]
    # Layered flow at M = 2.2 (H = 40): the core rides on the films, k_ro above 1.
    sb = 1.0 - s["water_saturation"][0]
    exact = sb**3 + 1.5 * 2.2 * sb * (1.0 - sb * sb)
    assert abs(s["k_ro"][0] - exact) < 0.02 + 0.05 * exact


def test_check_warns_of_b_equal_to_gamma_with_trt_near_a_half():
    sand = {
        "kind": "sand_production",
        "domain": {"length": 0.008, "width": 0.005, "sample_length": 0.004,
                   "outlet_diameter": 0.003},
        "bonds": {"tensile_strength": 5e5},
        "injection": {"rate": 1.25e-7},
        "lattice": {"dx": 2.5e-4},
        "run": {"duration": 0.0005},
    }
    assert lbdem.Case.from_dict(sand).warnings() == []
    gamma = lbdem.Case.from_dict({**sand, "coupling": {"weighting": "solid_fraction"}})
    (w,) = gamma.warnings()
    assert "coupling.weighting" in w and "lattice.magic ≤ 0.1" in w
    fixed = {**sand, "coupling": {"weighting": "solid_fraction"},
             "lattice": {"dx": 2.5e-4, "magic": 0.1}}
    assert lbdem.Case.from_dict(fixed).warnings() == []
