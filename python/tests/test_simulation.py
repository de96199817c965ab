"""lbdem.Simulation: stepping a case from Python, the arrays it gives, and the
network of a real packing against networkx."""

import os
import signal
import subprocess
import time
import warnings

import h5py
import networkx as nx
import numpy as np
import pytest

import lbdem
from conftest import SETTLING

PACKING = """kind = "packing"
[sample]
count = 150
radius_min = 4.5e-4
radius_max = 5.5e-4
box = [8.0e-3, 8.0e-3, 8.0e-3]
seed = 11
[compaction]
stress = 1.0e5
[bonds]
tensile_strength = 1.0e6
"""


def _cli(lbdem_binary, case, out):
    path = out.with_suffix(".toml")
    path.write_text(case.to_toml())
    subprocess.run([str(lbdem_binary), "run", str(path), "--out", str(out), "--threads", "2"],
                   check=True, capture_output=True)
    return h5py.File(out / "results.h5", "r", locking=False)


def test_step_reaches_the_state_of_the_cli(tmp_path, lbdem_binary):
    case = lbdem.Case.from_dict(SETTLING)
    sim = lbdem.Simulation(case, threads=1)
    assert sim.steps == 0 and sim.time == 0.0
    sim.step(30).step(50)
    assert sim.steps == 80
    assert sim.time == pytest.approx(80 * sim.units["dt_s"], rel=1e-12)
    with _cli(lbdem_binary, case, tmp_path / "cli") as f:
        assert np.array_equal(f["fluid/velocity"][...], sim.fluid.velocity)
        assert np.array_equal(f["fluid/solid_fraction"][...], sim.fluid.solid_fraction)
        assert np.array_equal(f["particles/position"][...], sim.particles.position)
        assert np.array_equal(f["particles/velocity"][...], sim.particles.velocity)
    # A DEM case: spheres falling through an outlet, some removed on the way.
    dem = lbdem.Case.from_toml(lbdem_binary.parents[2] / "examples" / "dem_outlet.toml")
    steps = int(round(dem.check()["steps"]["lattice"]))
    sim = lbdem.Simulation(dem)
    sim.step(steps)
    with _cli(lbdem_binary, dem, tmp_path / "dem") as f:
        assert np.array_equal(f["particles/id"][...], sim.particles.id)
        assert np.array_equal(f["particles/position"][...], sim.particles.position)
        assert np.array_equal(f["contacts/normal_force"][...], sim.contacts.normal_force)
    assert len(sim.particles.id) < 60


def test_arrays_have_the_documented_shapes_dtypes_and_units():
    sim = lbdem.Simulation(SETTLING).step(40)
    nx_, ny, nz = 26, 48, 48  # 24 fluid cells across the gap and its two wall layers
    f = sim.fluid
    assert f.velocity.shape == (nx_, ny, nz, 3) and f.velocity.dtype == np.float64
    assert f.density.shape == (nx_, ny, nz) and f.solid_fraction.shape == (nx_, ny, nz)
    assert f.solid.dtype == np.uint8 and f.solid[0].all() and not f.solid[1:-1].any()
    # SI: density near the fluid's 1000 kg/m³, one sphere of 6 cells covered.
    assert abs(np.mean(f.density[1:-1]) - 1000.0) < 1.0
    covered = f.solid_fraction.sum() * 1e-4 ** 3
    assert covered == pytest.approx(np.pi / 6 * 6e-4 ** 3, rel=0.02)
    p = sim.particles
    for name, shape, dtype in [("id", (1,), np.uint64), ("position", (1, 3), np.float64),
                               ("velocity", (1, 3), np.float64), ("angular_velocity", (1, 3), np.float64),
                               ("radius", (1,), np.float64), ("mass", (1,), np.float64),
                               ("force", (1, 3), np.float64), ("hydrodynamic_force", (1, 3), np.float64),
                               ("fixed", (1,), np.bool_)]:
        assert p[name].shape == shape and p[name].dtype == dtype, name
    assert p.radius[0] == pytest.approx(3e-4)
    assert p.mass[0] == pytest.approx(3000.0 * np.pi / 6 * 6e-4 ** 3, rel=1e-12)
    assert p.velocity[0, 2] < 0 < p.hydrodynamic_force[0, 2]  # falls, drag upward
    with pytest.raises(ValueError):
        p.position[0, 0] = 1.0  # read-only copies
    c = sim.contacts
    assert c.i.dtype == np.uint64 and c.normal_force.dtype == np.float64 and c.bonded.dtype == np.bool_
    assert lbdem.Simulation({"kind": "channel", "lattice": {"dx": 1e-4, "tau": 0.8},
                             "channel": {"width": 1.6e-3, "acceleration": 1e-4}}).particles is None


