#!/usr/bin/env bash
# The main job's wake-up latency beside the machine's limit, measured the same way.
#
# Runs cyclictest (rt-tests) beside ecc-controller, at the same time and the same SCHED_FIFO
# priority, under the same load (stress-ng --cpu N, at normal priority), and prints both latency
# tables (actual wake-up - deadline, 1 ms period) and their ratio. Side by side, a stall of the
# machine (a VM's vCPU descheduled by its host) lands in both tables alike; --sequential runs
# cyclictest once before the walks instead. With --runs K the walk is repeated (each beside its
# own cyclictest) and the number that reached their duration is printed: a walk that stops early
# is a failure of the job, whatever its latency. With K > 1 a last table pools each tool's
# histograms over the runs (a per-run p99.9 rests on a few dozen samples).
#
#   scripts/rt-check.sh                       # both buses, 60 s each, stress-ng --cpu <cores>
#   scripts/rt-check.sh --load 0 --duration 20
#   scripts/rt-check.sh --bus dynamixel --runs 10
#   scripts/rt-check.sh --sequential          # cyclictest alone first, then the walks
#
# Needs root or CAP_SYS_NICE (+ CAP_IPC_LOCK) for SCHED_FIFO; without it both tools run on
# SCHED_OTHER and the comparison says so.
set -euo pipefail

bus=both
duration=60
load=$(nproc)
prio=80
runs=1
sequential=0
bin=${ECC_CONTROLLER:-}

usage() {
    sed -n '2,19p' "$0" | sed 's/^# \{0,1\}//'
    echo "options: --bus slcan|dynamixel|both  --duration S  --load N (0: idle)  --priority P  --runs K  --sequential"
    echo "         ECC_CONTROLLER=path uses that binary instead of building target/release/ecc-controller"
}

while [ $# -gt 0 ]; do
    case "$1" in
        --bus) bus=$2; shift 2 ;;
        --duration) duration=$2; shift 2 ;;
        --load) load=$2; shift 2 ;;
        --priority) prio=$2; shift 2 ;;
        --runs) runs=$2; shift 2 ;;
        --sequential) sequential=1; shift ;;
        -h|--help) usage; exit 0 ;;
        *) echo "rt-check: unknown argument $1" >&2; usage >&2; exit 2 ;;
    esac
done
case "$bus" in slcan|dynamixel) buses=$bus ;; both) buses="slcan dynamixel" ;;
    *) echo "rt-check: --bus must be slcan, dynamixel or both" >&2; exit 2 ;; esac

