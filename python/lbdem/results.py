"""Reading an lbdem run (``results.h5`` and ``summary.json``, docs/output.md) with h5py."""

from __future__ import annotations

import json
import os
from typing import Any, Dict, List, Optional, Union

import h5py
import numpy as np


# The tables of /timeseries with their own time column (the rest is the main table).
_OTHER_TABLES = ("network_", "structure_")


class Results:
    """The results of one run: a run folder or its ``results.h5``.

    Arrays are numpy, in SI units, with the shapes of docs/output.md (fluid fields
    ``(nx, ny, nz[, 3])``, x first)."""

    def __init__(self, path: Union[str, "os.PathLike[str]"], summary: Optional[dict] = None):
        p = os.fspath(path)
        self.folder = p if os.path.isdir(p) else os.path.dirname(p)
        self.file = os.path.join(p, "results.h5") if os.path.isdir(p) else p
        self._summary = summary

    def _open(self) -> h5py.File:
        return h5py.File(self.file, "r", locking=False)

    @property
    def summary(self) -> Dict[str, Any]:
        """``summary.json`` as a dict."""
        if self._summary is None:
            with open(os.path.join(self.folder, "summary.json")) as f:
                self._summary = json.load(f)
        return self._summary

    @property
    def kind(self) -> str:
        with self._open() as f:
            return str(f.attrs["kind"])

    @property
    def units(self) -> Dict[str, float]:
        """``dx_m``, ``dt_s``, ``rho_kg_m3``."""
        with self._open() as f:
            return {k: float(v) for k, v in f["units"].attrs.items()}

    @property
    def case(self):
        """The case as run."""
        from . import Case

        with self._open() as f:
            text = f.attrs["case_toml"]
        return Case.from_str(text if isinstance(text, str) else text.decode())

    def _table(self, prefix: str, as_frame: Optional[bool]):
        with self._open() as f:
            ts = f["timeseries"] if "timeseries" in f else {}
            names = [k for k in ts if (k.startswith(prefix) if prefix else not k.startswith(_OTHER_TABLES))]
            data = {k: ts[k][:] for k in names}
        return self._frame(data, as_frame)

    def timeseries(self, as_frame: Optional[bool] = None):
        """The main time series of ``/timeseries`` (a row every output interval) as a
        dict of 1-D arrays (``time_s`` among them); a pandas DataFrame when pandas is
        installed (or `as_frame=True`). The network and the sample's permeability have
        their own times: :meth:`network`, :meth:`structure_permeability`."""
        return self._table("", as_frame)

    def network(self, as_frame: Optional[bool] = None):
        """The force-chain network of every snapshot (docs/network.md): the
        ``network_*`` series beside ``network_time_s`` (the in-run metrics of particle
        runs, or what ``lbdem network`` wrote)."""
        return self._table("network_", as_frame)

    def structure_permeability(self, as_frame: Optional[bool] = None):
        """``sand_production``: the sample's absolute permeability at its snapshots:
        ``structure_time_s``, ``structure_permeability_m2``,
        ``structure_permeability_ratio`` (k/k₀), ``structure_porosity``,
        ``structure_steps``, ``structure_converged``."""
        return self._table("structure_", as_frame)

    def relative_permeability(self) -> Dict[str, Any]:
        """``relative_permeability``: the curves (``/relative_permeability``): 1-D arrays
        ``target_saturation``, ``water_saturation`` (reached), ``k_rw``, ``k_ro``,
        ``k_w_m2``, ``k_o_m2``, ``steps``, ``converged``; and the scalars
        ``absolute_permeability_m2`` and, where the curves bracket them,
        ``connate_water_saturation``, ``residual_oil_saturation``,
        ``crossing_saturation``."""
        with self._open() as f:
            if "relative_permeability" not in f:
                raise KeyError(f"{self.file} has no /relative_permeability (a relative_permeability run writes it)")
            g = f["relative_permeability"]
            out: Dict[str, Any] = {k: g[k][...] for k in g if isinstance(g[k], h5py.Dataset)}
            for k, v in g.attrs.items():
                out[k] = float(v)
        return out

    def paraview(self, collection: str = "particles") -> str:
        """Path of a ParaView collection of the run (``particles``, ``contacts``,
        ``bonds`` or ``fluid``; docs/paraview.md)."""
        path = os.path.join(self.folder, "paraview", f"{collection}.pvd")
        if not os.path.exists(path):
            raise FileNotFoundError(f"{path}: this run wrote no {collection!r} collection")
        return path

    @staticmethod
    def _frame(data, as_frame: Optional[bool]):
        if as_frame is None:
            try:
                import pandas  # noqa: F401

                as_frame = True
            except ImportError:
                as_frame = False
        if as_frame:
            import pandas as pd

            return pd.DataFrame(data)
        return data

    def _group(self, name: str) -> Dict[str, np.ndarray]:
        with self._open() as f:
            if name not in f:
                raise KeyError(f"{self.file} has no /{name}")
            g = f[name]
            return {k: g[k][...] for k in g if isinstance(g[k], h5py.Dataset)}

    def fluid(self) -> Dict[str, np.ndarray]:
        """``velocity`` (nx, ny, nz, 3) m/s, ``density`` kg/m³, ``solid`` (u8) and, in
        particle kinds in fluid, ``solid_fraction``."""
        return self._group("fluid")

    def particles(self) -> Dict[str, np.ndarray]:
        """``id``, ``position`` (N, 3) m, ``radius`` m, ``velocity``, ``angular_velocity``,
        ``mass`` of the final state (particle kinds)."""
        return self._group("particles")

    def contacts(self) -> Dict[str, np.ndarray]:
        """``i``, ``j`` (ids), ``normal_force``, ``tangential_force`` N, ``bonded``."""
        return self._group("contacts")

    def produced(self) -> Dict[str, np.ndarray]:
        """The produced-grain log (``sand_production``; ``dem``: the removed particles):
        ``id``, ``time_s``, ``mass_kg``, ``radius_m``, ``position`` (n, 3) m where it
        crossed, ``velocity`` (n, 3) m/s; empty arrays when none left."""
        return self._group("removed")

    def breaks(self) -> Dict[str, np.ndarray]:
        """The broken-bond log: ``i``, ``j`` (ids), ``time_s``, ``position`` (n, 3) m,
        ``shear`` (1 shear, 0 tension), ``normal_force``, ``shear_force`` N."""
        return self._group("breaks")

    def preparation_breaks(self) -> Dict[str, np.ndarray]:
        """``sand_production``: the bonds that broke while the sample was prepared (the
        bonded settling), the same columns as :meth:`breaks`, at the preparation's DEM
        times; ``summary["preparation_broken_bonds"]`` rows."""
        return self._group("preparation_breaks")

    def snapshots(self) -> List[str]:
        """Names of the snapshots in time order (``dem`` and ``sand_production`` runs)."""
        with self._open() as f:
            return sorted(f["snapshots"].keys()) if "snapshots" in f else []

    def snapshot(self, index: int) -> Dict[str, Dict[str, np.ndarray]]:
        """Snapshot `index` (negative counts from the end) as ``{group: {name: array}}``
        (``particles``, ``contacts``, ``bonds``, ``walls``, ``fragments``, ``network``
        and, with some, ``fluid``) plus ``time_s`` and ``name``."""
        name = self.snapshots()[index]
        out: Dict[str, Any] = {}
        with self._open() as f:
            s = f["snapshots"][name]
            for g in s:
                out[g] = {k: s[g][k][...] for k in s[g]}
            out["time_s"] = float(s.attrs.get("time_s", np.nan))
            out["name"] = name
        return out

    def __repr__(self) -> str:
        return f"lbdem.Results({self.folder!r})"
