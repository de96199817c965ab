#!/usr/bin/env bash
# README command 1: set up the build environment, build everything in release mode and
# run the main job — the sand-production case, small default size — into out/default/
# and print what was produced.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
cargo build --release --locked
./target/release/lbdem check examples/sand_production.toml
./target/release/lbdem run examples/sand_production.toml --out out/default --force
.venv/bin/python - <<'PY'
import json
s = json.load(open("out/default/summary.json"))
print(f"\nsand produced in {s['simulated_time_s']:.3f} s of injection: "
      f"{s['produced_mass_kg']:.3e} kg ({s['produced_count']} grains); "
      f"{s['broken_bonds']} of {s['bond_count']} bonds broken "
      f"({s['broken_bonds_tension']} tension, {s['broken_bonds_shear']} shear); "
      f"porosity {s['initial_porosity']:.3f} -> {s['final_porosity']:.3f}. "
      "Results in out/default/ (docs/output.md).")
PY
