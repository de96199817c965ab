#!/usr/bin/env python3
"""Trajectory and velocity of settling-sphere runs (the paper's Fig. 5a style), from
their results.h5 files; needs h5py and matplotlib.

    python3 examples/validation/plot_settling.py OUT.png RUN_DIR[=LABEL] ... [--ref U=LABEL ...]

Each `--ref U=LABEL` draws a dashed reference velocity U (m/s), e.g. ten Cate et al.'s
measured maximum for case E1: `--ref "0.0363=ten Cate E1, measured maximum"`.
"""

import sys

import h5py
import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402


def main():
    args = sys.argv[1:]
    if len(args) < 2:
        sys.exit(__doc__)
    out, runs, refs = args[0], [], []
    rest = iter(args[1:])
    for a in rest:
        if a == "--ref":
            value, _, label = next(rest, "").partition("=")
            refs.append((float(value), label or f"{value} m/s"))
        else:
            runs.append(a)
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(9, 3.6))
    for spec in runs:
        path, _, label = spec.partition("=")
        with h5py.File(f"{path}/results.h5", "r") as f:
            ts = f["timeseries"]
            t = ts["time_s"][:]
            ax1.plot(t, ts["position_z_m"][:] * 1e3, label=label or path)
            ax2.plot(t, ts["settling_velocity_m_s"][:], label=label or path)
    ax1.set_xlabel("time (s)")
    ax1.set_ylabel("height of the centre (mm)")
    ax2.set_xlabel("time (s)")
    ax2.set_ylabel("settling velocity (m/s)")
    for (value, label), style in zip(refs, ["--", ":", "-.", (0, (5, 1))] * 4):
        ax2.axhline(value, color="k", ls=style, lw=0.8, label=label)
    ax1.legend(fontsize=8)
    ax2.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(out, dpi=120)


if __name__ == "__main__":
    main()