def test_network_of_a_real_packing_equals_networkx():
    sim = lbdem.Simulation(lbdem.Case.from_str(PACKING), threads=2)
    b = sim.bonds
    assert len(b.i) > 100 and b.intact.all() and (b.max_tension > 0).all()
    m = sim.network_metrics()
    g = sim.to_networkx()
    assert g.number_of_nodes() == 150 == m["nodes"]
    assert m["edges"] == g.number_of_edges() == len(sim.contacts.i)
    assert m["mean_degree"] == pytest.approx(2 * g.number_of_edges() / g.number_of_nodes(), rel=1e-12)
    assert m["average_clustering"] == pytest.approx(nx.average_clustering(g), rel=1e-9)
    lcc = g.subgraph(max(nx.connected_components(g), key=len))
    assert m["mean_shortest_path_lcc"] == pytest.approx(nx.average_shortest_path_length(lcc), rel=1e-9)
    x0, before = sim.particles.position.copy(), sim.steps  # the compaction's steps
    sim.step(50)
    assert sim.steps == before + 50 and np.isfinite(sim.particles.position).all()
    assert np.abs(sim.particles.position - x0).max() < 1e-4  # a compacted packing stays put


def test_an_exported_state_continues_bit_for_bit_in_a_fresh_simulation():
    whole = lbdem.Simulation(SETTLING, threads=2).step(20)
    state = whole.export_state()
    resumed = lbdem.Simulation(SETTLING, threads=1).import_state(state)
    assert resumed.steps == 20
    whole.step(20)
    resumed.step(20)
    assert np.array_equal(whole.particles.position, resumed.particles.position)
    assert np.array_equal(whole.fluid.velocity, resumed.fluid.velocity)
    channel = lbdem.Simulation({"kind": "channel", "lattice": {"dx": 1e-4, "tau": 0.8},
                                "channel": {"width": 1.6e-3, "acceleration": 1e-4}})
    with pytest.raises(lbdem.StateError, match="a fluid"):
        resumed.import_state(channel.export_state())


def test_bad_input_raises():
    with pytest.raises(lbdem.CaseError, match="sphere.diameter"):
        lbdem.Simulation({**SETTLING, "sphere": {"diameter": -1.0}})
    with pytest.raises(lbdem.CaseError, match="non-negative"):
        lbdem.Simulation(SETTLING).step(-1)


def _interrupter(first=0.5, every=5.0, limit=60.0):
    """Interrupts the main thread (as Ctrl-C does) after `first` s, then every `every` s
    until the returned event is set, for at most `limit` s; returns the event and the
    count of interrupts sent. If the interrupts do not reach the step, the test fails
    after `limit` s instead of waiting for the whole 10⁷ steps."""
    import _thread
    import threading

    done, sent = threading.Event(), [0]

    def run():
        wait = first
        while not done.wait(wait) and (sent[0] == 0 or first + every * sent[0] <= limit):
            sent[0] += 1
            _thread.interrupt_main()
            wait = every

    threading.Thread(target=run, daemon=True).start()
    return done, sent


def _stops_on_ctrl_c(what, action):
    """`action()` raises KeyboardInterrupt within a second of an interrupt (the
    calling thread looks every 20 ms)."""
    done, sent = _interrupter()
    t0 = time.monotonic()
    with pytest.raises(KeyboardInterrupt):
        action()
    done.set()
    elapsed = time.monotonic() - t0
    assert elapsed < 1.5 + 5.0 * (sent[0] - 1), (what, elapsed, sent[0])
    if sent[0] > 1:
        warnings.warn(f"{what}: stopped only after {sent[0]} interrupts")


def test_ctrl_c_stops_a_long_step_and_a_large_packing():
    # A process started with SIGINT ignored (a background job of a non-interactive
    # shell, as CI may start it) keeps it ignored, and then Python has no handler for
    # `interrupt_main` to trip: the 10⁷ steps would run to the end. Ctrl-C in a normal
    # session reaches Python's default handler; install it for the test.
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        sim = lbdem.Simulation(SETTLING, threads=1)
        _stops_on_ctrl_c("a long step", lambda: sim.step(10**7))
        steps = sim.steps
        assert 0 < steps < 10**7
        sim.step(1)  # still usable
        assert sim.steps == steps + 1
        # Building a large packing is abandoned too.
        big = PACKING.replace("count = 150", "count = 20000").replace("8.0e-3", "4.0e-2")
        _stops_on_ctrl_c("a large packing", lambda: lbdem.Simulation(lbdem.Case.from_str(big)))
    finally:
        signal.signal(signal.SIGINT, previous)


