#!/usr/bin/env bash
# Wall and CPU time of each tree's own README test command, the trees one after the other:
#
#   bash benchmarks/side_by_side.sh OUT_DIR TREE [TREE ...]
#
# Each TREE is a checkout (e.g. `git worktree add /tmp/old <commit>`); each runs the pytest part
# of the block after "<!-- tests -->" in its own README, with the Python environment that is
# active now (the project's test extras installed) and the tree first on PYTHONPATH, so one
# environment serves old and new trees. Every run gets a fresh, empty XDG_CACHE_HOME (as on
# CI's fresh machine), quiet pytest output and no .pytest_cache. The command's "&&" become ";":
# a tree that is not pip-installed fails test_init's version test, and an older command's second
# pytest must still run. One line per run goes to OUT_DIR/side_by_side.txt (start, commit,
# wall, user and system CPU, the CPU ticks the hypervisor reports as stolen, pytest's summary,
# load average), each run's output to OUT_DIR/<commit>-<HHMM>.txt.
#
# This machine's speed can drift by 2x within an hour: alternate the trees over several runs
# (old new old new ...) and compare neighbours, never one pair; run nothing else meanwhile.
set -u
if [ $# -lt 2 ]; then
    echo "usage: bash benchmarks/side_by_side.sh OUT_DIR TREE [TREE ...]" >&2
    exit 2
fi
out=$(realpath -m "$1")
shift
mkdir -p "$out"
for tree in "$@"; do
    tree=$(realpath "$tree")
    cd "$tree" || exit 1
    rev=$(git rev-parse --short HEAD)
    cmd=$(awk '$0=="<!-- tests -->"{f=1;next} f&&/^```/{if(i)exit;i=1;next} f&&i{print}' README.md |
        sed 's/.*\]" && //; s/ && /; /g')
    if [ -z "$cmd" ]; then
        echo "$tree: README.md has no test command after <!-- tests -->" >&2
        exit 1
    fi
    cache=$(mktemp -d)
    log="$out/$rev-$(date +%H%M)"
    steal0=$(awk '/^cpu /{print $9}' /proc/stat)
    start=$(date +%s.%N)
    XDG_CACHE_HOME=$cache PYTEST_ADDOPTS="-q -p no:cacheprovider" PYTHONPATH=$tree \
        /usr/bin/time -f "%e %U %S" -o "$log.time" timeout 3000 bash -c "$cmd" >"$log.txt" 2>&1
    rc=$?
    end=$(date +%s.%N)
    steal1=$(awk '/^cpu /{print $9}' /proc/stat)
    rm -rf "$cache"
    summary=$(grep -E '(passed|failed).* in [0-9.]+s' "$log.txt" | tr '\n' ' ')
    echo "$(date -d "@${start%.*}" +%H:%M) $rev rc=$rc [$cmd]" \
        "wall $(echo "$end - $start" | bc) s; time(wall user sys) $(tail -1 "$log.time");" \
        "steal $((steal1 - steal0)) ticks; $summary; load $(cut -d' ' -f1-3 /proc/loadavg)" \
        >>"$out/side_by_side.txt"
done
