#!/usr/bin/env bash
# Side-by-side with Palabos, whose Shan–Chen code MPLBM runs (not part of the test
# suite; needs a Palabos source tree and g++): builds the library's sources and
# `sc_bench.cpp` serially (no MPI), runs the two-component step on the bench's two
# lattices — 128³ with two layers, and the same box holding a simple-cubic array of
# spheres — and sets `cargo bench --bench lbm`'s one- and two-thread figures on the
# same lattices beside them.
#
#   benches/palabos/run.sh PALABOS_DIR [BUILD_DIR]
#
# Measured with Palabos 2.0.0 (github.com/gladk/palabos at be88498), whose bundled
# tinyxml predates the TINYXML_* enum names its xmlIO expects (mapped below).
set -euo pipefail
cd "$(dirname "$0")/../.."
palabos=$(cd "$1" && pwd)
build=${2:-target/palabos-bench}
mkdir -p "$build/obj"
flags=(-O3 -DNDEBUG -std=c++11 -DPLB_USE_POSIX -w -DTINYXML_ELEMENT=ELEMENT -DTINYXML_TEXT=TEXT
  -I"$palabos/src" -I"$palabos/externalLibraries" -I"$palabos/externalLibraries/Eigen3"
  -I"$palabos/externalLibraries/tinyxml")
jobs=$(nproc)
n=0
while read -r f; do
  o="$build/obj/$(echo "${f#"$palabos"/}" | tr / _).o"
  [ -e "$o" ] && continue
  g++ "${flags[@]}" -c "$f" -o "$o" &
  n=$((n + 1))
  if ((n % jobs == 0)); then wait; fi
done < <(find "$palabos/src" "$palabos/externalLibraries/tinyxml" -name '*.cpp')
wait
g++ "${flags[@]}" benches/palabos/sc_bench.cpp "$build"/obj/*.o -o "$build/sc_bench"
(cd "$build" && mkdir -p tmp &&
  for dyn in bgk regularized; do
    ./sc_bench 128 10 "$dyn" | tail -1
    ./sc_bench 128 10 "$dyn" 32 0.2 | tail -1
  done)
LBDEM_BENCH_SERIAL=1 LBDEM_BENCH_SIZES= cargo bench --locked --bench lbm | grep two-component
