"""The process of one sample (see :func:`bruce_drake.sweep.sample.evaluate`):
reads its request (JSON) on stdin, writes its record (JSON) to the named file.
:func:`serve` is the same for a process forked from the forkserver."""

import importlib
import json
import sys
import time
import traceback


def load_function(name: str):
    """``module:function`` imported."""
    module, _, attr = name.partition(":")
    return getattr(importlib.import_module(module), attr)


def main() -> int:
    serve(json.loads(sys.stdin.read()))
    return 0


def serve(request: dict) -> None:
    """Runs the request's function and writes its record to ``request['result']``."""
    t0 = time.perf_counter()
    try:
        function = load_function(request["function"])
        args = (request["scenario_yaml"], request["seed"])
        figures = function(*args, request["out_dir"]) if request["out_dir"] else function(*args)
        record = {"status": "ok", "error": "", "figures": figures}
    except Exception as e:  # the sample's failure is its record, not this process's
        lines = traceback.format_exception_only(type(e), e)
        record = {"status": "failed", "error": "".join(lines).strip(), "figures": {}}
    record["sample_time_s"] = time.perf_counter() - t0
    with open(request["result"], "w") as f:
        json.dump(record, f)


if __name__ == "__main__":
    sys.exit(main())
