#!/usr/bin/env python3
"""The paper's injection-rate, cementation and confinement studies (its Figs. 11, 12
and 13) at a small size, where the flow can decide: examples/sand_production_drawdown.toml
run at four rates, three cementation strengths and six confining stresses, the
produced sand of each series plotted on one axes (docs/sand_production.md, "The
paper's trends at a drawdown near the cement's strength").

    python3 examples/python/sand_trends.py [out/sand_trends]

Eleven runs of the tiny sample (the example is in all three series), 8 minutes in all on
2 cores. Each prints what it produced, the bonds the flow broke and the drawdown it
measured against the cement.
"""

import json
import os
import sys

import lbdem
from lbdem import plot

out = sys.argv[1] if len(sys.argv) > 1 else "out/sand_trends"
os.makedirs(out, exist_ok=True)
here = os.path.dirname(os.path.abspath(__file__))
base = open(os.path.join(here, "..", "sand_production_drawdown.toml")).read()
RATE, STRENGTH, STRESS = 2.5e-6, 8e4, 4e4  # the example's


def run(rate=RATE, strength=STRENGTH, stress=STRESS):
    """The example at injection rate `rate` (m³/s), cementation `strength` (Pa) and
    confining stress `stress` (Pa)."""
    text = base
    for line, new in [
        ("rate = 2.5e-6", f"rate = {rate}"),
        ("tensile_strength = 8e4", f"tensile_strength = {strength}"),
        ("stress = 4e4", f"stress = {stress}"),
    ]:
        assert line in text, line  # the example's values, as RATE, STRENGTH, STRESS
        text = text.replace(line, new)
    folder = os.path.join(out, f"q{rate}_s{strength}_c{stress}")
    summary = os.path.join(folder, "summary.json")
    # A run of an earlier lbdem, without the drawdown in its summary, is run again.
    if os.path.exists(summary) and "drawdown_to_strength" in json.load(open(summary)):
        res = lbdem.Results(folder)
    else:
        res = lbdem.run(lbdem.Case.from_str(text), out=folder, threads=2, force=True)
    s = res.summary
    print(f"Q = {rate:.3g} m³/s, σ_max = {strength:.3g} Pa, σ_c = {stress:.3g} Pa: "
          f"{s['produced_count']} grains ({s['produced_mass_kg']:.3e} kg), "
          f"{s['broken_bonds']} bonds broken ({s['broken_bonds_tension']} in tension), "
          f"drawdown {s['mean_pressure_drop_pa']:.3g} Pa = {s['drawdown_to_strength']:.2f} σ_max")
    return res


example = run()

rates = [1.25e-7, 4e-7, 1.25e-6, RATE]
by_rate = [run(rate=q) for q in rates[:-1]] + [example]
fig = plot.produced_sand(by_rate, [f"Q = {q:.3g} m³/s" for q in rates])
fig.savefig(os.path.join(out, "produced_by_rate.png"), dpi=150)

strengths = [STRENGTH, 1.6e5, 8e5]
by_strength = [example] + [run(strength=s) for s in strengths[1:]]
fig = plot.produced_sand(by_strength, [f"σ_max = {s:.3g} Pa" for s in strengths])
fig.savefig(os.path.join(out, "produced_by_cementation.png"), dpi=150)

# From σ_c ≈ σ_max the preparation breaks the cement (docs/sand_production.md, "The
# confinement"): at 0.2 and 0.4 MPa the sample is cohesionless when the fluid comes on.
stresses = [1e4, 2e4, STRESS, 6e4, 2e5, 4e5]
by_stress = [run(stress=c) for c in stresses[:2]] + [example] + [run(stress=c) for c in stresses[3:]]
fig = plot.produced_sand(by_stress, [f"σ_c = {c:.3g} Pa" for c in stresses])
fig.savefig(os.path.join(out, "produced_by_confinement.png"), dpi=150)
print(f"figures in {out}/")
