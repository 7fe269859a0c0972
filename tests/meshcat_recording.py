"""Reads back what a Meshcat page holds: the scene's objects and the recorded animation.

Drake 1.51's Python Meshcat has HasPath but no getter for transforms or
properties; its StaticHtml page carries every scene command (msgpack,
base64 in the page), so tests decode that page: ``objects`` (path ->
set_object command), ``live`` (path -> the latest live set_transform /
set_property values) and ``tracks`` (path -> track name -> {frame: value}).
"""

import base64
import re
from dataclasses import dataclass, field

import msgpack
import numpy as np

_COMMAND = re.compile(r'data:application/octet-binary;base64,([A-Za-z0-9+/=]+)')


@dataclass
class Recording:
    fps: float = 0.0
    objects: dict = field(default_factory=dict)
    live: dict = field(default_factory=dict)
    tracks: dict = field(default_factory=dict)

    def frame(self, t: float) -> int:
        return int(round(t * self.fps))

    def value(self, path: str, track: str, t: float):
        """The recorded value of ``track`` ('position', 'scale', 'visible',
        'quaternion') of ``path`` at time ``t`` (its frame)."""
        keys = self.tracks[path][track]
        return keys[self.frame(t)]

    def times(self, path: str, track: str) -> np.ndarray:
        return np.array(sorted(self.tracks[path][track])) / self.fps


def read(html: str) -> Recording:
    out = Recording()
    for b64 in _COMMAND.findall(html):
        msg = msgpack.unpackb(base64.b64decode(b64), raw=False, strict_map_key=False)
        kind = msg["type"]
        if kind == "set_object":
            out.objects[msg["path"]] = msg
        elif kind == "set_transform":
            out.live.setdefault(msg["path"], {})["matrix"] = np.array(msg["matrix"]).reshape(4, 4).T
        elif kind == "set_property":
            out.live.setdefault(msg["path"], {})[msg["property"]] = msg["value"]
        elif kind == "set_animation":
            for animation in msg["animations"]:
                clip = animation["clip"]
                out.fps = float(clip["fps"])
                tracks = out.tracks.setdefault(animation["path"], {})
                for track in clip["tracks"]:
                    tracks[track["name"].lstrip(".")] = {k["time"]: k["value"] for k in track["keys"]}
    return out


def of(meshcat) -> Recording:
    """The page ``meshcat`` would save now (its recording published first)."""
    meshcat.PublishRecording()
    return read(meshcat.StaticHtml())
