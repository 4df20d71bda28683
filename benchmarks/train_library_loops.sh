#!/bin/bash
# One training seed of the train library (its 18 PPO jobs), with several loops alternating layout by
# layout; prints one line per (layout, arm) with the wall time.
#   benchmarks/train_library_loops.sh LIBRARY_WITHOUT_PPO OUT_DIR [STEPS] [ARM ...]
# LIBRARY_WITHOUT_PPO: a copy of src/mesh/pretrained with the baseline*/strategy_*/popgen* files removed
# (so that nothing is taken from it); $MESH_CACHE must hold the imported trials (trials-v1.npz).
# STEPS: env steps per policy (default 1000000; the library's own is 4000000). ARM: LOOP:WORKERS
# (default: sb3:2 overlap:2).
set -e
lib=$(realpath "$1"); out=$(realpath -m "$2"); steps=${3:-1000000}; shift 3 2>/dev/null || shift $#
arms=("$@"); [ ${#arms[@]} -gt 0 ] || arms=(sb3:2 overlap:2)
base=${MESH_CACHE:?set MESH_CACHE}
export MESH_PRETRAINED=$lib
for arm in "${arms[@]}"; do
  d="$out/${arm/:/-w}"; rm -rf "$d"; mkdir -p "$d/cache"
  ln -s "$base/trials-v1.npz" "$d/cache/"
  [ -e "$base/sources" ] && ln -s "$base/sources" "$d/cache/sources"
done
for lay in cramped_room asymmetric_advantages coordination_ring forced_coordination counter_circuit; do
  for arm in "${arms[@]}"; do
    loop=${arm%%:*}; workers=${arm##*:}; d="$out/${arm/:/-w}"
    t0=$(date +%s.%N); l0=$(cut -d' ' -f1 /proc/loadavg)
    MESH_CACHE=$d/cache mesh train --layout $lay --protocol train --stage ppo --steps "$steps" --eval-every 0 \
      --eval-games 0 --workers "$workers" --ppo loop=$loop --out "$d/lib" --no-progress > "$d/$lay.log" 2>&1
    t1=$(date +%s.%N)
    echo "$lay $loop workers=$workers $(echo "$t1 - $t0" | bc) s load_before $l0 load_after $(cut -d' ' -f1 /proc/loadavg) jobs $(grep -c ': [0-9]* s' "$d/$lay.log")"
  done
done
