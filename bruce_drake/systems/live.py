"""Live operation in the browser (``bruce-drake run SCENARIO --live``).

:class:`LiveOperator` puts controls in the Meshcat page -- a button per
mode, sliders for the walking velocity and the CoM offset, a push button
with the push's direction and impulse -- and turns what a person does with
them into the supervisor's requests and into pushes on the simulated robot.

@system{ LiveOperator, @output_port{request} @output_port{push} }

* ``request`` (supervisor.REQUEST_SIZE): a new request (the next sequence
  number) for each mode button pressed and each change of a slider; the
  sliders' values ride along with every request.
* ``push`` (:data:`PUSH_SIZE`): [force on the base in world (3) N, 1 while
  pushing]: the push button gives the base the impulse of its slider, in
  the horizontal direction of its slider (deg, 0 = +x, 90 = +y), spread
  over ``PUSH_DURATION``.

The page is read at ``rate_hz`` in a periodic update (what the browser did
between two reads is latched in the Context then), so a run replays the
same from its log.
"""

import numpy as np
from pydrake.systems.framework import BasicVector, LeafSystem

from bruce_drake.systems.supervisor import MODE_NAMES, NO_MODE, REQUEST_SIZE

PUSH_SIZE = 4
PUSH_DURATION = 0.02  # s
BUTTONS = {name: name.replace("_", " ") for name in MODE_NAMES}
PUSH_BUTTON = "push"
# (name, min, max, step, start)
SLIDERS = (
    ("vx [m/s]", -0.3, 0.3, 0.01, 0.0),
    ("vy [m/s]", -0.15, 0.15, 0.01, 0.0),
    ("yaw rate [rad/s]", -0.6, 0.6, 0.05, 0.0),
    ("CoM offset x [m]", -0.03, 0.03, 0.002, 0.0),
    ("CoM offset y [m]", -0.03, 0.03, 0.002, 0.0),
    ("push direction [deg]", -180.0, 180.0, 5.0, 0.0),
    ("push impulse [N s]", 0.0, 1.0, 0.02, 0.3),
)
_VALUES = [s[0] for s in SLIDERS]


class LiveOperator(LeafSystem):
    """See the module docstring. ``meshcat``: the run's."""

    def __init__(self, meshcat, rate_hz: float = 20.0):
        super().__init__()
        self._meshcat = meshcat
        for label in BUTTONS.values():
            meshcat.AddButton(label)
        meshcat.AddButton(PUSH_BUTTON)
        for name, lo, hi, step, start in SLIDERS:
            meshcat.AddSlider(name, lo, hi, step, start)
        n_buttons = len(BUTTONS) + 1
        # [clicks seen per button, slider values, the request, push start, push force (3)]
        self._n_buttons = n_buttons
        self._req = slice(n_buttons + len(SLIDERS), n_buttons + len(SLIDERS) + REQUEST_SIZE)
        self._push_t = self._req.stop
        self._push_f = slice(self._push_t + 1, self._push_t + 4)
        initial = np.zeros(self._push_f.stop)
        initial[n_buttons : n_buttons + len(SLIDERS)] = [s[4] for s in SLIDERS]
        initial[self._push_t] = -np.inf
        self._xd = self.DeclareDiscreteState(initial)
        self.DeclarePeriodicDiscreteUpdateEvent(1.0 / rate_hz, 0.0, self._update)
        ticket = {self.xd_ticket()}
        self.DeclareVectorOutputPort("request", REQUEST_SIZE, lambda c, o: o.SetFromVector(
            c.get_discrete_state(self._xd).get_value()[self._req]), prerequisites_of_calc=ticket)
        self.DeclareVectorOutputPort("push", PUSH_SIZE, self._calc_push,
                                     prerequisites_of_calc={self.xd_ticket(), self.time_ticket()})

    def close(self) -> None:
        """Takes the controls off the page."""
        self._meshcat.DeleteAddedControls()

    def _update(self, context, state):
        x = context.get_discrete_state(self._xd).get_value().copy()
        nb = self._n_buttons
        labels = [*BUTTONS.values(), PUSH_BUTTON]
        clicks = np.array([self._meshcat.GetButtonClicks(label) for label in labels], float)
        values = np.array([self._meshcat.GetSliderValue(name) for name in _VALUES])
        pressed = np.flatnonzero(clicks > x[:nb])
        slid = not np.array_equal(values, x[nb : nb + len(SLIDERS)])
        mode_pressed = [i for i in pressed if i < len(BUTTONS)]
        if mode_pressed or slid:
            mode = float(mode_pressed[-1]) if mode_pressed else NO_MODE
            com = [values[3], values[4], 0.0]
            x[self._req] = [x[self._req.start] + 1.0, mode, values[0], values[1], values[2], *com]
        if len(BUTTONS) in pressed:
            angle = np.radians(values[5])
            x[self._push_t] = context.get_time()
            x[self._push_f] = values[6] / PUSH_DURATION * np.array([np.cos(angle), np.sin(angle), 0.0])
        x[:nb], x[nb : nb + len(SLIDERS)] = clicks, values
        state.get_mutable_vector(self._xd).set_value(x)

    def _calc_push(self, context, output: BasicVector):
        x = context.get_discrete_state(self._xd).get_value()
        active = 0.0 <= context.get_time() - x[self._push_t] < PUSH_DURATION
        output.SetFromVector(np.concatenate([x[self._push_f] if active else np.zeros(3), [float(active)]]))
