#!/bin/bash
# One training seed of the train library (its 18 PPO jobs), 1M steps per policy, with the sb3 and the
# overlap loop alternating layout by layout; prints one line per (layout, loop) with the wall time.
#   benchmarks/train_library_loops.sh LIBRARY_WITHOUT_PPO OUT_DIR
# LIBRARY_WITHOUT_PPO: a copy of src/mesh/pretrained with the baseline*/strategy_*/popgen* files removed
# (so that nothing is taken from it); $MESH_CACHE must hold the imported trials (trials-v1.npz).
set -e
lib=$(realpath "$1"); out=$(realpath -m "$2"); base=${MESH_CACHE:?set MESH_CACHE}
export MESH_PRETRAINED=$lib
for loop in sb3 overlap; do
  rm -rf "$out/$loop"; mkdir -p "$out/$loop/cache"
  ln -s "$base/trials-v1.npz" "$out/$loop/cache/"
  [ -e "$base/sources" ] && ln -s "$base/sources" "$out/$loop/cache/sources"
done
for lay in cramped_room asymmetric_advantages coordination_ring forced_coordination counter_circuit; do
  for loop in sb3 overlap; do
    t0=$(date +%s.%N); l0=$(cut -d' ' -f1 /proc/loadavg)
    MESH_CACHE=$out/$loop/cache mesh train --layout $lay --protocol train --stage ppo --steps 1000000 --eval-every 0 \
      --eval-games 0 --workers 2 --ppo loop=$loop --out "$out/$loop/lib" --no-progress > "$out/$loop/$lay.log" 2>&1
    t1=$(date +%s.%N)
    echo "$lay $loop $(echo "$t1 - $t0" | bc) s load_before $l0 load_after $(cut -d' ' -f1 /proc/loadavg) jobs $(grep -c ': [0-9]* s' "$out/$loop/$lay.log")"
  done
done
