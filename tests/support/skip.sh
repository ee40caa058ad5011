# Sourced by the shell tests that need the reference data or the shared tools:
# skip MESSAGE exits 77 (ctest's SKIP_RETURN_CODE), or fails under CI=true.
skip() {
  if [ "${CI:-}" = true ]; then
    echo "FAIL (CI=true): $*" >&2
    exit 1
  fi
  echo "SKIP: $*" >&2
  exit 77
}
