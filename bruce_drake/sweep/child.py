"""The process of one sample (see :func:`bruce_drake.sweep.sample.evaluate`):
reads its request (JSON) on stdin, writes its record (JSON) to the named file."""

import json
import sys
import time
import traceback


def main() -> int:
    request = json.loads(sys.stdin.read())
    from bruce_drake.sweep.sample import load_function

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
    return 0


if __name__ == "__main__":
    sys.exit(main())
