#!/usr/bin/env bash
# The lock file requirements/lock-py311.txt: every dependency of tetherbar, direct and
# transitive, with all extras, pinned for CPython 3.11 on x86-64 Linux.
#
#   requirements/lock.sh refresh   rewrite the lock: a throw-away venv, the newest release of
#                                  everything pyproject.toml admits, then `pip freeze`
#   requirements/lock.sh check     exit 1 if the lock was made for other dependency lists than
#                                  pyproject.toml's, or if $PYTHON is not a Python 3.11
#   requirements/lock.sh diff VENV print each package whose version in VENV differs from the
#                                  lock's, or that only one of them has
#
# `make lock` and `make venv` call these. PYTHON (default python3) is the interpreter used.
set -euo pipefail

root=$(cd "$(dirname "$0")/.." && pwd)
lock="$root/requirements/lock-py311.txt"
PYTHON=${PYTHON:-python3}
extras="dev,all,docs"

# A digest of what the lock depends on in pyproject.toml: the dependency lists, the extras,
# requires-python and the build requirements (not the tool settings, which change often).
deps_digest() {
  "$PYTHON" - "$root/pyproject.toml" <<'PY'
import hashlib, json, sys, tomllib
with open(sys.argv[1], "rb") as f:
    doc = tomllib.load(f)
project = doc["project"]
keys = {
    "dependencies": project.get("dependencies", []),
    "optional-dependencies": project.get("optional-dependencies", {}),
    "requires-python": project.get("requires-python", ""),
    "build-system.requires": doc.get("build-system", {}).get("requires", []),
}
print(hashlib.sha256(json.dumps(keys, sort_keys=True).encode()).hexdigest()[:16])
PY
}

require_py311() {
  local found="not found"
  if command -v "$PYTHON" >/dev/null 2>&1; then
    found=$("$PYTHON" --version 2>&1)
  fi
  if ! "$PYTHON" -c 'import sys; sys.exit(sys.version_info[:2] != (3, 11))' 2>/dev/null; then
    echo "$0: PYTHON=$PYTHON is $found; the lock is for Python 3.11: set PYTHON to a" \
      "python3.11" >&2
    exit 1
  fi
}

refresh() {
  require_py311
  tmp=$(mktemp -d)
  trap 'rm -rf "$tmp"' EXIT
  # PyPI alone decides: no pip config file (extra indexes, find-links, constraints of this
  # machine), so the lock names only releases that any machine can download.
  # An index set with PIP_INDEX_URL (a mirror of PyPI) is kept.
  export PIP_CONFIG_FILE=/dev/null
  unset PIP_FIND_LINKS PIP_EXTRA_INDEX_URL PIP_CONSTRAINT PIP_REQUIREMENT PIP_NO_INDEX
  "$PYTHON" -m venv "$tmp/venv"
  local py="$tmp/venv/bin/python"
  "$py" -m pip install --quiet --upgrade pip setuptools wheel
  "$py" -m pip install --quiet --no-build-isolation -e "$root[$extras]"
  "$py" -m pip check
  {
    echo "# Every dependency of tetherbar, direct and transitive, extras $extras, pinned."
    echo "# Made by \`make lock\` (requirements/lock.sh refresh) on $(date -u +%Y-%m-%d) with"
    echo "# $("$py" --version) on $(uname -s) $(uname -m): the newest releases on PyPI that"
    echo "# pyproject.toml admits, then \`pip freeze --all --exclude-editable\`."
    echo "# Install with: pip install -c requirements/lock-py311.txt -e '.[$extras]'"
    echo "# pyproject-deps-digest: $(deps_digest)"
    "$py" -m pip freeze --all --exclude-editable | LC_ALL=C sort -f -t= -k1,1
  } >"$lock.tmp"
  mv "$lock.tmp" "$lock"
  echo "wrote $lock ($(grep -vc '^#' "$lock") packages)"
}

check() {
  require_py311
  local want have
  want=$(deps_digest)
  have=$(sed -n 's/^# pyproject-deps-digest: //p' "$lock")
  if [ "$want" != "$have" ]; then
    echo "$0: requirements/lock-py311.txt was made for other dependency lists than" \
      "pyproject.toml's (digest $have, now $want): run \`make lock\`" >&2
    exit 1
  fi
}

diff_venv() {
  local venv=${1:?usage: $0 diff VENV}
  "$venv/bin/python" -m pip freeze --all --exclude-editable | "$PYTHON" -c '
import re, sys

def pins(lines):
    out = {}
    for line in lines:
        m = re.match(r"^([A-Za-z0-9._-]+)==(\S+)", line)
        if m:
            out[re.sub(r"[-_.]+", "-", m[1]).lower()] = m[2]
    return out

with open(sys.argv[1]) as f:
    lock = pins(f)
venv = pins(sys.stdin)
rows = [
    f"{name}: lock {lock.get(name, None)}, {sys.argv[2]} {venv.get(name, None)}"
    for name in sorted(lock.keys() | venv.keys())
    if lock.get(name) != venv.get(name)
]
print("\n".join(rows) if rows else f"{sys.argv[2]} has exactly the versions of the lock")
' "$lock" "$venv"
}

case "${1:-}" in
  refresh) refresh ;;
  check) check ;;
  diff) diff_venv "${2:-}" ;;
  *) echo "usage: $0 refresh|check|diff VENV" >&2; exit 2 ;;
esac
