#!/bin/bash
# One training seed of the train library (its 18 PPO jobs) built by one `mesh train --all` per arm,
# the arms one after the other; prints one line per arm with the wall time.
#   benchmarks/train_library_all.sh LIBRARY_WITHOUT_PPO OUT_DIR STEPS ARM [ARM ...]
# LIBRARY_WITHOUT_PPO: a copy of src/mesh/pretrained with the baseline*/strategy_*/popgen* files removed
# (so that nothing is taken from it); $MESH_CACHE must hold the imported trials (trials-v1.npz).
# ARM: WORKERS:K (K policies per job, --together K; 1: one policy per job). Before the one PPO loop an
# arm was LOOP:WORKERS or multi:WORKERS:K (the runs docs/benchmarks.md reports).
set -e
lib=$(realpath "$1"); out=$(realpath -m "$2"); steps=$3; shift 3
base=${MESH_CACHE:?set MESH_CACHE}
export MESH_PRETRAINED=$lib
for arm in "$@"; do
  IFS=: read -r workers together <<< "$arm"
  d="$out/${arm//:/-}"; rm -rf "$d"; mkdir -p "$d/cache"
  ln -s "$base/trials-v1.npz" "$d/cache/"
  [ -e "$base/sources" ] && ln -s "$base/sources" "$d/cache/sources"
  how=(--together "${together:-1}")
  t0=$(date +%s.%N); l0=$(cut -d' ' -f1 /proc/loadavg)
  MESH_CACHE=$d/cache mesh train --all --protocol train --stage ppo --steps "$steps" --eval-every 0 \
    --eval-games 0 --workers "$workers" "${how[@]}" --out "$d/lib" --no-progress > "$d/train.log" 2>&1
  t1=$(date +%s.%N)
  echo "$arm $(echo "$t1 - $t0" | bc) s load_before $l0 load_after $(cut -d' ' -f1 /proc/loadavg) jobs $(grep -c ': [0-9]* s' "$d/train.log")"
done
