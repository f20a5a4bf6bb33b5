#!/usr/bin/env bash
# What the 3-D replay (engarde run --html) and its browser test need, on Debian 12: Chromium
# and Node.js from apt (only what is missing), then three.js and playwright-core from the npm
# registry as pinned in web/package-lock.json (npm ci). Never downloads a browser through
# playwright: the test drives Debian's /usr/bin/chromium. Safe to run again.
set -euo pipefail
cd "$(dirname "$0")/.."

packages=(chromium fonts-dejavu-core)
command -v node >/dev/null 2>&1 || packages+=(nodejs)
command -v npm >/dev/null 2>&1 || packages+=(npm)
scripts/install-packages.sh setup-web "${packages[@]}"

# Playwright must not fetch its own browsers.
export PLAYWRIGHT_SKIP_BROWSER_DOWNLOAD=1
(cd web && npm ci --no-audit --no-fund --loglevel=error)
test -f web/node_modules/three/build/three.module.js
echo "setup-web: three.js $(node -p "require('./web/node_modules/three/package.json').version") and" \
  "playwright-core $(node -p "require('./web/node_modules/playwright-core/package.json').version") in web/node_modules"
