#!/usr/bin/env bash
# Regenerates crossplay.md: the committed chase expert's predators and prey against
# scripted, random, idle, pursuit and flee players, at four mobility ratios, 300 episodes
# each from the same random initial states (seed 0). Run from the repository's root:
#     bash results/expert_chase/crossplay.sh
set -euo pipefail
dqaas="${DQAAS:-target/release/dqaas}"
out=results/expert_chase/crossplay.md
{
  echo "| ratio | predators | prey | capture | predator exit | prey exit | time-out | mean length |"
  echo "|---|---|---|---|---|---|---|---|"
  for r in 1.2 1.1 1.0 0.8; do
    for pair in "expert expert" "expert scripted" "expert random" "expert idle" "expert flee" \
                "scripted expert" "pursuit expert" "random expert"; do
      set -- $pair
      "$dqaas" expert play --predators "$1" --prey "$2" --ratio "$r" --json | python3 -c "
import json, sys
j = json.load(sys.stdin)
print(f\"| $r | $1 | $2 | {j['capture']:.2f} | {j['predator_exit']:.2f} | {j['prey_exit']:.2f} | {j['timeout']:.2f} | {j['mean_length']:.1f} |\")"
    done
  done
} > "$out"
echo "wrote $out"
