#!/usr/bin/env bash
# Install everything, then run the whole test suite (lint included). Extra args go to pytest.
set -euo pipefail
exec "$(dirname "${BASH_SOURCE[0]}")/in-venv.sh" python -m pytest -q -p no:cacheprovider "$@"
