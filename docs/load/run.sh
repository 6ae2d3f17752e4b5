#!/bin/sh
# One load measurement (docs/load.md): a host and the floor in processes of
# their own, on loopback, and `livingspace load` driving first the host,
# then the same walkers against the floor.
#
#   docs/load/run.sh CLIENTS TALKERS RATE SECONDS REPORT.json [load flags...]
#
# Build first: cargo build --release --features livingspace/libopus -p livingspace \
#   --bin livingspace -p livingspace-load --example floor
# (C libopus: the mixer's tick in about two thirds of the time; needs cmake)
# HOST_FLAGS adds flags to the host (e.g. HOST_FLAGS="--session-threads 1");
# HOST_BIN runs another build's host (e.g. one saved before a change) under
# the same load.
set -eu
clients=$1 talkers=$2 rate=$3 secs=$4 report=$5
shift 5
bin=${CARGO_TARGET_DIR:-target}/release
host_port=${HOST_PORT:-7878} floor_port=${FLOOR_PORT:-7979}
logs=${TMPDIR:-/tmp}
"${HOST_BIN:-$bin/livingspace}" host --bind 127.0.0.1:$host_port --data memory \
    --world docs/load/hall.toml --capacity 2000 ${HOST_FLAGS:-} >"$logs/load-host.log" 2>&1 &
host=$!
"$bin/examples/floor" --bind 127.0.0.1:$floor_port >"$logs/load-floor.log" 2>&1 &
floor=$!
# Wait for both to exit, so that a run straight after (tests/load_goals.rs
# runs three) finds the ports free: a floor still closing made the next
# one fail to bind, and that run's load met a refused connection.
trap 'kill $host $floor 2>/dev/null; wait $host $floor 2>/dev/null || true' EXIT
sleep 1
"$bin/livingspace" load ws://127.0.0.1:$host_port/ws \
    --floor ws://127.0.0.1:$floor_port/ --floor-pid $floor \
    --clients "$clients" --talkers "$talkers" --rate "$rate" --duration "$secs" \
    --report "$report" "$@"
