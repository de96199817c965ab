"""lbdem: coupled lattice-Boltzmann / discrete-element simulation of sand production.

A thin layer over the Rust core (no physics in Python): build or read a case, run it
with the GIL released, and read the results (HDF5, with h5py) as numpy arrays.

    import lbdem
    case = lbdem.Case.from_toml("examples/permeability_sc_array.toml")
    print(case.check()["time step Δt"])
    res = lbdem.run(case, out="out/sc")
    print(res.summary["permeability_m2"], res.timeseries()["permeability_m2"][-1])

Errors: :class:`LbdemError`, with :class:`CaseError` (a bad case or parameter; the
message names the key and the fix) and :class:`SolverError` (a failed run), whose
subclasses say why: :class:`UnstableError` (the state left the model's range; the step,
the place and the keys to change), :class:`OutputError` and :class:`OutputExistsError`,
:class:`StateError` (an exported state that does not fit) and :class:`StoppedError`;
:class:`ResumeError` (a run that cannot be resumed from its checkpoint).
"""

from __future__ import annotations

import json
import os
import sys
import tempfile
import warnings as _warnings
from typing import Any, Dict, Mapping, Optional, Sequence, Union

import numpy as np

from . import _lbdem
from ._lbdem import (
    KINDS,
    CaseError,
    LbdemError,
    OutputError,
    OutputExistsError,
    ResumeError,
    SolverError,
    StateError,
    StoppedError,
    UnstableError,
)
from .results import Results

__all__ = [
    "KINDS",
    "Arrays",
    "Case",
    "CaseError",
    "LbdemError",
    "Results",
    "Simulation",
    "SolverError",
    "UnstableError",
    "OutputError",
    "OutputExistsError",
    "StateError",
    "ResumeError",
    "StoppedError",
    "network_metrics",
    "permeability",
    "relative_permeability",
    "run",
    "to_networkx",
]

__version__ = _lbdem.version()

PathLike = Union[str, "os.PathLike[str]"]


class Case:
    """A parsed and validated case (TOML in SI units; docs/cases.md)."""

    def __init__(self, inner: "_lbdem.Case") -> None:
        self._inner = inner

    @classmethod
    def from_toml(cls, path: PathLike) -> "Case":
        """Reads and validates a case file; raises :class:`CaseError`."""
        return cls(_lbdem.Case.from_toml(os.fspath(path)))

    @classmethod
    def from_str(cls, text: str, path: Optional[PathLike] = None) -> "Case":
        """Parses TOML text; `path` anchors relative file names."""
        return cls(_lbdem.Case.from_str(text, None if path is None else os.fspath(path)))

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> "Case":
        """Builds a case from a nested dict with the keys of the TOML file."""
        return cls(_lbdem.Case.from_json(json.dumps(_plain(d))))

    @property
    def kind(self) -> str:
        """The case kind, e.g. ``"permeability"``."""
        return self._inner.kind

    def check(self) -> Dict[str, Dict[str, Any]]:
        """The derived parameters that ``lbdem check`` prints:
        ``{name: {"si": value or None, "unit": str or None, "lattice": value or None}}``."""
        return {
            name: {"si": si, "unit": unit, "lattice": lattice}
            for name, si, unit, lattice in self._inner.derived()
        }

    def warnings(self) -> list:
        """What ``lbdem check`` warns of after its rows: a combination of valid
        settings seen to go unstable, say, each with its fix (a list of str; empty
        for most cases). :func:`run` issues them as :class:`UserWarning`."""
        return list(self._inner.warnings())

    def to_toml(self) -> str:
        """The case file's text."""
        return self._inner.to_toml()

    def limited(self, steps: int) -> "Case":
        """A copy capped at `steps` time steps (e.g. to smoke-test a case)."""
        return Case(self._inner.limited(int(steps)))

    def __repr__(self) -> str:
        return f"lbdem.Case(kind={self.kind!r})"


