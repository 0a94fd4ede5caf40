#!/usr/bin/env bash
# Crash safety of `elast reproduce`: a run killed with SIGKILL at random
# points and resumed must end with the same records as one that was never
# interrupted (every field but the timings).
#
#   scripts/kill-resume-check.sh [KILLS] [WORK_DIR]
#
# KILLS (default 10) SIGKILLs, each at a random moment of a resumed run
# (half of them in its first 15 s, where collection and training run). A
# resumed run that finishes before its kill is compared with the
# uninterrupted one and the killed folder starts over, so every one of the
# KILLS lands in a running process. A small quick grid (block-s, ELAST and
# Random, 2 cases) keeps it short.
set -euo pipefail
kills="${1:-10}"
work="${2:-$(mktemp -d)}"
mkdir -p "$work"
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
elast="$root/target/release/elast"
[ -x "$elast" ] || (cd "$root" && cargo build --release -p elast-cli)
args=(reproduce --quick --env block-s --seeds 0 --methods elast,random --cases 2 --episodes 40)

# Same cells (but the timings) in both folders, and no temporary file left.
compare() {
  python3 - "$work/whole" "$work/killed" <<'PY'
import json, pathlib, sys
a, b = (pathlib.Path(p) for p in sys.argv[1:3])
def cells(root):
    out = {}
    for p in sorted((root / "runs").glob("*/seed*/eval/*/*.json")):
        if p.name.endswith(".record.json"):
            continue
        c = json.loads(p.read_text())
        c.pop("train_seconds", None)
        for e in c["episodes"]:
            e.pop("planning_seconds", None)
        out[str(p.relative_to(root))] = c
    return out
ca, cb = cells(a), cells(b)
assert ca, "no cells in the uninterrupted run"
assert ca.keys() == cb.keys(), f"cells differ: {sorted(ca.keys() ^ cb.keys())}"
bad = [k for k in ca if ca[k] != cb[k]]
assert not bad, f"records differ: {bad}"
tmp = [str(p) for p in b.rglob("*.tmp")]
assert not tmp, f"temporary files left: {tmp}"
print(f"same {len(ca)} cells as the uninterrupted run; no temporary files left")
PY
}

echo "uninterrupted run into $work/whole"
began=$(date +%s)
"$elast" "${args[@]}" --out "$work/whole" > "$work/whole.log" 2>&1
took=$(( $(date +%s) - began ))
echo "took ${took} s"

rm -rf "$work/killed"
early=$(( took < 15 ? (took > 1 ? took : 2) : 15 ))
landed=0
restarts=0
while [ "$landed" -lt "$kills" ]; do
  if [ "$landed" -lt $(( (kills + 1) / 2 )) ]; then
    delay=$(( 1 + RANDOM % early ))
  else
    delay=$(( 1 + RANDOM % (took > 1 ? took : 2) ))
  fi
  set +e
  # In a subshell that exits by itself (not exec-ed into timeout), so the
  # shell prints no "Killed" notice.
  (timeout -s KILL "$delay" "$elast" "${args[@]}" --out "$work/killed" >> "$work/killed.log" 2>&1; exit $?) 2>/dev/null
  rc=$?
  set -e
  if [ "$rc" -eq 137 ]; then
    landed=$(( landed + 1 ))
    echo "kill $landed: SIGKILL after ${delay} s"
  elif [ "$rc" -eq 0 ]; then
    echo "the resumed run finished within ${delay} s:"
    compare
    restarts=$(( restarts + 1 ))
    if [ "$restarts" -gt $(( 3 * kills )) ]; then
      echo "runs finish before their kills ($restarts restarts): too short to kill"
      exit 1
    fi
    echo "starting the killed folder over"
    rm -rf "$work/killed"
  else
    echo "a resumed run failed (exit $rc); see $work/killed.log"
    exit 1
  fi
done
echo "resuming to the end"
"$elast" "${args[@]}" --out "$work/killed" >> "$work/killed.log" 2>&1
compare
