#!/usr/bin/env bash
# End-to-end checks of the `fiore` command line: exit codes, JSON on stdout, error messages on
# stderr that name what was wrong. Usage: cli_test.sh <path to fiore> <scratch dir>
set -uo pipefail
FIORE="$1"
SCRATCH="$2"
rm -rf "$SCRATCH" && mkdir -p "$SCRATCH"
pass=0
fail=0

# expect <name> <exit code> <regex that stdout+stderr must match> -- command...
expect() {
  local name="$1" want="$2" pattern="$3"
  shift 4
  local out rc
  out=$("$@" 2>&1)
  rc=$?
  if [[ "$rc" == "$want" ]] && grep -qE -- "$pattern" <<<"$out"; then
    pass=$((pass + 1))
  else
    fail=$((fail + 1))
    echo "FAIL $name: exit $rc (want $want), output must match /$pattern/:"
    head -20 <<<"$out" | sed 's/^/    /'
  fi
}

expect help 0 "world" -- "$FIORE" --help
expect version 0 "^fiore [0-9]" -- "$FIORE" --version
expect no-subcommand 2 "subcommand" -- "$FIORE"
expect unknown-subcommand 2 "bogus" -- "$FIORE" bogus

# Kinematics: FK at zero, IK round trip, unreachable pose, bad numbers.
expect fk-zero 0 '"position"' -- "$FIORE" kin fk 0 0 0 0 0 0
expect fk-wrong-count 2 "6" -- "$FIORE" kin fk 0 0 0
expect fk-nan 3 "(nan|NaN|finite)" -- "$FIORE" kin fk 0 0 nan 0 0 0
expect ik-reachable 0 '"solutions"' -- "$FIORE" kin ik --xyz 0.5 0.1 0.1 --rpy 0 1.5707963 0
expect ik-unreachable 4 "out of reach" -- "$FIORE" kin ik --xyz 2 0 0
expect ik-zero-quat 3 "quaternion" -- "$FIORE" kin ik --xyz 0.5 0 0 --quat 0 0 0 0

# Worlds: generate the default, describe it, reject a malformed spec naming the field.
expect world-generate 0 "flowers" -- "$FIORE" world generate --out "$SCRATCH/world"
for f in world.json ground_truth.json floor_map.json map.png models/greenhouse.urdf; do
  if [[ -s "$SCRATCH/world/$f" ]]; then pass=$((pass + 1)); else
    fail=$((fail + 1)); echo "FAIL world-generate: $f missing or empty"; fi
done
expect world-describe-dir 0 "plants" -- "$FIORE" world describe "$SCRATCH/world"
expect world-describe-json 0 '"flowers"' -- "$FIORE" world describe --json
"$FIORE" world default-spec >"$SCRATCH/spec.json"
expect world-default-spec-roundtrip 0 "flowers" -- "$FIORE" world describe "$SCRATCH/spec.json"
sed 's/"count": *[0-9]*/"count": 0/' "$SCRATCH/spec.json" >"$SCRATCH/bad_count.json"
expect world-bad-count 3 "beds.count" -- "$FIORE" world describe "$SCRATCH/bad_count.json"
echo '{"name": "x", "beds": {' >"$SCRATCH/truncated.json"
expect world-truncated-json 3 "truncated.json" -- "$FIORE" world describe "$SCRATCH/truncated.json"
expect world-missing-spec 2 "nope.json" -- "$FIORE" world generate --spec "$SCRATCH/nope.json"

echo "cli: $pass passed, $fail failed"
[[ $fail == 0 ]]