SAND = """kind = "sand_production"
[domain]
length = 0.008
width = 0.005
sample_length = 0.004
outlet_diameter = 0.003
[bonds]
tensile_strength = 5e5
[injection]
rate = 1.25e-7
[lattice]
dx = 2.5e-4
[run]
duration = 0.002
output_interval = 0.0004
"""


def test_sand_production_runs_steps_and_plots(tmp_path):
    import lbdem.plot

    case = lbdem.Case.from_str(SAND)
    sim = lbdem.Simulation(case, threads=2)
    m0 = sim.particles.mass.sum()
    sim.step(5)
    log = sim.produced
    assert log["position"].shape == (len(log["id"]), 3)
    assert abs(m0 - sim.particles.mass.sum() - sim.produced_mass) <= 1e-12 * m0
    # The grains let go of by the coupling in the last step, by id: each is a grain
    # still in the sample or one produced.
    known = set(sim.particles.id) | set(log["id"])
    assert sim.released.dtype == np.uint64 and set(sim.released) <= known
    res = lbdem.run(case, out=str(tmp_path / "sand"))
    ts = res.timeseries(as_frame=False)
    assert ts["produced_mass_kg"][-1] == res.summary["produced_mass_kg"]
    # The grains the coupling let go of over the hole (outlet.fast_grains), as counted.
    assert ts["released_count"][-1] == res.summary["released_count"]
    # The run's drawdown: the mean pressure drop of the rows after t = 0, and against
    # the cement.
    dp = ts["pressure_drop_pa"][ts["time_s"] > 0]
    assert res.summary["mean_pressure_drop_pa"] == pytest.approx(dp.mean(), rel=1e-12)
    assert res.summary["drawdown_to_strength"] == pytest.approx(
        dp.mean() / res.summary["tensile_strength_pa"], rel=1e-12)
    assert set(res.produced()) >= {"id", "time_s", "mass_kg", "radius_m", "position", "velocity"}
    # The logs are on the injection's clock, the time series'.
    end = res.summary["simulated_time_s"] * (1 + 1e-9)
    for log in (res.produced(), res.breaks()):
        assert np.all((log["time_s"] > 0) & (log["time_s"] <= end))
    assert np.all(sim.produced["time_s"] <= sim.time * (1 + 1e-9))
    # The onsets of sanding and of bond failure are the logs' first entries.
    for key, log in (("first_produced_time_s", res.produced()), ("first_break_time_s", res.breaks())):
        assert res.summary[key] == (log["time_s"][0] if len(log["time_s"]) else None), key
    # The broken-bond logs of the injection and of the preparation, as the summary counts.
    assert len(res.breaks()["i"]) == res.summary["broken_bonds"]
    prep = res.preparation_breaks()
    assert len(prep["i"]) == res.summary["preparation_broken_bonds"] > 0
    assert set(prep) == set(res.breaks())
    # The network and the sample's permeability at the snapshots, on their own times.
    net = res.network(as_frame=False)
    snaps = res.snapshots()
    assert len(net["network_time_s"]) == len(snaps) == res.summary["snapshots"]
    assert np.all(net["network_mean_degree"] > 2)
    st = res.structure_permeability(as_frame=False)
    assert st["structure_permeability_ratio"][0] == 1.0
    assert st["structure_permeability_m2"][-1] == res.summary["structure_permeability_final_m2"]
    snap = res.snapshot(-1)
    assert set(snap) >= {"particles", "contacts", "bonds", "walls", "fragments", "network", "fluid"}
    hist = snap["network"]["degree_histogram"]
    assert hist.sum() == len(snap["particles"]["id"])
    assert snap["fragments"]["mass_kg"].sum() == pytest.approx(snap["particles"]["mass"].sum(), rel=1e-12)
    figs = [(lbdem.plot.produced_sand([res, res], labels=["a", "b"]), "p.png"),
            (lbdem.plot.sample_evolution(res), "s.png"),
            (lbdem.plot.network_evolution(res), "n.png"),
            (lbdem.plot.degree_distribution(res, [0, -1]), "d.png"),
            (lbdem.plot.force_chains(res, -1), "f.png")]
    for fig, name in figs:
        fig.savefig(tmp_path / name)
        assert (tmp_path / name).stat().st_size > 1000, name
    # networkx: the normal force is the edge weight.
    g = lbdem.to_networkx(snap["contacts"])
    c = snap["contacts"]
    assert g[int(c["i"][0])][int(c["j"][0])]["weight"] == c["normal_force"][0]
    assert sim.to_networkx().number_of_edges() > 0
    _check_paraview(res, snaps, snap)


