"""What the recording and its markers cost a run (prints figures; asserts nothing).

  python benchmarks/recording_cost.py [--duration 3] [--repeats 2] [--only NAME ...]

Each example runs shortened to ``--duration`` simulated seconds, no plots,
three ways one after the other (repeated, the fastest kept): without a
recording, recording without markers (``outputs.markers=false``: the robot
alone), recording with the markers. Printed: the simulation loop's wall
time of each (summary.json's ``duration_s / realtime_factor``), the
markers' cost relative to the recording without them and to the run
without a recording, and the size of ``recording.html``. The difference of
two whole runs drowns in the machine's noise, so the markers are also timed
directly: each marker system's publish (what it does once per recorded
frame, recording on), repeated on a station one second into the example,
as a cost per simulated second at the example's recording rate, beside the
recorded run's loop wall time per simulated second. The machine's speed
drifts 2-3x: read the ratios, measured in the same run.
"""

import argparse
import tempfile
import time
from pathlib import Path

from pydrake.geometry import Meshcat
from pydrake.systems.analysis import Simulator

from bruce_drake.config import Walk, load_scenario
from bruce_drake.run import run_scenario
from bruce_drake.station import build_station
from bruce_drake.systems.markers import PREFIX

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
DEFAULT = ("stand", "push_recovery", "walk_closed")
VARIANTS = {
    "no recording": ["outputs.recording=false"],
    "recording": ["outputs.markers=false"],
    "recording+markers": [],
}


def scenario(name: str, duration: float, extra: list[str]):
    path = EXAMPLES / f"{name}.yaml"
    overrides = [f"duration={duration}", "outputs.plots=false", *extra]
    if isinstance(load_scenario(path).controller, Walk):
        overrides.append(f"controller.walk_duration={duration}")
    return load_scenario(path, overrides)


def marker_publish_ms(name: str, meshcat: Meshcat, calls: int = 200) -> tuple[dict, float]:
    """({marker system: ms per publish}, recording fps) on a station one simulated second in."""
    sc = scenario(name, 1.0, [])
    station = build_station(sc, meshcat=meshcat, log=False)
    try:
        simulator = Simulator(station.diagram)
        context = simulator.get_mutable_context()
        station.set_initial_state(context)
        simulator.Initialize()
        simulator.AdvanceTo(1.0)
        fps = sc.outputs.recording_fps
        meshcat.StartRecording(fps, False)
        out = {}
        for system in station.diagram.GetSystems():
            if not (system.get_name().endswith(("_marker", "_markers", "_label"))
                    or type(system).__name__ == "ContactVisualizer"):
                continue
            sub = system.GetMyContextFromRoot(context)
            system.ForcedPublish(sub)  # first call: caches filled
            t0 = time.perf_counter()
            for _ in range(calls):
                system.ForcedPublish(sub)
            out[system.get_name()] = 1e3 * (time.perf_counter() - t0) / calls
        meshcat.StopRecording()
        meshcat.DeleteRecording()
        meshcat.Delete(PREFIX)
        return out, fps
    finally:
        station.close()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=3.0)
    parser.add_argument("--repeats", type=int, default=2)
    parser.add_argument("--only", nargs="*", default=list(DEFAULT))
    args = parser.parse_args()
    meshcat = Meshcat()
    print(f"{'example':16s} {'variant':18s} {'loop wall [s]':>13s} {'recording.html [MB]':>20s}")
    for name in args.only:
        best, size = {}, {}
        for _ in range(args.repeats):
            for variant, extra in VARIANTS.items():
                with tempfile.TemporaryDirectory() as d:
                    summary = run_scenario(scenario(name, args.duration, extra), Path(d), progress=False)
                    wall = summary["duration_s"] / summary["realtime_factor"]
                    best[variant] = min(best.get(variant, float("inf")), wall)
                    html = Path(d) / "recording.html"
                    size[variant] = html.stat().st_size / 1e6 if html.exists() else 0.0
        for variant in VARIANTS:
            print(f"{name:16s} {variant:18s} {best[variant]:13.2f} {size[variant]:20.2f}")
        markers = best["recording+markers"] - best["recording"]
        print(f"{name:16s} markers (difference of whole runs): {markers:+.2f} s = "
              f"{100 * markers / best['recording']:+.1f} % of the recorded run "
              f"(recording alone: {100 * (best['recording'] / best['no recording'] - 1):+.1f} % of the run without)")
        per_publish, fps = marker_publish_ms(name, meshcat)
        total = sum(per_publish.values())
        loop_ms = 1e3 * best["recording"] / args.duration
        parts = ", ".join(f"{k} {v:.3f}" for k, v in per_publish.items())
        print(f"{name:16s} markers (timed directly): {total:.2f} ms per frame x {fps:g} fps = "
              f"{total * fps:.1f} ms per simulated s, {100 * total * fps / loop_ms:.1f} % of the recorded loop's "
              f"{loop_ms:.0f} ms per simulated s  [ms per publish: {parts}]")


if __name__ == "__main__":
    main()
