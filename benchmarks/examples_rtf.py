"""Real-time factor of every example, beside the physics it stands on (prints figures; asserts nothing).

  python benchmarks/examples_rtf.py [--duration 3] [--only NAME ...]

Each ``examples/*.yaml`` runs shortened to ``--duration`` simulated seconds
(the walks keep their first steps) as ``bruce-drake run --out DIR`` runs it,
recording, log and summary included but no plots. Printed per example, all
measured in this run, one after the other:

* ``run``: the whole run's real-time factor (simulated time / wall time of
  ``run_scenario``: building the station, simulating, recording, writing the
  run directory);
* ``sim``: the simulation loop's alone (summary.json's ``realtime_factor``);
* ``robot``: the robot block alone (SimBruce of the example's ``robot``
  config, its pushes, a constant standing PD command);
* ``plant``: a bare MultibodyPlant of the same model, time step, contact
  points and scene, its joints held by the plant's own PD actuators (the
  physics floor: what the simulation costs with no Python system in it).
  ``robot`` and ``plant`` advance in alternating 0.1 s chunks, so that
  they see the same load; ``robot/plant`` is the median over chunks of the
  ratio of neighbouring chunks' real-time factors.

The ratios run/robot and robot/plant say where the time goes. The machine's
speed drifts 2-3x: compare ratios, not the figures of different runs.
"""

import argparse
import os
import tempfile
import time
from pathlib import Path

import numpy as np
from pydrake.geometry import HalfSpace
from pydrake.math import RigidTransform
from pydrake.multibody.plant import AddMultibodyPlant, CoulombFriction, MultibodyPlantConfig
from pydrake.multibody.tree import PdControllerGains
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder

from bruce_drake import ports
from bruce_drake.config import Hardware, Sim, Walk, load_scenario
from bruce_drake.models.builder import add_bruce
from bruce_drake.models.description import BruceModel
from bruce_drake.run import run_scenario
from bruce_drake.systems.scene import SeesawBoard, add_seesaw
from bruce_drake.systems.sim_bruce import SimBruce, resolve_params

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"


def shortened(path: Path, duration: float):
    scenario = load_scenario(path)
    ref = getattr(scenario.controller, "reference", None)
    if getattr(ref, "sway_amplitude", 0.0) > 0:  # its figures need one sway period after the start
        duration = max(duration, ref.sway_start + 1.0 / ref.sway_frequency + 0.5)
    overrides = [f"duration={duration}", "outputs.plots=false"]
    if isinstance(scenario.controller, Walk):
        overrides.append(f"controller.walk_duration={min(scenario.controller.walk_duration, duration)}")
    return load_scenario(path, overrides)


def sim_config(scenario) -> Sim:
    """The simulated robot's config (for a hardware example, its emulator's)."""
    if isinstance(scenario.robot, Hardware):
        return scenario.robot.emulator.sim
    return scenario.robot


def robot_block_simulator(sim: Sim, pushes) -> Simulator:
    """SimBruce of ``sim`` with its pushes, standing, under a constant PD command."""
    robot = SimBruce(sim, pushes)
    context = robot.CreateDefaultContext()
    robot.set_standing_state(context)
    m = robot.model
    robot.GetInputPort(ports.COMMAND).FixValue(context, ports.pack_command(m.q_nominal_joints, 0, 0, 40, 0.8))
    simulator = Simulator(robot, context)
    simulator.Initialize()
    return simulator


