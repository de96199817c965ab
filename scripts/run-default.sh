#!/usr/bin/env bash
# README command 1: set up the build environment, build everything in release mode and
# run the main job — the sand-production case, small default size — into out/default/
# (and the drawdown example into out/drawdown/) and print what was produced.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
cargo build --release --locked
# The small default at the paper's brine and rates, then the same kind where the
# pressure drop over the sample is of the order of the cement's strength, so that the
# flow breaks the sample and grains leave (docs/sand_production.md).
./target/release/lbdem check examples/sand_production.toml
./target/release/lbdem run examples/sand_production.toml --out out/default --force
./target/release/lbdem run examples/sand_production_drawdown.toml --out out/drawdown --force
.venv/bin/python - <<'PY'
import json
for out, what in [("out/default", "the small default, the paper's brine and rates"),
                  ("out/drawdown", "at a drawdown near the cement's strength")]:
    s = json.load(open(f"{out}/summary.json"))
    onset = s["first_produced_time_s"]
    print(f"\n{what}: sand produced in {s['simulated_time_s']:.3f} s of injection: "
          f"{s['produced_mass_kg']:.3e} kg ({s['produced_count']} grains"
          + (f", the first at {onset:.4f} s" if onset is not None else "") + "); "
          f"{s['broken_bonds']} of {s['bond_count']} bonds broken "
          f"({s['broken_bonds_tension']} tension, {s['broken_bonds_shear']} shear; "
          f"{s['preparation_broken_bonds']} more in the preparation); "
          f"porosity {s['initial_porosity']:.3f} -> {s['final_porosity']:.3f}; "
          f"drawdown over the sample {s['mean_pressure_drop_pa']:.3g} Pa = "
          f"{s['drawdown_to_strength']:.2g} of the cement's strength. "
          f"Results in {out}/ (docs/output.md).")
PY
