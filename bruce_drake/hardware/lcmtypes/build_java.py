"""Build the Java classes of our LCM types, so that ``lcm-spy`` decodes them.

``make lcm-java`` runs this (as a file, as ``regenerate.py``)::

    python bruce_drake/hardware/lcmtypes/build_java.py [out_dir]   # default build/lcm-java

which runs ``lcm-gen --java`` on the ``.lcm`` files here, compiles the
sources with ``javac`` against ``lcm.jar`` and packs them into
``<out_dir>/bruce_lcm.jar``. lcm-spy finds types on its CLASSPATH::

    CLASSPATH=build/lcm-java/bruce_lcm.jar .venv/bin/lcm-spy --lcm-url='udpm://239.255.76.67:7667?ttl=0'

The pip ``lcm`` package has everything but the JDK: ``lcm-gen`` in the venv's
``bin`` (and in ``site-packages/bin``), ``lcm.jar`` in
``site-packages/share/java`` (where its ``lcm-spy`` script looks for it).
When something is missing this says what and exits 0: lcm-spy is a
convenience (``bruce-drake monitor`` shows the live line without Java), so
its absence must not fail a build that only wants it where it can be had.
The Java classes are built, not committed: they follow the ``.lcm`` files.
"""

from __future__ import annotations

import shutil
import subprocess
import sys
import sysconfig
import tempfile
from pathlib import Path

HERE = Path(__file__).resolve().parent
if __package__:
    from .regenerate import LCM_FILES, find_lcm_gen
else:  # run as a file: regenerate.py beside it, without the package's __init__
    sys.path.insert(0, str(HERE))
    from regenerate import LCM_FILES, find_lcm_gen

JAR_NAME = "bruce_lcm.jar"


def find_lcm_jar() -> str | None:
    """lcm.jar of the pip lcm package (site-packages/share/java), else the system's."""
    candidates = [Path(sysconfig.get_paths()["purelib"]) / "share" / "java" / "lcm.jar",
                  Path(sys.prefix) / "share" / "java" / "lcm.jar",
                  Path("/usr/local/share/java/lcm.jar"), Path("/usr/share/java/lcm.jar")]
    return next((str(p) for p in candidates if p.is_file()), None)


def missing() -> list[str]:
    """What this machine lacks for the build, one line each (empty: nothing)."""
    out = []
    if find_lcm_gen() is None:
        out.append("lcm-gen (pip install lcm provides it; `make install` does)")
    if find_lcm_jar() is None:
        out.append("lcm.jar (the pip lcm package puts it in site-packages/share/java)")
    for tool in ("javac", "jar"):
        if shutil.which(tool) is None:
            out.append(f"{tool} (a JDK, e.g. apt-get install default-jdk-headless)")
    if shutil.which("java") is None:
        out.append("java, to run lcm-spy (a JRE or JDK)")
    return out


def build(out_dir: Path) -> Path:
    """lcm-gen --java, javac, jar; returns the jar. Raises CalledProcessError with the tool's output."""
    out_dir = Path(out_dir)
    lcm_jar = find_lcm_jar()
    with tempfile.TemporaryDirectory() as tmp:
        src, classes = Path(tmp, "src"), Path(tmp, "classes")
        classes.mkdir()
        _run([find_lcm_gen(), "--java", "--jpath", str(src), *(str(HERE / f) for f in LCM_FILES)])
        sources = sorted(str(p) for p in src.rglob("*.java"))
        # --release 8: the classes load in any JRE lcm-spy runs on.
        _run(["javac", "-nowarn", "--release", "8", "-cp", lcm_jar, "-d", str(classes), *sources])
        out_dir.mkdir(parents=True, exist_ok=True)
        jar = out_dir / JAR_NAME
        _run(["jar", "cf", str(jar), "-C", str(classes), "."])
    return jar


def _run(cmd: list[str]) -> None:
    result = subprocess.run(cmd, capture_output=True, text=True)
    if result.returncode:
        raise subprocess.CalledProcessError(result.returncode, cmd, result.stdout, result.stderr)


def main(argv: list[str]) -> int:
    out_dir = Path(argv[0]) if argv else Path("build/lcm-java")
    lacking = missing()
    if lacking:
        print("lcm-java: not built; this machine lacks:\n  " + "\n  ".join(lacking)
              + "\n(bruce-drake monitor shows the driver's live status without Java)")
        return 0
    try:
        jar = build(out_dir)
    except subprocess.CalledProcessError as e:  # the tools are there and failed: that is a real error
        print(f"lcm-java: {Path(e.cmd[0]).name} failed:\n{e.stderr or e.stdout}", file=sys.stderr)
        return 1
    print(f"lcm-java: built {jar}\n"
          f"  lcm-spy: CLASSPATH={jar} {Path(sys.executable).with_name('lcm-spy')} --lcm-url='<the driver's lcm_url>'")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
