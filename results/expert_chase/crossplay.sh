#!/usr/bin/env bash
# Regenerates crossplay.md: the committed chase expert's predators and prey against
# scripted, random, idle, pursuit and flee players, at four mobility ratios, then the
# experts trained at source ratios 0.8 and 1.0 (source_ratio_*_5m/, trained by
#     dqaas expert chase --steps 5000000 --ratio R --out results/expert_chase/source_ratio_R_5m --install /tmp/experts
# ) at their own ratio; 300 episodes each from the same random initial states (seed 0).
# Run from the repository's root:
#     bash results/expert_chase/crossplay.sh
set -euo pipefail
dqaas="${DQAAS:-target/release/dqaas}"
out=results/expert_chase/crossplay.md
{
  echo "| ratio | predators | prey | capture | predator exit | prey exit | time-out | mean length |"
  echo "|---|---|---|---|---|---|---|---|"
  row() { # ratio predators prey label [--expert FILE]
    local r=$1 p=$2 q=$3 label=$4
    shift 4
    "$dqaas" expert play --predators "$p" --prey "$q" --ratio "$r" --json "$@" | python3 -c "
import json, sys
j = json.load(sys.stdin)
print(f\"| $r | $label | {j['capture']:.2f} | {j['predator_exit']:.2f} | {j['prey_exit']:.2f} | {j['timeout']:.2f} | {j['mean_length']:.1f} |\")"
  }
  pairs=("expert expert" "expert scripted" "expert random" "expert idle" "expert flee"
         "scripted expert" "pursuit expert" "random expert")
  for r in 1.2 1.1 1.0 0.8; do
    for pair in "${pairs[@]}"; do
      set -- $pair
      row "$r" "$1" "$2" "$1 | $2"
    done
  done
  for r in 1.0 0.8; do
    file=results/expert_chase/source_ratio_${r}_5m/expert.bpk
    [ -f "$file" ] || continue
    for pair in "${pairs[@]}"; do
      set -- $pair
      row "$r" "$1" "$2" "${1/expert/expert@$r} | ${2/expert/expert@$r}" --expert "$file"
    done
  done
} > "$out"
echo "wrote $out"