def bare_plant_simulator(sim: Sim) -> Simulator:
    """The physics floor: the plant as SimBruce builds it (point contact on
    the toe and heel spheres, the same ground and scene), no Python systems."""
    builder = DiagramBuilder()
    plant, _ = AddMultibodyPlant(MultibodyPlantConfig(
        time_step=sim.time_step, contact_model="point", discrete_contact_approximation=sim.discrete_contact_approximation,
        penetration_allowance=sim.penetration_allowance, stiction_tolerance=sim.stiction_tolerance), builder)
    params = resolve_params(sim.model)
    instance = add_bruce(plant, params, sim.friction)
    plant.RegisterCollisionGeometry(plant.world_body(), RigidTransform(), HalfSpace(), "ground",
                                    CoulombFriction(sim.friction, sim.friction))
    board = add_seesaw(plant, sim.scene, sim.friction) if isinstance(sim.scene, SeesawBoard) else None
    for index in plant.GetJointActuatorIndices(instance):
        plant.get_joint_actuator(index).set_controller_gains(PdControllerGains(p=40.0, d=0.8))
    plant.Finalize()
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    plant_context = plant.GetMyMutableContextFromRoot(context)
    m = BruceModel(params, plant, instance)
    q = m.q_nominal.copy()
    if board is not None:  # standing on the level board, as SimBruce.set_standing_state puts it
        q[m.base_q_start + 4] -= m.contact_positions(m.q_nominal)[:, 0].mean()
        q[m.base_q_start + 6] += sim.scene.top_height
    plant.SetPositions(plant_context, q)
    nu = plant.num_actuated_dofs(instance)
    plant.get_actuation_input_port(instance).FixValue(plant_context, [0.0] * nu)
    qd = m.q_nominal_joints
    plant.get_desired_state_input_port(instance).FixValue(plant_context, list(qd) + [0.0] * len(qd))
    simulator = Simulator(diagram, context)
    simulator.Initialize()
    return simulator


def robot_and_plant_rtf(sim: Sim, pushes, duration: float, chunk: float = 0.1) -> tuple[float, float, float]:
    """Real-time factors of the robot block alone and of the bare plant, each
    simulated ``duration`` s in alternating chunks of ``chunk`` s so that
    both see the same machine load (its speed drifts within seconds), and
    their ratio robot/plant as the median over chunks of the ratio of
    neighbouring chunks (robust to a load burst that hits one of them)."""
    simulators = {"robot": robot_block_simulator(sim, pushes), "plant": bare_plant_simulator(sim)}
    wall = dict.fromkeys(simulators, 0.0)
    ratios = []
    k = 0
    while k * chunk < duration - 1e-9:
        k += 1
        chunk_wall = {}
        for name, simulator in simulators.items():
            t0 = time.perf_counter()
            simulator.AdvanceTo(min(duration, k * chunk))
            chunk_wall[name] = time.perf_counter() - t0
            wall[name] += chunk_wall[name]
        ratios.append(chunk_wall["plant"] / chunk_wall["robot"])
    return duration / wall["robot"], duration / wall["plant"], float(np.median(ratios))


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=3.0)
    parser.add_argument("--only", nargs="*", help="example names containing one of these words")
    parser.add_argument("--exact", action="store_true", help="--only gives whole example names")
    args = parser.parse_args()
    paths = sorted(EXAMPLES.glob("*.yaml"))
    if args.only:
        paths = [p for p in paths if any(w == p.stem if args.exact else w in p.stem for w in args.only)]
    print(f"load average {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores; each example {args.duration:g} s "
          "simulated; real-time factors (simulated s per wall s)")
    print(f"{'example':24s} {'run':>6s} {'sim':>6s} {'robot':>6s} {'plant':>6s}   {'run/robot':>9s} "
          f"{'robot/plant':>11s}  fell")
    for path in paths:
        scenario = shortened(path, args.duration)
        sim = sim_config(scenario)
        with tempfile.TemporaryDirectory() as out:
            t0 = time.perf_counter()
            summary = run_scenario(scenario, out, progress=False)
            run = scenario.duration / (time.perf_counter() - t0)
        pushes = scenario.pushes if isinstance(scenario.robot, Sim) else []
        robot, plant, ratio = robot_and_plant_rtf(sim, pushes, args.duration)
        print(f"{path.stem:24s} {run:6.2f} {summary['realtime_factor']:6.2f} {robot:6.2f} {plant:6.2f}   "
              f"{run / robot:9.2f} {ratio:11.2f}  {summary.get('fell', '-')}", flush=True)


if __name__ == "__main__":
    main()
