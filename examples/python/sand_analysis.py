#!/usr/bin/env python3
"""The analysis half of a sand-production run (the paper's Sec. 3.1-3.2): the force
chains of the last snapshot (Fig. 7), the network's evolution (Figs. 8a, 9), the degree
distribution at the first and last snapshot (Fig. 8b), the sample's porosity and k/k0
(Fig. 10a), and the contact graph in networkx with the normal force as the weight.

    python3 examples/python/sand_analysis.py [out/default]

Give the folder of a finished `sand_production` run (the README's first command
writes out/default); the figures go next to it.
"""

import os
import sys

import networkx as nx

import lbdem
from lbdem import plot

run = sys.argv[1] if len(sys.argv) > 1 else "out/default"
res = lbdem.Results(run)
print(res, res.kind, f"{len(res.snapshots())} snapshots")

net = res.network(as_frame=False)
for t, k, c, l, r in zip(net["network_time_s"], net["network_mean_degree"],
                         net["network_average_clustering"], net["network_mean_shortest_path_lcc"],
                         net["network_ruptures"]):
    print(f"t = {t:.4f} s: mean degree {k:.3f}, clustering {c:.4f}, mean path {l:.2f}, "
          f"{r:.0f} strong contacts ruptured since the previous snapshot")
st = res.structure_permeability(as_frame=False)
for t, k, q in zip(st["structure_time_s"], st["structure_permeability_m2"], st["structure_permeability_ratio"]):
    print(f"t = {t:.4f} s: sample permeability {k:.3e} m² (k/k0 = {q:.4f})")
s = res.summary
print(f"produced through the hole {s['produced_mass_kg']:.3e} kg, detached from the sample "
      f"{s['detached_mass_kg']:.3e} kg, {s['fragment_count']} loose fragments")

last = res.snapshot(-1)
g = lbdem.to_networkx(last["contacts"])
lcc = g.subgraph(max(nx.connected_components(g), key=len))
print(f"networkx: {g.number_of_nodes()} grains in contact, largest component {lcc.number_of_nodes()}, "
      f"weighted degree of the most loaded grain {max(d for _, d in g.degree(weight='weight')):.3f} N")

for name, fig in [("force_chains", plot.force_chains(res, -1)),
                  ("network_evolution", plot.network_evolution(res)),
                  ("degree_distribution", plot.degree_distribution(res, [0, -1])),
                  ("sample_evolution", plot.sample_evolution(res)),
                  ("produced_sand", plot.produced_sand(res))]:
    path = os.path.join(run, f"{name}.png")
    fig.savefig(path, dpi=120)
    print("wrote", path)
print("ParaView:", res.paraview("contacts"), "(docs/paraview.md)")
