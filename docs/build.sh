#!/usr/bin/env bash
# Build the documentation site into build/site/ with `mkdocs build --strict`.
#
# 1. Fetch KaTeX at a pinned version and checksum from the npm registry (`npm pack`, cached in
#    build/docs-vendor/) and unpack its dist files, which the site serves itself: the maths
#    renders offline. docs/hooks/build_hooks.py adds them to the site and writes cli.md.
# 2. mkdocs build --strict: a broken link, a missing reference or a docstring warning fails.
#    The hooks run the tutorials (docs/tutorials/NN_name.py, about 30 s in all) into
#    build/docs-tutorials/ and add their figures to the site; a tutorial that fails fails too.
# 3. Fail if any built page loads a script, stylesheet or font from a remote server.
#
# Usage: docs/build.sh            (PYTHON=path/to/python to use another environment)
set -euo pipefail
cd "$(dirname "$0")/.."
PYTHON=${PYTHON:-.venv/bin/python}
KATEX_VERSION=0.19.1
KATEX_SHA512=jG8uKntjSEcm2EpQOh0XturpPuuC9r3Sq5HLHdsFdWZT27E672SF19QEi+of0/YeOy15lDgRhKvr5614uRrEfA==
VENDOR=build/docs-vendor
SITE=build/site
TARBALL=$VENDOR/katex-$KATEX_VERSION.tgz

mkdir -p "$VENDOR"
if [ ! -f "$TARBALL" ]; then
  command -v npm >/dev/null || { echo "docs/build.sh: npm is needed to fetch katex@$KATEX_VERSION" >&2; exit 2; }
  npm pack --silent --pack-destination "$VENDOR" "katex@$KATEX_VERSION" >/dev/null
fi
"$PYTHON" - "$TARBALL" "$KATEX_SHA512" <<'PY'
import base64, hashlib, sys
path, expected = sys.argv[1], sys.argv[2]
got = base64.b64encode(hashlib.sha512(open(path, "rb").read()).digest()).decode()
if got != expected:
    sys.exit(f"docs/build.sh: {path}: sha512 {got[:20]}... is not the pinned {expected[:20]}...")
PY
rm -rf "$VENDOR/assets" "$VENDOR/unpack"
mkdir -p "$VENDOR/unpack" "$VENDOR/assets/katex/contrib"
tar -xzf "$TARBALL" -C "$VENDOR/unpack"
dist=$VENDOR/unpack/package/dist
cp "$dist/katex.min.js" "$dist/katex.min.css" "$VENDOR/assets/katex/"
cp "$dist/contrib/auto-render.min.js" "$VENDOR/assets/katex/contrib/"
cp -r "$dist/fonts" "$VENDOR/assets/katex/fonts"
cp "$VENDOR/unpack/package/LICENSE" "$VENDOR/assets/katex/LICENSE.txt"
rm -rf "$VENDOR/unpack"

NO_MKDOCS_2_WARNING=1 TETHERBAR_DOCS_VENDOR=$VENDOR "$PYTHON" -m mkdocs build --strict --clean --site-dir "$SITE"

# Nothing loaded from a remote server: no <script src="http...">, no <link href="http..."> of a
# stylesheet, icon or font, no CSS url(http...) or @import of a remote file.
remote=$(grep -rEoi --include='*.html' \
           '<script[^>]*src="(https?:)?//[^"]*"|<link[^>]*href="(https?:)?//[^"]*"' "$SITE" \
         | grep -Ei 'stylesheet|preload|preconnect|icon|font|<script' || true)
remote_css=$(grep -rEoi --include='*.css' 'url\((["'"'"'])?(https?:)?//[^)]*\)|@import[^;]*https?://[^;]*' \
               "$SITE" || true)
if [ -n "$remote$remote_css" ]; then
  echo "docs/build.sh: the site loads files from a remote server (it must work offline):" >&2
  printf '%s\n' "$remote" "$remote_css" | sed '/^$/d' | head -20 >&2
  exit 1
fi
echo "docs/build.sh: site in $SITE (KaTeX $KATEX_VERSION served locally; no remote scripts, styles or fonts)"

# With --check-math: open the pages that hold maths in headless Chromium and fail if KaTeX left
# a formula unrendered or reported an error (docs/hooks/check_math.py).
if [ "${1:-}" = "--check-math" ]; then
  "$PYTHON" docs/hooks/check_math.py "$SITE"
fi
