"""Still pictures of a run's recording, taken by a headless Chromium.

``bruce-drake snapshot RUN_DIR --at 1.0 --at 2.5`` writes
``RUN_DIR/snapshot_1.00s.png`` (...): the recording paused at each time,
the camera aimed at the robot's CoM then (from ``log.npz``). The page is
the run's own ``recording.html`` with a few lines of script added that
pause the animation, seek it and place the camera, through the Meshcat
viewer's own commands; nothing is fetched from the network.
"""

import json
import shutil
import subprocess
import tempfile
from pathlib import Path

import numpy as np

CAMERA_OFFSET = (0.7, -0.75, 0.45)  # from the robot: its front right, as the runner's camera
CAMERA_TARGET_HEIGHT = 0.22  # m: the camera looks at the robot's middle

_SCRIPT = """
<script>
(function () {
  var t = %(time)s, eye = %(eye)s, target = %(target)s, controls = %(controls)s;
  var tries = 0, after = 0;
  function place() {
    // Meshcat's camera lives in a y-up frame: (x, y, z) -> (x, z, -y).
    viewer.handle_command({type: "set_property", path: "/Cameras/default/rotated/<object>",
                           property: "position", value: [eye[0], eye[2], -eye[1]]});
    viewer.handle_command({type: "set_target", value: [target[0], target[2], -target[1]]});
    viewer.controls.update();  // turn the camera to its new target now, not at the next drag
    viewer.set_dirty();
  }
  var timer = setInterval(function () {
    var a = (typeof viewer !== "undefined") ? viewer.animator : null;
    var found = a && a.actions.length > 0;
    if (!found && ++tries < 400) return;
    if (after === 0) {
      if (found) { a.pause(); a.seek(t); a.display_progress(t); }
      if (controls) {
        viewer.gui.open();
        var markers = viewer.scene_tree.find(["markers"]);
        if (markers.folder) { markers.folder.open(); }
      }
    }
    // The page's own commands arrive in any order (its camera among them):
    // the camera is placed again for a while, so that it is placed last.
    place();
    if (++after < 40) return;
    clearInterval(timer);
    document.title = found ? "seeked " + t : "no animation";
  }, 25);
})();
</script>
"""


def seek_page(html: str, time_s: float, eye, target, controls: bool = False) -> str:
    """A Meshcat StaticHtml page that, once loaded, pauses its animation at
    ``time_s``, looks at ``target`` from ``eye`` (world, m) and, with
    ``controls``, opens its controls panel; its title then reads
    ``seeked <time_s>``."""
    if "</body>" not in html:
        raise RuntimeError("not a Meshcat page (no </body>)")
    script = _SCRIPT % {"time": float(time_s), "eye": json.dumps([float(v) for v in eye]),
                        "target": json.dumps([float(v) for v in target]), "controls": "true" if controls else "false"}
    return html.replace("</body>", script + "</body>", 1)


def chromium() -> str | None:
    """The Chromium executable on this machine, if any."""
    return shutil.which("chromium") or shutil.which("chromium-browser") or shutil.which("google-chrome")


def browser_command(exe: str, profile: Path, *args: str) -> list[str]:
    """Headless Chromium with software WebGL, offline, with its own profile."""
    return [exe, "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
            "--disable-background-networking", "--disable-component-update", "--disable-sync",
            f"--user-data-dir={profile}", "--use-gl=swiftshader", "--enable-unsafe-swiftshader", *args]


def snapshot(recording: Path, time_s: float, out: Path, target=(0.0, 0.0, CAMERA_TARGET_HEIGHT),
             size=(1000, 750), controls: bool = False, camera_offset=CAMERA_OFFSET, timeout_s: float = 180.0) -> Path:
    """A PNG of ``recording`` (a Meshcat StaticHtml page) at ``time_s`` of
    its animation, looking at ``target`` from ``camera_offset`` away; with
    ``controls``, the viewer's controls panel open. Raises RuntimeError
    when no Chromium is installed or it wrote no picture."""
    exe = chromium()
    if exe is None:
        raise RuntimeError("no Chromium on this machine (apt-get install chromium)")
    target = np.asarray(target, float)
    page_html = seek_page(Path(recording).read_text(), time_s, target + np.asarray(camera_offset, float), target,
                          controls)
    out = Path(out)
    with tempfile.TemporaryDirectory() as d:
        page = Path(d) / "page.html"
        page.write_text(page_html)
        cmd = browser_command(exe, Path(d) / "profile", f"--window-size={size[0]},{size[1]}",
                              "--virtual-time-budget=8000", f"--screenshot={out.resolve()}", page.as_uri())
        if out.exists():
            out.unlink()
        subprocess.run(cmd, capture_output=True, text=True, timeout=timeout_s)
    if not out.exists():
        raise RuntimeError(f"Chromium wrote no screenshot of {recording}")
    return out


def com_at(run_dir: Path, time_s: float) -> np.ndarray:
    """The simulated CoM at ``time_s`` from a run directory's log (the
    nearest logged sample)."""
    log = np.load(Path(run_dir) / "log.npz")
    t, com = log["t_true_com"], log["true_com"]
    if len(t) == 0:
        raise RuntimeError(f"{run_dir}: no CoM in the log")
    return com[int(np.argmin(np.abs(t - time_s))), :3]


def snapshot_run(run_dir: Path, times: list[float], controls: bool = False,
                 camera_offset=CAMERA_OFFSET) -> list[Path]:
    """``snapshot_<t>s.png`` in ``run_dir`` for each time, aimed at the CoM then."""
    run_dir = Path(run_dir)
    recording = run_dir / "recording.html"
    if not recording.exists():
        raise RuntimeError(f"{run_dir}: no recording.html (outputs.recording was off?)")
    written = []
    for t in times:
        c = com_at(run_dir, t)
        target = (c[0], c[1], CAMERA_TARGET_HEIGHT)
        written.append(snapshot(recording, t, run_dir / f"snapshot_{t:.2f}s.png", target, controls=controls,
                                camera_offset=camera_offset))
    return written
