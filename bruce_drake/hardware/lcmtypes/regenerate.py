"""Regenerate the Python LCM bindings in ``bruce_lcm/`` from the ``*.lcm`` files here.

Run after editing a ``.lcm`` file, and commit the result::

    python bruce_drake/hardware/lcmtypes/regenerate.py   # or regenerate.sh

(as a file, not with ``-m``: the package's ``__init__`` imports ``bruce_lcm``,
which may be what is missing or broken)

which runs, from this directory::

    lcm-gen --python --ppath . lcmt_bruce_behaviour_command.lcm lcmt_bruce_command.lcm \
        lcmt_bruce_operator.lcm lcmt_bruce_status.lcm

lcm-gen writes ``bruce_lcm/`` (a package with relative imports, so it imports
as ``bruce_drake.hardware.lcmtypes.bruce_lcm``). lcm-gen keeps import lines
already in an existing ``bruce_lcm/__init__.py``, so the old package is removed
first; otherwise a deleted type would linger. ``tests/test_lcmtypes.py`` checks
that the committed files equal a fresh generation.
"""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
PACKAGE = "bruce_lcm"
LCM_FILES = ("lcmt_bruce_behaviour_command.lcm", "lcmt_bruce_command.lcm", "lcmt_bruce_operator.lcm",
             "lcmt_bruce_status.lcm")


def find_lcm_gen() -> str | None:
    """lcm-gen next to this Python (a venv's bin) first, then on PATH."""
    beside = Path(sys.executable).with_name("lcm-gen")
    if beside.is_file():
        return str(beside)
    return shutil.which("lcm-gen")


def generate(ppath: Path, lcm_gen: str | None = None) -> Path:
    """Run lcm-gen --python into ``ppath``; returns the generated package directory."""
    lcm_gen = lcm_gen or find_lcm_gen()
    if lcm_gen is None:
        raise FileNotFoundError("lcm-gen not found (pip install lcm provides it)")
    ppath = Path(ppath)
    shutil.rmtree(ppath / PACKAGE, ignore_errors=True)
    subprocess.run(
        [lcm_gen, "--python", "--ppath", str(ppath), *(str(HERE / f) for f in LCM_FILES)],
        check=True,
        capture_output=True,
        text=True,
    )
    return ppath / PACKAGE


def main() -> None:
    print(f"generated {generate(HERE)}")


if __name__ == "__main__":
    main()
