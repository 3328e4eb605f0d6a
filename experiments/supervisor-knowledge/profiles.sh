#!/usr/bin/env bash
# The fitted driver profiles of the supervisor-knowledge experiment, from simulated decisions
# with fixed seeds. Usage: profiles.sh [EPISODES_PER_UNIT] (default 100: 30, 50 and 20
# episodes per 0.3, 0.5 and 0.2 of a population's weights, times EPISODES_PER_UNIT / 100).
#
# - profiles/fitted-population.toml: fitted to the decisions of the family's own population
#   (cautious 0.3, average 0.5, aggressive 0.2), each deciding by the logit (k = 1).
# - profiles/fitted-other.toml: fitted to another population (cautious 0.8, average 0.2):
#   a supervisor with a mis-specified model.
# `drivers simulate` gives every MV one profile's parameters: the family's per-vehicle
# spread is not in the simulated decisions, only the population's mixture is.
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
unit="${1:-100}"
data="$here/data"
mkdir -p "$data" "$here/profiles"

simulate() {  # NAME PROFILE WEIGHT SEED
  local episodes=$(( (unit * $3 + 99) / 100 ))
  mixed-traffic drivers simulate --profile "$2" --scenario "$here/family.toml" --noise 1.0 \
    --episodes "$episodes" --seed "$4" --quiet --out "$data/$1-$2.csv"
}

pool() {  # OUT CSV...: one header, every file's rows
  local out="$1"; shift
  head -n 1 "$1" > "$out"
  for csv in "$@"; do tail -n +2 "$csv" >> "$out"; done
}

simulate population cautious 30 1000
simulate population average 50 2000
simulate population aggressive 20 3000
pool "$data/population.csv" "$data"/population-{cautious,average,aggressive}.csv
mixed-traffic drivers fit "$data/population.csv" --seed 0 --quiet \
  --out "$here/profiles/fitted-population.toml" --json "$data/fitted-population.json"

simulate other cautious 80 4000
simulate other average 20 5000
pool "$data/other.csv" "$data"/other-{cautious,average}.csv
mixed-traffic drivers fit "$data/other.csv" --seed 0 --quiet \
  --out "$here/profiles/fitted-other.toml" --json "$data/fitted-other.json"