def _plain(v: Any) -> Any:
    """numpy scalars and arrays to plain Python for JSON."""
    if isinstance(v, Mapping):
        return {str(k): _plain(x) for k, x in v.items()}
    if isinstance(v, np.ndarray):
        return v.tolist()
    if isinstance(v, (list, tuple)):
        return [_plain(x) for x in v]
    if isinstance(v, np.generic):
        return v.item()
    return v


def run(
    case: Union[Case, PathLike, Mapping[str, Any], None],
    out: PathLike,
    threads: Optional[int] = None,
    progress: bool = True,
    force: bool = False,
    resume: bool = False,
    jobs: int = 1,
) -> Results:
    """Runs `case` into the folder `out` (refused if it exists, unless `force`) with
    the GIL released, and returns its :class:`Results`. With `progress`, a progress
    bar is drawn on a terminal (by the Rust core, on stderr) or in a Jupyter notebook
    (tqdm's notebook bar when tqdm is installed, else a text line); with stderr
    piped (a batch job), a progress line on it every 30 s. Ctrl-C stops the
    run cleanly, with the results so far and a checkpoint written, and raises
    ``KeyboardInterrupt``.

    With `resume`, continues the run in `out` from its checkpoint
    (``out/checkpoint.lbdem``), bit for bit as if it had not stopped; `case` may be
    ``None`` (the checkpoint's case) or must be the checkpoint's case, and a changed
    case or a checkpoint of another version raises :class:`ResumeError` unless
    `force`.

    `jobs` runs the saturations of a ``relative_permeability`` case side by side,
    sharing the threads (the curves do not depend on it)."""
    inner = None if case is None else _as_case(case)._inner
    for w in [] if inner is None else inner.warnings():
        _warnings.warn(w, stacklevel=2)
    if inner is None and not resume:
        raise CaseError("a case is needed (or resume=True to continue the run in out)")
    bar = _NotebookBar() if progress and _in_notebook() else None
    try:
        text = _lbdem.run(inner, os.fspath(out), threads, force,
                          progress and bar is None, None if bar is None else bar.update,
                          resume, int(jobs))
    finally:
        if bar is not None:
            bar.close()
    return Results(out, summary=json.loads(text))


def _in_notebook() -> bool:
    return "ipykernel" in sys.modules and not sys.stderr.isatty()


class _NotebookBar:
    """Steps done of the run's budget: tqdm's notebook bar, or a text line."""

    def __init__(self) -> None:
        try:
            from tqdm.auto import tqdm

            self._tqdm = tqdm(total=1, unit="step")
        except ImportError:
            self._tqdm = None

    def update(self, done: int, total: int) -> None:
        if self._tqdm is not None:
            self._tqdm.total = max(total, 1)
            self._tqdm.n = done
            self._tqdm.refresh()
        else:
            frac = done / total if total else 0.0
            n = int(30 * min(frac, 1.0))
            sys.stdout.write(f"\r[{'=' * n}{' ' * (30 - n)}] {done}/{total} steps")
            sys.stdout.flush()

    def close(self) -> None:
        if self._tqdm is not None:
            self._tqdm.close()
        else:
            sys.stdout.write("\n")


class Arrays(dict):
    """A dict of read-only numpy arrays whose keys are also attributes
    (``p.position`` is ``p["position"]``)."""

    def __getattr__(self, name: str) -> np.ndarray:
        try:
            return self[name]
        except KeyError:
            raise AttributeError(name) from None

    def __dir__(self):
        return list(self.keys()) + list(super().__dir__())


def _frozen(d: Optional[Mapping[str, np.ndarray]]) -> Optional[Arrays]:
    if d is None:
        return None
    for a in d.values():
        a.setflags(write=False)
    return Arrays(d)


