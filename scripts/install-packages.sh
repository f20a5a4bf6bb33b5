#!/usr/bin/env bash
# Installs the Debian packages named on the command line that are not installed yet (one
# apt-get update and install for all of them; sudo unless root). If all are installed it runs
# no apt-get at all.
# Used by setup.sh, setup-web.sh and sanitize.sh.
#   scripts/install-packages.sh WHO PACKAGE...     WHO prefixes the message ("setup", ...)
set -euo pipefail
who=$1
shift
missing=()
for p in "$@"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
((${#missing[@]})) || exit 0
echo "$who: installing ${missing[*]}"
sudo=""
[ "$(id -u)" -eq 0 ] || sudo="sudo"
$sudo apt-get update -qq
DEBIAN_FRONTEND=noninteractive $sudo apt-get install -y -qq --no-install-recommends "${missing[@]}"
