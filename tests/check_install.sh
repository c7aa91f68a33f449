#!/usr/bin/env bash
# A user's install, as `make check-install` runs it: the wheel built from a copy of this
# checkout (so no stale build/ folder can leak into it), installed with pip (not editable) into
# a fresh venv, then every subcommand run from another working folder, so the models come from
# the installed package data and nothing from the checkout is importable:
#   --version; simulate on every diagrams/*.yaml (3 steps); sweep; analyse --quick and --basin;
#   campaign --trials 2 on diagrams/campaigns/rod_3d_policies.yaml; draw to a .dot; simulate
#   --lcm-log and --ros2-bag, replay of both, station and controller alone (memq://).
# PYTHON names the interpreter (default python3). Exits non-zero at the first failure.
set -euo pipefail
repo=$(cd "$(dirname "$0")/.." && pwd)
python=${PYTHON:-python3}
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT

mkdir "$tmp/src"
if git -C "$repo" rev-parse --git-dir >/dev/null 2>&1; then
  # The tracked files and the untracked ones git does not ignore, as they are in the work tree.
  (cd "$repo" && git ls-files -z --cached --others --exclude-standard | xargs -0 -r sh -c \
    'for f; do [ -e "$f" ] && printf "%s\0" "$f"; done' sh | tar --null -T - -cf -) | tar -xf - -C "$tmp/src"
else
  cp -R "$repo/." "$tmp/src"
fi
"$python" -m venv "$tmp/venv"
"$tmp/venv/bin/pip" install --quiet --upgrade pip
"$tmp/venv/bin/pip" wheel --quiet --no-deps -w "$tmp/wheel" "$tmp/src"
"$tmp/venv/bin/pip" install --quiet "$tmp"/wheel/*.whl
ps="$tmp/venv/bin/partial-servo"
diagrams="$tmp/src/diagrams"
mkdir "$tmp/work" && cd "$tmp/work"

run() { echo "check-install: partial-servo $*"; "$ps" --quiet "$@"; }
need() { for f; do test -s "$f" || { echo "check-install: $f was not written"; exit 1; }; done; }

"$ps" --version
for path in "$diagrams"/*.yaml; do
  name=$(basename "$path" .yaml)
  run simulate "$path" --set stop.max_steps=3 --out "out/$name"
  need "out/$name/summary.json" "out/$name/trajectory.csv" "out/$name/manifest.json"
done
run sweep "$diagrams/point_2d.yaml" --param controller.lam --values 0.3,0.6 --out out/sweep
need out/sweep/sweep.csv out/sweep/fig4.png out/sweep/manifest.json
run analyse "$diagrams/rod_3d.yaml" --quick --out out/analysis
need out/analysis/analysis.json out/analysis/manifest.json
run analyse "$diagrams/point_2d.yaml" --basin X,Z --grid 60 --check 2 --out out/basin
need out/basin/basin.png out/basin/basin.csv out/basin/basin.json out/basin/manifest.json
# One campaign file: every file takes the same path through the wheel (its 2 workers import it).
run campaign "$diagrams/campaigns/rod_3d_policies.yaml" --trials 2 --workers 2 --out out/campaign
need out/campaign/results.csv out/campaign/report.json
run draw "$diagrams/rod_3d.yaml" --out out/rod_3d.dot
need out/rod_3d.dot
# The LCM seam: a recorded run over memq:// and its replay; the station and the controller alone
# stop (exit 1, one line) when nobody talks on this process's memq:// bus.
run simulate "$diagrams/rod_insertion.yaml" --set stop.max_steps=3 --lcm-log out/run.lcmlog --ros2-bag out/run_bag
need out/run.lcmlog out/run_bag/metadata.yaml
run replay "$diagrams/rod_insertion.yaml" out/run.lcmlog --out out/replay
need out/replay/replay.csv out/replay/replay.png out/replay/replay.json
run replay "$diagrams/rod_insertion.yaml" out/run_bag --out out/replay_bag
need out/replay_bag/replay.csv
for side in station controller; do
  status=0
  "$ps" --quiet "$side" "$diagrams/rod_insertion.yaml" --timeout 0.2 2>"$tmp/side.err" || status=$?
  if [[ $status != 1 || $(wc -l <"$tmp/side.err") != 1 ]] || ! grep -q '^partial-servo: error: no ' "$tmp/side.err"; then
    echo "check-install: $side alone did not stop with exit 1 and one line:"; cat "$tmp/side.err"; exit 1
  fi
done
echo "check-install: the installed wheel ran every subcommand from $tmp/work ($("$tmp/venv/bin/python" -c \
  'import sys, importlib.metadata as m; print("Python %d.%d.%d," % sys.version_info[:3], "drake", m.version("drake"))'))"
