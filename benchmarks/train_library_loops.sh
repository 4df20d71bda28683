#!/bin/bash
# one training seed of the train library (all 18 PPO jobs), 1M steps per policy, sb3 and overlap alternating by layout
cd /work/wt/speed
export PYTHONPATH=/work/wt/speed/src MESH_PRETRAINED=/work/cache/speed/libs/nopp
for loop in sb3 overlap; do rm -rf /work/cache/speed/lt-$loop; mkdir -p /work/cache/speed/lt-$loop/cache; ln -s /work/cache/speed/trials-v1.npz /work/cache/speed/lt-$loop/cache/; ln -s /work/cache/speed/sources /work/cache/speed/lt-$loop/cache/sources; done
for lay in cramped_room asymmetric_advantages coordination_ring forced_coordination counter_circuit; do
  for loop in sb3 overlap; do
    t0=$(date +%s.%N); l0=$(cut -d' ' -f1 /proc/loadavg)
    MESH_CACHE=/work/cache/speed/lt-$loop/cache mesh train --layout $lay --protocol train --stage ppo --steps 1000000 --eval-every 0 --eval-games 0 --workers 2 --ppo loop=$loop --out /work/cache/speed/lt-$loop/lib --no-progress > /work/cache/speed/lt-$loop/$lay.log 2>&1
    t1=$(date +%s.%N); echo "$lay $loop $(echo "$t1 - $t0" | bc) s load_before $l0 load_after $(cut -d' ' -f1 /proc/loadavg) jobs $(grep -c ': [0-9]* s' /work/cache/speed/lt-$loop/$lay.log)"
  done
done
