#!/bin/sh
# The cluster's load figure (docs/cluster.md, "Load"): the same load spread
# over three hosts of one zone (a nats-server with JetStream, three
# `livingspace host --cluster` processes), then against one host alone,
# all on loopback, `livingspace load` driving both.
#
#   docs/load/run-cluster.sh CLIENTS TALKERS RATE SECONDS OUTDIR [load flags...]
#
# Writes OUTDIR/three.json and OUTDIR/one.json. Build first:
# cargo build --release --bin livingspace. HOST_FLAGS adds flags to every
# host; NATS_PORT (4333) and BASE_PORT (7880) move the ports.
set -eu
clients=$1 talkers=$2 rate=$3 secs=$4 out=$5
shift 5
bin=${CARGO_TARGET_DIR:-target}/release
logs=${TMPDIR:-/tmp}
nats_port=${NATS_PORT:-4333} base=${BASE_PORT:-7880}
mkdir -p "$out"
js=$(mktemp -d)
pids=
trap 'kill $pids 2>/dev/null || true; rm -rf "$js"' EXIT
nats-server -a 127.0.0.1 -p "$nats_port" -js -sd "$js" >"$logs/load-nats.log" 2>&1 &
pids="$pids $!"
sleep 1
hosts=
for i in 1 2 3; do
    "$bin/livingspace" host --bind 127.0.0.1:$((base + i)) --data memory \
        --world docs/load/hall.toml --capacity 2000 \
        --cluster nats://127.0.0.1:$nats_port --host-id "h$i" ${HOST_FLAGS:-} \
        >"$logs/load-host$i.log" 2>&1 &
    hosts="$hosts $!"
done
pids="$pids $hosts"
sleep 2
"$bin/livingspace" load ws://127.0.0.1:$((base + 1))/ws \
    --also ws://127.0.0.1:$((base + 2))/ws --also ws://127.0.0.1:$((base + 3))/ws \
    --clients "$clients" --talkers "$talkers" --rate "$rate" --duration "$secs" \
    --report "$out/three.json" "$@"
kill $hosts
sleep 1
"$bin/livingspace" host --bind 127.0.0.1:$((base + 4)) --data memory \
    --world docs/load/hall.toml --capacity 2000 ${HOST_FLAGS:-} \
    >"$logs/load-host-alone.log" 2>&1 &
pids="$pids $!"
sleep 1
"$bin/livingspace" load ws://127.0.0.1:$((base + 4))/ws \
    --clients "$clients" --talkers "$talkers" --rate "$rate" --duration "$secs" \
    --report "$out/one.json" "$@"