def _check_paraview(res, snaps, snap):
    """The ParaView files read back by VTK's own readers, with the documented arrays,
    counts and times."""
    import xml.etree.ElementTree as ET

    from vtkmodules.util.numpy_support import vtk_to_numpy
    from vtkmodules.vtkIOXML import vtkXMLImageDataReader, vtkXMLPolyDataReader

    times = [res.snapshot(k)["time_s"] for k in range(len(snaps))]
    for collection, arrays in [("particles", ["radius", "id", "velocity", "angular_velocity", "force", "bonds", "fragment"]),
                               ("contacts", ["normal_force", "tangential_force", "strong", "bonded"]),
                               ("bonds", ["normal_force", "shear_force", "load"]),
                               ("fluid", ["velocity", "density", "wall", "solid_fraction"])]:
        pvd = res.paraview(collection)
        frames = [(float(d.get("timestep")), d.get("file")) for d in ET.parse(pvd).getroot().iter("DataSet")]
        if collection == "fluid":
            assert 1 <= len(frames) < len(snaps)
        else:
            assert [t for t, _ in frames] == pytest.approx(times, rel=1e-15)
        last = os.path.join(os.path.dirname(pvd), frames[-1][1])
        reader = vtkXMLImageDataReader() if collection == "fluid" else vtkXMLPolyDataReader()
        reader.SetFileName(last)
        reader.Update()
        data = reader.GetOutput()
        fields = data.GetPointData() if collection in ("particles", "fluid") else data.GetCellData()
        for a in arrays:
            assert fields.GetArray(a) is not None, f"{collection}: {a}"
        p = snap["particles"]
        if collection == "particles":
            assert data.GetNumberOfPoints() == data.GetNumberOfVerts() == len(p["id"])
            assert np.array_equal(vtk_to_numpy(fields.GetArray("id")), p["id"].astype(np.int64))
            assert np.array_equal(vtk_to_numpy(fields.GetArray("radius")), p["radius"])
            assert np.array_equal(vtk_to_numpy(data.GetPoints().GetData()), p["position"])
        elif collection == "contacts":
            c = snap["contacts"]
            assert data.GetNumberOfLines() == len(c["i"])
            assert np.array_equal(vtk_to_numpy(fields.GetArray("normal_force")), c["normal_force"])
            strong = vtk_to_numpy(fields.GetArray("strong"))
            assert 0 < strong.sum() < len(strong)
        elif collection == "bonds":
            b, present = snap["bonds"], set(p["id"].tolist())
            live = [k for k in range(len(b["i"]))
                    if b["intact"][k] and int(b["i"][k]) in present and int(b["j"][k]) in present]
            assert data.GetNumberOfLines() == len(live)
        else:
            dims = res.snapshot(-1)["fluid"]["density"].shape
            assert data.GetDimensions() == dims
            rho = vtk_to_numpy(fields.GetArray("density")).reshape(dims[::-1]).transpose()
            assert np.allclose(rho, res.snapshot(-1)["fluid"]["density"], rtol=1e-6)


def test_the_mapping_grid_of_the_sand_case():
    # coupling.map_grid: refused outside [0, 0.1] naming the key; the exact mapping (0)
    # and the default grid give the same produced sand and nearly the same sample.
    with pytest.raises(lbdem.CaseError, match=r"coupling\.map_grid = 0\.5"):
        lbdem.Case.from_str(SAND + "[coupling]\nmap_grid = 0.5\n")
    sims = [lbdem.Simulation(lbdem.Case.from_str(SAND + extra), threads=2)
            for extra in ("", "[coupling]\nmap_grid = 0.0\n")]
    for sim in sims:
        sim.step(10)
    a, b = (s.particles for s in sims)
    assert sims[0].produced_mass == sims[1].produced_mass
    assert np.array_equal(a.id, b.id)
    assert np.abs(a.position - b.position).max() < 1e-3 * a.radius.min()
