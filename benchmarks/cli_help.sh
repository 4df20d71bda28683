#!/bin/bash
# CPU seconds (user + sys, GNU time) of a few `mesh` command lines under two source trees, the two
# alternating, 5 rounds, medians side by side with their ratio:
#   benchmarks/cli_help.sh OLD_SRC NEW_SRC      (e.g. `git archive REV src | tar -x -C /tmp/old`: /tmp/old/src)
set -e
old_src=$(realpath "$1"); new_src=$(realpath "$2")
for args in "--help" "evaluate --help" "train --help" "study analyze --help" "data list"; do
  old=(); new=()
  for _ in 1 2 3 4 5; do
    for which in old new; do
      src=$([ $which = old ] && echo "$old_src" || echo "$new_src")
      t=$(PYTHONPATH=$src command time -f "%U %S" python -m mesh $args 2>&1 >/dev/null | tail -1 | awk '{printf "%.2f", $1+$2}')
      if [ $which = old ]; then old+=("$t"); else new+=("$t"); fi
    done
  done
  mo=$(printf "%s\n" "${old[@]}" | sort -n | sed -n 3p); mn=$(printf "%s\n" "${new[@]}" | sort -n | sed -n 3p)
  printf "mesh %-24s %5s -> %5s  (x%.1f)\n" "$args" "$mo" "$mn" "$(echo "$mo / $mn" | bc -l)"
done
echo "load average: $(cut -d' ' -f1-3 /proc/loadavg)"
