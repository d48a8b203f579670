#!/usr/bin/env bash
# The one command that runs every test of uavdiag on a fresh machine.
# It installs what the tests need (pymavlink + numpy in a local venv, systemd
# for `systemd-analyze verify`), then runs clippy, the Rust tests and the
# Python interop tests.
set -euo pipefail
cd "$(dirname "$0")"

# Python side: a real MAVLink implementation nobody here wrote, and NumPy for
# the independent reference of the forward pass.
if [ ! -x .venv/bin/python ]; then
  python3 -m venv .venv
fi
.venv/bin/python -m pip install --quiet --disable-pip-version-check -r tests/python/requirements.txt
export UAVDIAG_PYTHON="$PWD/.venv/bin/python"

# systemd-analyze, to verify the shipped unit file.
if ! command -v systemd-analyze >/dev/null 2>&1; then
  if command -v apt-get >/dev/null 2>&1 && [ "$(id -u)" = 0 ]; then
    (apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq systemd >/dev/null) \
      || echo "warning: could not install systemd; the unit-file test will fail" >&2
  fi
fi

# A cold CI checkout gains nothing from incremental caches (1 GB more disk).
export CARGO_INCREMENTAL="${CARGO_INCREMENTAL:-0}"

cargo fmt --all -- --check
cargo clippy --all-targets --locked -- -D warnings
cargo test --locked "$@"
