#!/usr/bin/env bash
# Builds the protocol fuzzer with clang (libFuzzer + ASan + UBSan) and runs it for a bounded
# time. Usage: run_fuzz.sh CLANGXX SOURCE_DIR BUILD_DIR SECONDS
# By hand: bash tests/server/fuzz/run_fuzz.sh /usr/bin/clang++ . build-fuzz 60
set -euo pipefail
CXX=$1 SRC=$(cd "$2" && pwd) OUT=$3 SECONDS_TO_RUN=$4
mkdir -p "$OUT/corpus"
BIN="$OUT/fuzz_protocol"
SOURCES=("$SRC/tests/server/fuzz/fuzz_protocol.cpp" "$SRC/server/framing.cpp"
         "$SRC/server/jsonrpc.cpp" "$SRC/server/params.cpp" "$SRC/server/base64.cpp"
         "$SRC/core/error.cpp" "$SRC/core/geometry.cpp")
rebuild=0
[ -x "$BIN" ] || rebuild=1
for s in "${SOURCES[@]}" "$SRC"/server/detail/*.hpp; do
  [ "$s" -nt "$BIN" ] && rebuild=1
done
if [ "$rebuild" = 1 ]; then
  echo "building $BIN"
  "$CXX" -std=c++20 -O1 -g -fsanitize=fuzzer,address,undefined -fno-sanitize-recover=undefined \
    -I"$SRC" -isystem /usr/include/eigen3 "${SOURCES[@]}" -o "$BIN"
fi
# Seeds: one valid request per method shape, a batch, and junk.
cat > "$OUT/corpus/seed_plan" <<'J'
{"jsonrpc":"2.0","id":1,"method":"plan.arm","params":{"goal":{"pose":{"position":[1,2,0.8],"orientation":[0,0,0,1]},"position_tolerance":0.01},"start_state":{"base":{"x":1,"y":2,"yaw":0},"joints":{"arm_joint_1":0.1}},"allowed_collisions":[["a","b"]],"planner_id":"RRTConnect"}}
J
cat > "$OUT/corpus/seed_batch" <<'J'
[{"jsonrpc":"2.0","id":"a","method":"kin.fk","params":{"joints":[0,0,0,0,0,0]}},{"jsonrpc":"2.0","method":"collision.check","params":{"states":[{},{"base":{"position":[0,0,0]}}],"backend":"sphere"}}]
{"jsonrpc":"2.0","id":2,"method":"scene.add_object","params":{"name":"c","pose":{"position":[0,0,0]},"shapes":[{"type":"box","size":[1,1,1]},{"type":"cylinder","radius":0.1,"length":0.2}]}}
J
cat > "$OUT/corpus/seed_detect" <<'J'
{"jsonrpc":"2.0","id":3,"method":"perception.detect","params":{"color":{"encoding":"bgr8","width":1,"height":1,"data":"AAAA"},"color_intrinsics":{"width":1,"height":1,"fx":1,"fy":1,"cx":0,"cy":0},"depth":{"width":1,"height":1,"data":"AACAPw=="},"depth_intrinsics":{"width":1,"height":1,"fx":1,"fy":1,"cx":0,"cy":0}}}
{"jsonrpc":"2.0","id":4,"method":"plan.base","params":{"plant_id":"b0_p01","approach":true}}
{"jsonrpc":"2.0","id":5,"method":"world.load","params":{"spec":{"beds":{"count":2}},"seed":3}}
J
"$BIN" "$OUT/corpus" -max_total_time="$SECONDS_TO_RUN" -max_len=4096 -rss_limit_mb=2048 \
  -timeout=10 -print_final_stats=1 2>&1 | tail -n 25
