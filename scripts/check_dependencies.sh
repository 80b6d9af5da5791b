#!/usr/bin/env bash
# Enforces the module dependency rules of docs/ARCHITECTURE.md on #include lines.
# Exit 1 with one line per violation.
set -uo pipefail
cd "$(dirname "$0")/.."

# module -> project modules it must not include (regex alternation)
declare -A FORBIDDEN_MODULES=(
  [core]="robots|worlds|twin|planner|perception|coordinator|hardware|server|apps|bench"
  [robots]="worlds|twin|planner|perception|coordinator|hardware|server|apps|bench"
  [worlds]="twin|planner|perception|coordinator|hardware|server|apps|bench"
  [twin]="planner|perception|coordinator|hardware|server|apps|bench"
  [planner]="twin|perception|coordinator|hardware|server|apps|bench"
  [perception]="twin|planner|coordinator|hardware|server|apps|bench"
  [coordinator]="twin|hardware|server|apps|bench"
  [server]="twin|hardware|apps|bench"
  # the ROS backend: core (+ robots for limits) and its own generated messages only
  [hardware/ros]="worlds|twin|planner|perception|coordinator|server|apps|bench|hardware/ros_emulator"
  # the emulator serves the twin through the backend's message glue
  [hardware/ros_emulator]="planner|perception|coordinator|server|apps|bench"
)
# core stays free of the heavy third-party engines.
CORE_FORBIDDEN_HEADERS='<(bullet/|btBullet|Bullet|fcl/|ompl/|opencv2/|GL/|osmesa|CLI/|nlohmann/|asio)'

violations=0
for module in "${!FORBIDDEN_MODULES[@]}"; do
  [ -d "$module" ] || continue
  while IFS= read -r hit; do
    echo "dependency rule: $module must not include ${FORBIDDEN_MODULES[$module]//|/, }: $hit"
    violations=$((violations + 1))
  done < <(grep -rnE "^\s*#\s*include\s*[\"<](${FORBIDDEN_MODULES[$module]})/" "$module" \
             --include='*.cpp' --include='*.hpp' 2>/dev/null)
done
while IFS= read -r hit; do
  echo "dependency rule: core must not include Bullet/FCL/OMPL/OpenCV/GL/CLI11/json/asio: $hit"
  violations=$((violations + 1))
done < <(grep -rnE "^\s*#\s*include\s*${CORE_FORBIDDEN_HEADERS}" core --include='*.cpp' \
           --include='*.hpp' 2>/dev/null)

if ((violations)); then
  echo "$violations dependency violation(s)"
  exit 1
fi
echo "dependency rules: ok"
