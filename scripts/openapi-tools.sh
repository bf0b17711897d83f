#!/usr/bin/env bash
# Installs the Python tools the OpenAPI tests run against /api/openapi.json: an OpenAPI 3.1
# validator (openapi-spec-validator) and a client generator (openapi-python-client, whose
# generated client the tests then use), pinned, in a virtual environment of their own.
# Prints the environment's bin folder, for GAZELAB_OPENAPI_TOOLS.
#   scripts/openapi-tools.sh [folder]      (default: .openapi-tools in the repository)
set -euo pipefail
cd "$(dirname "$0")/.."
dir="${1:-.openapi-tools}"
stamp="$dir/installed-0.9.0-0.29.1"
if [ ! -f "$stamp" ]; then
    if ! python3 -m venv --help >/dev/null 2>&1 || ! python3 -c 'import ensurepip' 2>/dev/null; then
        sudo=""
        [ "$(id -u)" -eq 0 ] || sudo=sudo
        $sudo apt-get update -qq
        DEBIAN_FRONTEND=noninteractive $sudo apt-get install -y -qq --no-install-recommends python3-venv >&2
    fi
    rm -rf "$dir"
    python3 -m venv "$dir" >&2
    "$dir/bin/python" -m pip install --quiet --disable-pip-version-check \
        "openapi-spec-validator==0.9.0" "openapi-python-client==0.29.1" >&2
    touch "$stamp"
fi
realpath "$dir/bin"
