#!/usr/bin/env bash
# Runs every fuzz target for a while: ./fuzz/run.sh [SECONDS_EACH] [TARGET...]
# The working corpus grows in fuzz/corpus/TARGET (not committed); the seeds
# committed in fuzz/seeds/TARGET, the repo's own assets and, where present,
# the shared test data ($LIVINGSPACE_TEST_DATA, default ../shared/data) are
# read as extra corpora. Crashes land in fuzz/artifacts/TARGET.
set -euo pipefail
root="$(cd "$(dirname "$0")/.." && pwd)"
data="${LIVINGSPACE_TEST_DATA:-../shared/data}"
case "$data" in /*) ;; *) data="$root/$data" ;; esac
cd "$root/fuzz"
secs="${1:-600}"
shift || true
targets=("$@")
[ ${#targets[@]} -eq 0 ] && targets=(decode_client decode_server voice_frame avatar_vrml avatar_x3d avatar_gltf bvh world_file slide_image)
ok=()
failed=()
for t in "${targets[@]}"; do
    extra=()
    case "$t" in
        avatar_vrml) [ -d "$data/hanim_vrml" ] && extra+=("$data/hanim_vrml") ;;
        avatar_x3d) extra+=(../world/assets); [ -d "$data/hanim_x3d" ] && extra+=("$data/hanim_x3d") ;;
        avatar_gltf) [ -d "$data/vrm" ] && extra+=("$data/vrm") ;;
        bvh) [ -d "$data/bvh" ] && extra+=("$data/bvh") ;;
        world_file) extra+=(../world/assets) ;;
    esac
    mkdir -p "corpus/$t"
    echo "== $t for ${secs}s"
    # The timeout is wall time: generous, so that a loaded machine does not
    # pass a slow but finite input off as a hang.
    if cargo +nightly fuzz run "$t" "corpus/$t" "seeds/$t" "${extra[@]}" -- \
        -max_total_time="$secs" -max_len=262144 -timeout=60 -rss_limit_mb=4096 -print_final_stats=1; then
        ok+=("$t")
    else
        failed+=("$t")
    fi
done
echo "== fuzzed clean: ${ok[*]:-none}"
if [ ${#failed[@]} -gt 0 ]; then
    echo "== found something (see fuzz/artifacts): ${failed[*]}"
    exit 1
fi
