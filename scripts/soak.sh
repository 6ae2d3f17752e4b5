#!/usr/bin/env bash
# Soak: a host under a changing crowd for a long while, its memory watched.
#
#   scripts/soak.sh [SECONDS] [CROWD]        (default 600 s, 12 at once)
#
# Builds the release binary, starts `livingspace host` on a free port with a
# fresh store, and keeps CROWD `livingspace join` bots in the zone, each
# staying 5-40 s then leaving and being replaced: walking on circles and
# lines or standing, half of them talking (sine voices), a third acting on
# the slideboard and the chairs by script. Every 5 s it reads the host's
# resident memory (VmRSS, /proc) into soak.csv. At the end it prints the
# joins, the failed joins, and the memory growth from the first minute's
# end to the last minute, and fails when that growth is 10% or more (or a
# join failed or reported an error, or the host died).
set -euo pipefail
cd "$(dirname "$0")/.."
secs="${1:-600}"
crowd="${2:-12}"
out="${SOAK_DIR:-target/soak}"
rm -rf "$out" && mkdir -p "$out/reports"

cargo build --release --quiet
bin="${CARGO_TARGET_DIR:-target}/release/livingspace"

port=$(python3 -c 'import socket; s=socket.socket(); s.bind(("127.0.0.1",0)); print(s.getsockname()[1])')
"$bin" host --bind "127.0.0.1:$port" --data "$out/data" > "$out/host.log" 2>&1 &
host=$!
trap 'kill $(jobs -p) 2>/dev/null || true' EXIT
for _ in $(seq 50); do
    grep -q "listening\|serving\|http://" "$out/host.log" 2>/dev/null && break
    sleep 0.2
done
url="ws://127.0.0.1:$port/ws"

cat > "$out/board.script" <<'EOF'
1 slide next
2 stroke 0.1,0.1 0.5,0.4 0.9,0.9
3 sit
6 stand
7 wave
8 touch board.prev
9 nod
EOF

start=$(date +%s)
joins=0
failed=0
echo "t_s,rss_kb,members" > "$out/soak.csv"
next_sample=0
declare -A bots=()
while :; do
    now=$(( $(date +%s) - start ))
    [ "$now" -ge "$secs" ] && break
    kill -0 "$host" 2>/dev/null || { echo "soak: the host died"; tail -20 "$out/host.log"; exit 1; }
    # Reap the bots that left, counting the ones that failed.
    for pid in "${!bots[@]}"; do
        if ! kill -0 "$pid" 2>/dev/null; then
            if ! wait "$pid"; then
                failed=$((failed + 1))
                echo "soak: join ${bots[$pid]} failed" >&2
            fi
            unset "bots[$pid]"
        fi
    done
    while [ "${#bots[@]}" -lt "$crowd" ]; do
        joins=$((joins + 1))
        stay=$((5 + RANDOM % 36))
        x=$(( RANDOM % 9 - 4 )); z=$(( RANDOM % 9 - 4 ))
        case $((RANDOM % 3)) in
            0) drive="circle:1.$((RANDOM % 9)):1.$((RANDOM % 5))" ;;
            1) drive="line:0.$((5 + RANDOM % 5))" ;;
            *) drive="still" ;;
        esac
        args=(join "$url" --name "bot$joins" --drive "$drive" --start="$x,$z" --duration "$stay"
              --report "$out/reports/bot$joins.json")
        if [ $((joins % 2)) -eq 0 ]; then args+=(--mic "sine:$((200 + RANDOM % 600))" --speaker none); fi
        if [ $((joins % 3)) -eq 0 ]; then args+=(--script "$out/board.script"); fi
        "$bin" "${args[@]}" > "$out/reports/bot$joins.log" 2>&1 &
        bots[$!]="bot$joins"
    done
    if [ "$now" -ge "$next_sample" ]; then
        rss=$(awk '/^VmRSS/ {print $2}' "/proc/$host/status")
        echo "$now,$rss,${#bots[@]}" >> "$out/soak.csv"
        next_sample=$((now + 5))
    fi
    sleep 0.5
done
for pid in "${!bots[@]}"; do kill "$pid" 2>/dev/null || true; done
kill -INT "$host"; wait "$host" || true

python3 - "$out/soak.csv" "$secs" "$joins" "$failed" "$out/reports" <<'EOF'
import csv, glob, json, statistics, sys
path, secs, joins, failed = sys.argv[1], int(sys.argv[2]), int(sys.argv[3]), int(sys.argv[4])
reports = [json.load(open(f)) for f in glob.glob(sys.argv[5] + "/*.json")]
errors = sum(len(r["errors"]) for r in reports)
voice_in = sum(r["voice"]["frames_received"] for r in reports)
voice_out = sum(r["voice"]["frames_sent"] for r in reports)
acts = [a for r in reports for a in r["actions"]]
applied = sum(a["result"] == "applied" for a in acts)
rows = [(int(r["t_s"]), int(r["rss_kb"])) for r in csv.DictReader(open(path))]
first = [kb for t, kb in rows if 60 <= t < 90] or [rows[len(rows) // 2][1]]
last = [kb for t, kb in rows if t >= secs - 60]
base, end, peak = statistics.median(first), statistics.median(last), max(kb for t, kb in rows if t >= 60)
growth = (end - base) / base * 100
print(f"soak: {secs} s, {joins} joins, {failed} failed, {len(reports)} reports, {errors} errors reported")
print(f"voice: {voice_out} frames sent, {voice_in} mixed frames received; "
      f"actions: {applied} of {len(acts)} applied (the rest refused by the room's rules)")
print(f"host RSS: at 1 min {base/1024:.1f} MiB, last minute {end/1024:.1f} MiB (median), "
      f"peak after 1 min {peak/1024:.1f} MiB; growth {growth:+.1f}% (goal < 10%)")
sys.exit(0 if growth < 10 and failed == 0 and errors == 0 else 1)
EOF
