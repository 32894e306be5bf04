#!/usr/bin/env bash
# Install everything the tests need (Debian packages too, when run as root on Debian) and run them.
set -euo pipefail
cd "$(dirname "$0")/.."
if [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null 2>&1 && [ -n "${MICRODISK_APT:-1}" ]; then
  pkgs=""
  for p in $(cat scripts/debian-packages.txt 2>/dev/null | grep -v '^#'); do
    dpkg -s "$p" >/dev/null 2>&1 || pkgs="$pkgs $p"
  done
  if [ -n "$pkgs" ]; then
    apt-get update -qq && apt-get install -y -qq --no-install-recommends $pkgs >/dev/null
  fi
fi
python -m pip install -q -e ".[test]"
python -m ruff check .
python -m pytest -q "$@"