class Simulation:
    """A case built and ready to step from Python (docs/python.md).

    ``Simulation(case)`` builds the state ``lbdem run`` starts from (a ``packing`` case
    is generated and bonded here); ``step(n)`` advances ``n`` of the case's steps (a
    lattice step, with its DEM sub-steps where particles move in fluid, or a DEM step)
    with the GIL released — ``n`` steps reach the state a run of ``n`` steps writes.

    The state is read through properties that return fresh, read-only numpy arrays
    in SI units (a copy of the state at that moment; step again and read again):
    ``particles``, ``contacts``, ``bonds`` and ``fluid``, each an :class:`Arrays`
    (a dict whose keys are also attributes), or None where the kind has none.
    """

    def __init__(self, case: Union[Case, PathLike, Mapping[str, Any]], threads: Optional[int] = None) -> None:
        self.case = _as_case(case)
        self._inner = _lbdem.Simulation(self.case._inner, threads)

    def step(self, n: int = 1) -> "Simulation":
        """Advances `n` steps; raises :class:`SolverError` (with the step) if the state
        goes unstable, ``KeyboardInterrupt`` on Ctrl-C. Returns the simulation."""
        if n < 0:
            raise CaseError(f"step(n): n = {n} must be non-negative")
        self._inner.step(int(n))
        return self

    @property
    def kind(self) -> str:
        return self._inner.kind

    def export_state(self) -> "_lbdem.State":
        """The state a checkpoint holds (an opaque object): the fluid's populations, the
        particles with their contact history, bonds, walls and records."""
        return self._inner.export_state()

    def import_state(self, state: "_lbdem.State") -> "Simulation":
        """Restores a state exported from a simulation of the same case; the next steps
        continue bit for bit as that simulation's would. Raises :class:`StateError` for
        a state of another kind of system. Returns the simulation."""
        self._inner.import_state(state)
        return self

    @property
    def steps(self) -> int:
        """Steps done."""
        return self._inner.steps

    @property
    def time(self) -> float:
        """Simulated time (s)."""
        return self._inner.time

    @property
    def units(self) -> Optional[Dict[str, float]]:
        """The lattice units ``{"dx_m", "dt_s", "density_kg_m3"}`` (None without a fluid)."""
        return self._inner.units()

    @property
    def particles(self) -> Optional[Arrays]:
        """``id`` (N,) uint64; ``position`` (m), ``velocity`` (m/s), ``angular_velocity``
        (rad/s), ``force`` (N), ``torque`` (N m) (N, 3) float64; ``radius`` (m), ``mass``
        (kg) (N,) float64; ``fixed`` (N,) bool; with a fluid also ``hydrodynamic_force``
        and ``hydrodynamic_torque`` (N, 3). Rows are in storage order (ids are stable,
        rows move when particles leave)."""
        return _frozen(self._inner.particles())

    @property
    def contacts(self) -> Arrays:
        """Force-carrying contacts and intact bonds: ``i``, ``j`` (M,) uint64 particle
        ids; ``normal_force``, ``tangential_force`` (M,) float64 magnitudes (N);
        ``bonded`` (M,) bool."""
        return _frozen(self._inner.contacts())

    @property
    def bonds(self) -> Arrays:
        """Every bond made: ``i``, ``j`` (B,) uint64; ``intact`` (B,) bool;
        ``rest_length`` (m), ``normal_stiffness``, ``shear_stiffness`` (N/m),
        ``max_tension``, ``max_shear``, ``normal_force`` (N), each (B,) float64."""
        return _frozen(self._inner.bonds())

    @property
    def produced_mass(self) -> float:
        """Mass (kg) of the grains that left through the outlet hole so far
        (``sand_production``; ``dem``: through any hole)."""
        return self._inner.produced_mass

    @property
    def released(self) -> np.ndarray:
        """Ids (n,) uint64 of the grains the last step's coupling let go of over the
        hole, too fast for the lattice (``sand_production``'s ``outlet.fast_grains``;
        they feel no fluid force in that step); empty for the other kinds."""
        return self._inner.released()

    @property
    def produced(self) -> Arrays:
        """The produced-grain log: ``id`` (n,) uint64; ``time_s``, ``mass_kg``,
        ``radius_m`` (n,) float64; ``position`` (m, where it crossed) and ``velocity``
        (m/s) (n, 3) float64."""
        return _frozen(self._inner.produced())

    @property
    def fluid(self) -> Optional[Arrays]:
        """``velocity`` (nx, ny, nz, 3) m/s, ``density`` (nx, ny, nz) kg/m³,
        ``solid_fraction`` (nx, ny, nz) (γ of the particles), ``solid`` (nx, ny, nz) uint8
        (walls and structure) — the layout of ``/fluid`` in results.h5."""
        return _frozen(self._inner.fluid())

    def network_metrics(self, force_threshold: float = 0.0, strong_factor: float = 1.0) -> Dict[str, float]:
        """The force-chain network metrics (docs/network.md) of the current contacts,
        every particle a node (as ``lbdem network`` does)."""
        p = self.particles
        return network_metrics(self.contacts, force_threshold, strong_factor,
                               nodes=None if p is None else p.id)

    def to_networkx(self):
        """The current contact graph as a ``networkx.Graph``: every particle a node
        (with ``position`` and ``radius``), the forces on the edges."""
        g = to_networkx(self.contacts)
        p = self.particles
        if p is not None:
            for k, pid in enumerate(p.id):
                g.add_node(int(pid), position=tuple(p.position[k]), radius=float(p.radius[k]))
        return g

    def __repr__(self) -> str:
        return f"lbdem.Simulation(kind={self.kind!r}, steps={self.steps}, time={self.time:.6g} s)"


