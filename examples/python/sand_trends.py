#!/usr/bin/env python3
"""The paper's injection-rate and cementation studies (its Figs. 11 and 12) at a small
size, where the flow can decide: examples/sand_production_drawdown.toml run at four
rates and three cementation strengths, the produced sand of each series plotted on
one axes (docs/sand_production.md, "The paper's trends at a drawdown near the
cement's strength").

    python3 examples/python/sand_trends.py [out/sand_trends]

Six runs of the tiny sample, 1–2 minutes each on 2 cores. Each prints what it
produced, the bonds the flow broke and the drawdown it measured against the cement.
"""

import os
import sys

import numpy as np

import lbdem
from lbdem import plot

out = sys.argv[1] if len(sys.argv) > 1 else "out/sand_trends"
os.makedirs(out, exist_ok=True)
here = os.path.dirname(os.path.abspath(__file__))
base = open(os.path.join(here, "..", "sand_production_drawdown.toml")).read()


def run(rate, strength):
    """The example at injection rate `rate` (m³/s) and cementation `strength` (Pa)."""
    text = base.replace("rate = 1.25e-6", f"rate = {rate}")
    text = text.replace("tensile_strength = 8e4", f"tensile_strength = {strength}")
    folder = os.path.join(out, f"q{rate}_s{strength}")
    if os.path.exists(os.path.join(folder, "summary.json")):
        res = lbdem.Results(folder)
    else:
        res = lbdem.run(lbdem.Case.from_str(text), out=folder, threads=2, force=True)
    s = res.summary
    dp = res.timeseries(as_frame=False)["pressure_drop_pa"][1:]
    print(f"Q = {rate:.3g} m³/s, σ_max = {strength:.3g} Pa: {s['produced_count']} grains "
          f"({s['produced_mass_kg']:.3e} kg), {s['broken_bonds']} bonds broken "
          f"({s['broken_bonds_tension']} in tension), drawdown {np.mean(dp):.3g} Pa = "
          f"{np.mean(dp) / strength:.2f} σ_max")
    return res


rates = [1.25e-7, 4e-7, 1.25e-6, 2.5e-6]
by_rate = [run(q, 8e4) for q in rates]
fig = plot.produced_sand(by_rate, [f"Q = {q:.3g} m³/s" for q in rates])
fig.savefig(os.path.join(out, "produced_by_rate.png"), dpi=150)

strengths = [8e4, 1.6e5, 8e5]
by_strength = [by_rate[2]] + [run(1.25e-6, s) for s in strengths[1:]]
fig = plot.produced_sand(by_strength, [f"σ_max = {s:.3g} Pa" for s in strengths])
fig.savefig(os.path.join(out, "produced_by_cementation.png"), dpi=150)
print(f"figures in {out}/")
