"""The LIPM capture bound of a push, from the robot's model.

A linear inverted pendulum with its CoM at height z_c over the ground has
the capture point xi = c + v / omega, omega = sqrt(g / z_c) (Pratt et al.
2006; Koolen et al. 2012): it can stop without a step exactly when xi lies
in the support polygon. So the largest horizontal CoM speed it recovers in
direction u is omega times the distance from the CoM's ground projection
to the polygon's edge along u, and the largest impulse is that times the
robot's mass. The polygon is the convex hull of the four contact points
(toes and heels) of the standing posture, the CoM the standing CoM.
"""

from dataclasses import dataclass

import numpy as np
from scipy.spatial import ConvexHull


@dataclass
class CaptureBound:
    mass_kg: float
    com_height_m: float  # above the contact points
    omega: float  # 1/s
    com_xy: np.ndarray
    polygon_xy: np.ndarray  # (k, 2) counter-clockwise

    def distance(self, unit_xy) -> float:
        """From the CoM's projection to the polygon's edge along ``unit_xy`` [m]."""
        return ray_to_edge(self.polygon_xy, self.com_xy, np.asarray(unit_xy, float)[:2])

    def speed(self, unit_xy) -> float:
        """The largest CoM speed in that direction whose capture point stays inside [m/s]."""
        return self.omega * self.distance(unit_xy)

    def impulse(self, unit_xy) -> float:
        return self.mass_kg * self.speed(unit_xy)

    def describe(self) -> dict:
        return {"mass_kg": self.mass_kg, "com_height_m": self.com_height_m, "omega_1_s": self.omega,
                "com_xy_m": [float(x) for x in self.com_xy],
                "support_polygon_xy_m": [[float(a), float(b)] for a, b in self.polygon_xy]}


def ray_to_edge(polygon_xy: np.ndarray, origin: np.ndarray, unit: np.ndarray) -> float:
    """Distance along ``unit`` from ``origin`` (inside the convex polygon) to its edge."""
    hull = ConvexHull(polygon_xy)
    best = np.inf
    for nx, ny, offset in hull.equations:  # n . x + offset <= 0 inside
        n = np.array([nx, ny])
        rate = n @ unit
        if rate > 1e-12:
            best = min(best, -(offset + n @ origin) / rate)
    return float(max(best, 0.0))


def standing_capture_bound(model_config) -> CaptureBound:
    """The bound of the standing posture of the robot ``model_config`` builds
    (a :class:`~bruce_drake.models.config.ModelConfig`)."""
    from bruce_drake.models.config import resolve_params
    from bruce_drake.models.description import make_bruce_plant

    params = resolve_params(model_config)
    model = make_bruce_plant(params)
    q = model.q_nominal
    contacts = model.contact_positions(q)
    com = model.com_position(q)
    z_c = float(com[2] - contacts[:, 2].mean())
    hull = ConvexHull(contacts[:, :2])
    return CaptureBound(mass_kg=float(model.mass), com_height_m=z_c, omega=float(np.sqrt(model.gravity / z_c)),
                        com_xy=com[:2].copy(), polygon_xy=contacts[hull.vertices, :2])
