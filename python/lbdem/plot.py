"""Matplotlib figures of lbdem results, redrawn from ``results.h5`` files: the
settling-sphere history (the paper's Fig. 5a), the cumulative error against Re and
resolution (Fig. 5b), the degree distribution of a contact network (Figs. 8–9 style),
the permeability convergence, a 3-D force-chain picture (Fig. 7 style), and of
sand-production runs the cumulative produced sand (Figs. 11–13) and the sample's
porosity and permeability against time (Fig. 10a).

Every function returns the matplotlib Figure; ``savefig`` it (no display needed)."""

from __future__ import annotations

from typing import Iterable, Mapping, Optional, Sequence

import numpy as np

from .results import Results


def _plt():
    import matplotlib

    if matplotlib.get_backend().lower() not in ("agg", "module://matplotlib_inline.backend_inline"):
        try:
            matplotlib.use("Agg")
        except Exception:  # noqa: BLE001 - a backend already in use is fine
            pass
    import matplotlib.pyplot as plt

    return plt


def settling_history(results: Sequence[Results], labels: Optional[Sequence[str]] = None):
    """Fig. 5a: velocity over the final velocity and F_sim/F_a against time."""
    plt = _plt()
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(9, 3.6))
    for k, r in enumerate(results):
        ts = r.timeseries(as_frame=False)
        t, v = ts["time_s"], ts["settling_velocity_m_s"]
        label = labels[k] if labels else r.folder
        a1.plot(t, v / v[-1], label=label)
        a2.plot(t, ts["drag_ratio"], label=label)
    a1.set_xlabel("time (s)")
    a1.set_ylabel("v / v_terminal")
    a2.set_xlabel("time (s)")
    a2.set_ylabel("F_sim / F_a")
    a2.axhline(1.0, color="k", lw=0.6)
    a1.legend(fontsize=8)
    fig.tight_layout()
    return fig


def cumulative_error(rows: Iterable[Mapping[str, float]]):
    """Fig. 5b from rows with ``cells_per_diameter``, ``re`` and ``cumulative_error``
    (e.g. the summaries of a sweep, or ``examples/validation/settling_sweep.py``'s CSV)."""
    plt = _plt()
    rows = list(rows)
    fig, ax = plt.subplots(figsize=(5, 3.6))
    for n in sorted({int(r["cells_per_diameter"]) for r in rows}):
        rs = sorted((r for r in rows if int(r["cells_per_diameter"]) == n), key=lambda r: r["re"])
        ax.plot([r["re"] for r in rs], [r["cumulative_error"] for r in rs], "o-", label=f"{n} cells per diameter")
    ax.set_xscale("log")
    ax.set_xlabel("particle Reynolds number")
    ax.set_ylabel("cumulative error ε")
    ax.legend(fontsize=8)
    fig.tight_layout()
    return fig


def degree_distribution(contacts: Mapping[str, np.ndarray]):
    """Histogram of the contact degree (Figs. 8–9 style)."""
    from . import _lbdem

    plt = _plt()
    _, deg = _lbdem.degrees(
        np.ascontiguousarray(contacts["i"], dtype=np.uint64),
        np.ascontiguousarray(contacts["j"], dtype=np.uint64),
    )
    fig, ax = plt.subplots(figsize=(5, 3.6))
    if len(deg):
        ax.hist(deg, bins=np.arange(deg.max() + 2) - 0.5, density=True)
    ax.set_xlabel("degree (contacts per particle)")
    ax.set_ylabel("fraction of particles")
    fig.tight_layout()
    return fig


def permeability_convergence(results: Results):
    """k against time of a ``permeability`` run."""
    plt = _plt()
    ts = results.timeseries(as_frame=False)
    fig, ax = plt.subplots(figsize=(5, 3.6))
    ax.plot(ts["time_s"], ts["permeability_m2"])
    ax.set_xlabel("time (s)")
    ax.set_ylabel("permeability (m²)")
    fig.tight_layout()
    return fig


def force_chains(particles: Mapping[str, np.ndarray], contacts: Mapping[str, np.ndarray], strong_factor: float = 1.0):
    """3-D picture of a packing's contact forces (Fig. 7 style): every contact a
    segment between centres, the strong ones (normal force above `strong_factor` × the
    mean) thick and dark."""
    plt = _plt()
    ids = np.asarray(particles["id"])
    pos = np.asarray(particles["position"])
    where = {int(k): n for n, k in enumerate(ids)}
    f = np.asarray(contacts["normal_force"], dtype=float)
    f = np.linalg.norm(f, axis=1) if f.ndim == 2 else f
    mean = f.mean() if len(f) else 0.0
    fig = plt.figure(figsize=(5, 5))
    ax = fig.add_subplot(projection="3d")
    for a, b, fk in zip(contacts["i"], contacts["j"], f):
        if int(a) not in where or int(b) not in where:
            continue
        p, q = pos[where[int(a)]], pos[where[int(b)]]
        strong = fk > strong_factor * mean
        ax.plot(*zip(p, q), color="k" if strong else "0.7", lw=2.0 if strong else 0.5)
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_zlabel("z (m)")
    fig.tight_layout()
    return fig


def _results_list(results) -> list:
    return [results] if isinstance(results, Results) else list(results)


def produced_sand(results, labels: Optional[Sequence[str]] = None, unit: str = "g"):
    """Figs. 11–13: cumulative produced sand mass against time for one or several
    ``sand_production`` runs on one axes (``unit``: ``"g"`` or ``"kg"``)."""
    plt = _plt()
    scale = {"g": 1e3, "kg": 1.0}[unit]
    fig, ax = plt.subplots(figsize=(5.5, 3.8))
    for k, r in enumerate(_results_list(results)):
        ts = r.timeseries(as_frame=False)
        label = labels[k] if labels else r.folder
        ax.plot(ts["time_s"], scale * ts["produced_mass_kg"], label=label)
    ax.set_xlabel("time (s)")
    ax.set_ylabel(f"cumulative produced sand ({unit})")
    ax.legend(fontsize=8)
    fig.tight_layout()
    return fig


def sample_evolution(results, labels: Optional[Sequence[str]] = None):
    """Fig. 10a: the sample's porosity and k/k₀ (Darcy, from the pressure drop)
    against time; k/k₀ is drawn once k₀ is known (the flow has developed)."""
    plt = _plt()
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(9, 3.6))
    for k, r in enumerate(_results_list(results)):
        ts = r.timeseries(as_frame=False)
        label = labels[k] if labels else r.folder
        a1.plot(ts["time_s"], ts["porosity"], label=label)
        ratio = np.asarray(ts["permeability_ratio"], dtype=float)
        shown = ratio > 0
        a2.plot(ts["time_s"][shown], ratio[shown], label=label)
    a1.set_xlabel("time (s)")
    a1.set_ylabel("porosity")
    a2.set_xlabel("time (s)")
    a2.set_ylabel("k / k₀")
    a1.legend(fontsize=8)
    fig.tight_layout()
    return fig