def _as_case(case: Union[Case, PathLike, Mapping[str, Any]]) -> Case:
    if isinstance(case, Case):
        return case
    return Case.from_dict(case) if isinstance(case, Mapping) else Case.from_toml(case)


def _contact_arrays(contacts: Any) -> Dict[str, np.ndarray]:
    if isinstance(contacts, (str, os.PathLike, Results)):
        res = contacts if isinstance(contacts, Results) else Results(contacts)
        return res.contacts()
    return {k: np.asarray(v) for k, v in dict(contacts).items()}


def network_metrics(
    contacts: Any,
    force_threshold: float = 0.0,
    strong_factor: float = 1.0,
    nodes: Optional[Any] = None,
) -> Dict[str, float]:
    """Force-chain network metrics (docs/network.md) of one contact snapshot: a dict
    with arrays ``i``, ``j`` (particle ids) and optionally ``normal_force``,
    ``tangential_force`` (magnitudes, N), ``bonded``, or a results file / folder
    (its ``/contacts``). `nodes` (particle ids) adds particles without contacts as
    isolated nodes; by default the nodes are those the contacts name."""
    c = _contact_arrays(contacts)

    def mag(name: str) -> Optional[np.ndarray]:
        if name not in c:
            return None
        a = np.asarray(c[name], dtype=np.float64)
        return np.ascontiguousarray(np.linalg.norm(a, axis=1) if a.ndim == 2 else a)

    return _lbdem.network_metrics(
        np.ascontiguousarray(c["i"], dtype=np.uint64),
        np.ascontiguousarray(c["j"], dtype=np.uint64),
        mag("normal_force"),
        mag("tangential_force"),
        None if "bonded" not in c else np.ascontiguousarray(c["bonded"], dtype=bool),
        None if nodes is None else np.ascontiguousarray(nodes, dtype=np.uint64),
        float(force_threshold),
        float(strong_factor),
    )


def to_networkx(contacts: Any):
    """The contact graph as a ``networkx.Graph``: nodes are particle ids, edges carry
    ``normal_force``, ``tangential_force`` and ``bonded`` where given, and the normal
    force as ``weight`` (Eq. 28's w_ij, what networkx's weighted algorithms read)."""
    import networkx as nx

    c = _contact_arrays(contacts)
    g = nx.Graph()
    attrs = [k for k in ("normal_force", "tangential_force", "bonded") if k in c]
    for k in range(len(c["i"])):
        data = {}
        for a in attrs:
            v = np.asarray(c[a][k])
            data[a] = float(np.linalg.norm(v)) if v.ndim else v.item()
        if "normal_force" in data:
            data["weight"] = data["normal_force"]
        g.add_edge(int(c["i"][k]), int(c["j"][k]), **data)
    return g


