#!/usr/bin/env bash
# Run the test suite as CI does: every test under the TensorFlow backend, then
# the backend-dependent tests (marker "multibackend") again under JAX and
# PyTorch. Keras fixes its backend when it is first imported, so each backend
# gets its own pytest process. Extra arguments go to every pytest run.
set -u
cd "$(dirname "$0")/.."
failed=()
KERAS_BACKEND=tensorflow python -m pytest "$@" || failed+=(tensorflow)
for backend in jax torch; do
    KERAS_BACKEND=$backend python -m pytest -m "multibackend and not slow" "$@" || failed+=("$backend")
done
if [ ${#failed[@]} -ne 0 ]; then
    echo "test runs failed under: ${failed[*]}" >&2
    exit 1
fi
echo "all backends passed: tensorflow, jax, torch"