missing=()
command -v cyclictest >/dev/null || missing+=("cyclictest (Debian/Ubuntu package rt-tests)")
if [ "$load" != 0 ]; then command -v stress-ng >/dev/null || missing+=("stress-ng (package stress-ng)"); fi
command -v python3 >/dev/null || missing+=("python3")
if [ ${#missing[@]} -gt 0 ]; then
    printf 'rt-check: missing: %s\n' "${missing[@]}" >&2
    echo "rt-check: install with: sudo apt-get install rt-tests stress-ng" >&2
    exit 2
fi

root=$(cd "$(dirname "$0")/.." && pwd)
if [ -z "$bin" ]; then
    (cd "$root" && cargo build --release --locked --bin ecc-controller >&2)
    bin=$root/target/release/ecc-controller
fi
work=$(mktemp -d)
stress_pid=
cleanup() {
    if [ -n "$stress_pid" ]; then kill "$stress_pid" 2>/dev/null || true; wait "$stress_pid" 2>/dev/null || true; fi
    rm -rf "$work"
}
trap cleanup EXIT INT TERM

if [ "$load" != 0 ]; then
    stress-ng --cpu "$load" --quiet >/dev/null 2>&1 &
    stress_pid=$!
    sleep 2
fi
loadtext=$([ "$load" = 0 ] && echo "idle (nothing started)" || echo "stress-ng --cpu $load")
echo "rt-check: $(nproc) CPUs, $(uname -r), load: $loadtext, SCHED_FIFO $prio, ${duration} s per run"

# cyclictest: one thread, 1 ms interval, memory locked, histogram in 1 us bins up to 100 ms.
cyclic() {
    cyclictest -q -m -t 1 -p "$prio" -i 1000 -D "${duration}s" -h 100000 --histfile="$1" \
        >"$work/cyclic.out" 2>&1 || { echo "rt-check: cyclictest failed:" >&2; cat "$work/cyclic.out" >&2; return 1; }
}
if [ "$sequential" = 1 ]; then
    cyclic "$work/cyclic.hist" || exit 1
    echo "rt-check: cyclictest ran alone first; the walks follow"
else
    echo "rt-check: cyclictest runs beside each walk"
fi

reached=0
for b in $buses; do
    for k in $(seq 1 "$runs"); do
        cfg="$work/$b.toml"
        printf '[virtual_robot]\nbus = "%s"\n' "$b" >"$cfg"
        hist="$work/cyclic.hist"
        cyclic_pid=
        if [ "$sequential" = 0 ]; then
            hist="$work/cyclic.$b.$k.hist"
            cyclic "$hist" &
            cyclic_pid=$!
        fi
        set +e
        "$bin" --config "$cfg" --duration "$duration" --rt-priority "$prio" --no-log --json \
            >"$work/$b.$k.json" 2>"$work/$b.$k.err"
        code=$?
        set -e
        if [ -n "$cyclic_pid" ]; then wait "$cyclic_pid" || exit 1; fi
        python3 - "$hist" "$work/$b.$k.json" "$b" "$k" "$code" "$work/$b.$k.err" <<'EOF'
import json, sys
hist, report, bus, k, code, err = sys.argv[1:]

def quantile(counts, n, p, beyond):
    """The p-quantile of 1 us bins {us: count} out of n samples: the bin's label (cyclictest's
    reading), or `beyond` when it lies past the bins (overflows)."""
    need, acc = p * n, 0
    for us in sorted(counts):
        acc += counts[us]
        if acc >= need:
            return float(us)
    return beyond

def cyclic(path):
    counts, overflow, top = {}, 0, 0.0
    for line in open(path):
        if line.startswith("# Histogram Overflows"):
            overflow = int(line.split(":")[1].split()[0])
        elif line.startswith("# Max Latencies"):
            top = float(line.split(":")[1].split()[0])
        elif line[:1].isdigit():
            us, n = line.split()[:2]
            counts[int(us)] = int(n)
    n = sum(counts.values()) + overflow
    q = lambda p: quantile(counts, n, p, top)
    return {"n": n, "p50_us": q(0.5), "p99_us": q(0.99), "p999_us": q(0.999), "max_us": top}

c = cyclic(hist)
try:
    r = json.load(open(report))
except Exception:
    print(f"{bus} run {k}: no report (exit {code}): {open(err).read().strip()}")
    sys.exit(0)
w = dict(r["wake"])
# The loop's percentiles from its histogram, read the way cyclictest's are (the 1 us bin's
# label), so that the two tables use one convention.
if r.get("wake_histogram_us"):
    counts = {int(us): int(n) for us, n in r["wake_histogram_us"]}
    n = sum(counts.values())
    qc = lambda p: quantile(counts, n, p, w["max_us"])
    w.update(p50_us=qc(0.5), p99_us=qc(0.99), p999_us=qc(0.999), count=n)
print(f"\n{bus} run {k}: {r['stop']} after {r['elapsed']:.1f} s, {r['steps']} steps; "
      f"SCHED_FIFO {r['sched_fifo']}, mlocked {r['mlocked']}")
for warn in r.get("rt_warnings", []):
    print(f"  warning: {warn}")
print(f"  {'wake-up latency, us':<22}{'p50':>9}{'p99':>9}{'p99.9':>9}{'max':>10}{'n':>9}")
print(f"  {'cyclictest':<22}{c['p50_us']:>9.0f}{c['p99_us']:>9.0f}{c['p999_us']:>9.0f}{c['max_us']:>10.0f}{c['n']:>9}")
print(f"  {'ecc-controller':<22}{w['p50_us']:>9.0f}{w['p99_us']:>9.0f}{w['p999_us']:>9.0f}{w['max_us']:>10.0f}{w['count']:>9}")
ratio = lambda a, b: a / b if b > 0 else float("inf")
print(f"  {'ratio':<22}{ratio(w['p50_us'], c['p50_us']):>9.2f}{ratio(w['p99_us'], c['p99_us']):>9.2f}"
      f"{ratio(w['p999_us'], c['p999_us']):>9.2f}{ratio(w['max_us'], c['max_us']):>10.2f}")
print(f"  period p99 {r['period']['p99_us']:.0f} us, max {r['period']['max_us']:.0f} us; "
      f"{r['overruns']} overruns; {r['stale_ticks']} ticks with a stale joint")
EOF
        if python3 -c 'import json,sys; sys.exit(0 if json.load(open(sys.argv[1]))["normal_stop"] else 1)' "$work/$b.$k.json" 2>/dev/null; then
            reached=$((reached + 1))
        fi
    done
done
total=$(( runs * $(echo "$buses" | wc -w) ))

# Pooled over the runs: one histogram per tool and bus, as if the runs were one long one. A
# per-run p99.9 rests on a few dozen samples, and cyclictest's own tail moves between runs by
# more than any target allows; the pooled one measures the loop, not the luck of a minute.
if [ "$runs" -gt 1 ]; then
    python3 - "$work" "$sequential" $buses <<'EOF'
import glob, json, os, sys
work, sequential, buses = sys.argv[1], sys.argv[2] == "1", sys.argv[3:]

def read_cyclic(path, into):
    for line in open(path):
        if line[:1].isdigit():
            us, n = line.split()[:2]
            into[int(us)] = into.get(int(us), 0) + int(n)

def q(counts, p):
    n = sum(counts.values())
    need, acc = p * n, 0
    for us in sorted(counts):
        acc += counts[us]
        if acc >= need:
            return float(us)
    return float("nan")

print("\nrt-check: pooled over the runs (1 us bins; cyclictest's overflows above 100 ms left out)")
print(f"  {'bus':<12}{'tool':<16}{'p50':>8}{'p99':>8}{'p99.9':>8}{'n':>10}")
for bus in buses:
    cyc, ctl = {}, {}
    for rep in sorted(glob.glob(os.path.join(work, f"{bus}.*.json"))):
        k = rep.rsplit(".", 2)[-2]
        try:
            r = json.load(open(rep))
        except Exception:
            continue
        for us, n in r.get("wake_histogram_us", []):
            ctl[int(us)] = ctl.get(int(us), 0) + int(n)
        hist = os.path.join(work, "cyclic.hist" if sequential else f"cyclic.{bus}.{k}.hist")
        if os.path.exists(hist) and (not sequential or not cyc):
            read_cyclic(hist, cyc)
    if not ctl or not cyc:
        print(f"  {bus:<12}(no histograms)")
        continue
    for name, c in (("cyclictest", cyc), ("ecc-controller", ctl)):
        print(f"  {bus:<12}{name:<16}{q(c, .5):>8.0f}{q(c, .99):>8.0f}{q(c, .999):>8.0f}{sum(c.values()):>10}")
    ratio = lambda a, b: a / b if b > 0 else float("inf")
    print(f"  {bus:<12}{'ratio':<16}{ratio(q(ctl, .5), q(cyc, .5)):>8.2f}{ratio(q(ctl, .99), q(cyc, .99)):>8.2f}"
          f"{ratio(q(ctl, .999), q(cyc, .999)):>8.2f}")
EOF
fi
echo
echo "rt-check: $reached of $total walks reached their duration ($loadtext)"
[ "$reached" = "$total" ]