def _spheres_file(structure: Any, tmp: str) -> str:
    """The path of a sphere structure: a file as given (absolute), or an (N, 4) array of
    x, y, z, r (m) written as a CSV into `tmp`."""
    if isinstance(structure, (str, os.PathLike)):
        return os.path.abspath(os.fspath(structure))
    arr = np.asarray(structure, dtype=np.float64)
    if arr.ndim != 2 or arr.shape[1] != 4:
        raise CaseError(f"structure: expected an (N, 4) array of x, y, z, r, got {arr.shape}")
    path = os.path.join(tmp, "spheres.csv")
    np.savetxt(path, arr, delimiter=",", header="x,y,z,r", comments="")
    return path


def permeability(
    structure: Any,
    box_max: Any,
    dx: float,
    box_min: Any = (0.0, 0.0, 0.0),
    tau: float = 1.0,
    out: Optional[PathLike] = None,
    jobs: int = 1,
    **case: Any,
) -> Dict[str, Any]:
    """Single-phase permeability of a periodic sphere structure: `structure` is an
    array of shape (N, 4) with columns x, y, z, r (m), a CSV file of them, or an lbdem
    ``results.h5`` with ``/particles``. Extra keyword arguments are case sections
    (e.g. ``run={"tolerance": 1e-7}``). Returns the run's summary."""
    with tempfile.TemporaryDirectory() as tmp:
        path = _spheres_file(structure, tmp)
        d = {
            "kind": "permeability",
            "lattice": {"dx": dx, "tau": tau},
            "structure": {
                "type": "spheres",
                "file": path,
                "box_min": list(map(float, box_min)),
                "box_max": list(map(float, box_max)),
            },
        }
        d.update(case)
        res = run(Case.from_dict(d), out if out is not None else os.path.join(tmp, "run"), progress=False,
                  jobs=jobs)
        return dict(res.summary)


def relative_permeability(
    structure: Any,
    saturations: Sequence[float],
    dx: float,
    box_max: Any = None,
    box_min: Any = (0.0, 0.0, 0.0),
    snapshot: Optional[str] = None,
    contact_angle: Optional[float] = None,
    out: Optional[PathLike] = None,
    **case: Any,
) -> Dict[str, Any]:
    """Relative-permeability curves of a structure by the Shan–Chen model
    (docs/relative_permeability.md). `structure` is an (N, 4) array of x, y, z, r (m),
    a CSV file of them or a ``packing`` ``results.h5`` (these need `box_max`), or a
    ``sand_production`` ``results.h5`` (or its folder) with `snapshot` (a step,
    ``"first"`` or ``"last"`` of the structures the run wrote). `saturations`: the water
    saturations to run; `contact_angle`: degrees through water (Huang et al. 2007),
    neutral when None; `jobs`: saturations run side by side. Extra keyword arguments are case sections (e.g.
    ``run={"max_steps": 50000}``, ``two_phase={"forcing": "explicit", "tau_oil": 1.3}`` for a viscous oil). Returns the run's
    summary: ``water_saturation``, ``k_rw``, ``k_ro``, the end points and
    ``absolute_permeability_m2``."""
    with tempfile.TemporaryDirectory() as tmp:
        if snapshot is not None:
            st: Dict[str, Any] = {"type": "sample", "file": os.path.abspath(os.fspath(structure)),
                                  "snapshot": str(snapshot)}
        else:
            if box_max is None:
                raise CaseError("structure.box_max: give box_max (m) for a sphere structure")
            st = {"type": "spheres", "file": _spheres_file(structure, tmp), "box_min": list(map(float, box_min)),
                  "box_max": list(map(float, box_max))}
        two_phase = dict(case.pop("two_phase", {}))
        if contact_angle is not None:
            two_phase["contact_angle"] = float(contact_angle)
        rp = dict(case.pop("relative_permeability", {}))
        rp["saturations"] = [float(s) for s in saturations]
        d: Dict[str, Any] = {
            "kind": "relative_permeability",
            "lattice": {"dx": dx},
            "structure": st,
            "relative_permeability": rp,
        }
        if two_phase:
            d["two_phase"] = two_phase
        d.update(case)
        res = run(Case.from_dict(d), out if out is not None else os.path.join(tmp, "run"), progress=False)
        return dict(res.summary)
