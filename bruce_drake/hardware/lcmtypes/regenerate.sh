#!/bin/sh
# Regenerate the Python LCM bindings (bruce_lcm/) from the .lcm files here.
# Equivalent to: cd "$(dirname "$0")" && rm -rf bruce_lcm &&
#   lcm-gen --python --ppath . lcmt_bruce_behaviour_command.lcm lcmt_bruce_command.lcm lcmt_bruce_operator.lcm \
#     lcmt_bruce_status.lcm
# Usage: bruce_drake/hardware/lcmtypes/regenerate.sh [python]
# (lcm-gen is looked up next to that python first, then on PATH)
set -eu
here=$(cd "$(dirname "$0")" && pwd)
exec "${1:-python3}" "$here/regenerate.py"
