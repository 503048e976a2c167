#!/usr/bin/env bash
# Run one tier of the test suite on the three Keras backends, as CI does.
#
#   bash tests/run_all_backends.sh [TIER] [PYTEST ARGS...]
#
# TIER is "default" (the default: the tests marked neither large nor
# extra_large), "large" or "extra_large" (conftest.py). Every test of the tier
# runs under TensorFlow; those marked "multibackend" run again under JAX and
# PyTorch. Keras fixes its backend when it is first imported, so each backend
# gets its own pytest process. Each run lists its 25 slowest tests, so that a
# test that outgrows its tier shows. Further arguments go to every pytest run.
set -u
cd "$(dirname "$0")/.."
tier=default
case "${1:-}" in
    default|large|extra_large) tier=$1; shift ;;
esac
case $tier in
    default) select="not large and not extra_large"; options=() ;;
    large) select="large"; options=(--run-large) ;;
    extra_large) select="extra_large"; options=(--run-extra-large) ;;
esac
failed=()
run() {
    local backend=$1 markers=$2
    shift 2
    echo "== $tier tier, $backend backend ($(date -u +%H:%M:%S))"
    KERAS_BACKEND=$backend python -m pytest -m "$markers" --durations=25 "${options[@]}" "$@"
    local status=$?
    # Exit 5: no test of this tier depends on the backend.
    if [ $status -ne 0 ] && [ $status -ne 5 ]; then
        failed+=("$backend")
    fi
}
run tensorflow "$select" "$@"
for backend in jax torch; do
    run "$backend" "multibackend and ($select)" "$@"
done
if [ ${#failed[@]} -ne 0 ]; then
    echo "$tier tier failed under: ${failed[*]}" >&2
    exit 1
fi
echo "$tier tier passed on all backends: tensorflow, jax, torch"
