"""make lcm-java: the Java classes lcm-spy needs. Where a JDK is present they
are built and a Java program decodes a status Python encoded (the same
fingerprint and layout, so lcm-spy shows our messages); where one is not the
build says what is missing and succeeds."""

import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from bruce_drake.hardware.lcmtypes import build_java, lcmt_bruce_command, lcmt_bruce_operator, lcmt_bruce_status

SCRIPT = Path(build_java.__file__)

# Java's reserved words (a field named one of these does not compile: lcm-gen keeps names as they are).
JAVA_KEYWORDS = set("""abstract assert boolean break byte case catch char class const continue default do double
else enum extends final finally float for goto if implements import instanceof int interface long native new
package private protected public return short static strictfp super switch synchronized this throw throws
transient try void volatile while true false null var record yield""".split())


def test_no_field_is_a_java_keyword():
    for t in (lcmt_bruce_command, lcmt_bruce_operator, lcmt_bruce_status):
        assert not set(t.__slots__) & JAVA_KEYWORDS, t.__name__


def test_without_a_jdk_it_says_what_is_missing_and_succeeds(tmp_path):
    # No PATH: javac, jar and java are not found (lcm-gen beside this Python still is).
    result = subprocess.run([sys.executable, str(SCRIPT), str(tmp_path / "out")], capture_output=True, text=True,
                            env={**os.environ, "PATH": str(tmp_path)}, timeout=60)
    assert result.returncode == 0, result.stderr
    assert "not built; this machine lacks:" in result.stdout and "javac (a JDK" in result.stdout
    assert not (tmp_path / "out").exists()


def test_java_classes_decode_a_status_python_encoded(tmp_path):
    if build_java.missing():
        pytest.skip("lacks " + "; ".join(build_java.missing()))
    result = subprocess.run([sys.executable, str(SCRIPT), str(tmp_path)], capture_output=True, text=True, timeout=120)
    assert result.returncode == 0 and "lcm-java: built" in result.stdout, result.stderr
    jar = tmp_path / build_java.JAR_NAME
    msg = lcmt_bruce_status()
    msg.utime, msg.seq, msg.imu_samples, msg.imu_flags, msg.closed = 123456789, 7, 2, 1, True
    msg.reason_text, msg.node_age = "node 4: newest reply 0.0112 s old", [0.001 * i for i in range(11)]
    (tmp_path / "status.bin").write_bytes(msg.encode())
    (tmp_path / "Decode.java").write_text(textwrap.dedent("""\
        import java.nio.file.*;
        public class Decode {
            public static void main(String[] a) throws Exception {
                bruce_lcm.lcmt_bruce_status s = new bruce_lcm.lcmt_bruce_status(Files.readAllBytes(Paths.get(a[0])));
                System.out.println(s.utime + " " + s.seq + " " + s.imu_samples + " " + s.imu_flags + " " + s.closed
                                   + " " + s.node_age[10] + " " + s.reason_text);
            }
        }
    """))
    cp = f"{build_java.find_lcm_jar()}:{jar}"
    subprocess.run(["javac", "-nowarn", "-cp", cp, "-d", str(tmp_path), str(tmp_path / "Decode.java")], check=True,
                   capture_output=True, timeout=120)
    out = subprocess.run(["java", "-cp", f"{cp}:{tmp_path}", "Decode", str(tmp_path / "status.bin")],
                         capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "123456789 7 2 1 true 0.01 node 4: newest reply 0.0112 s old"
