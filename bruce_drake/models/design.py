"""Design figures of the BRUCE paper, recomputed from their inputs.

Every function takes SI keyword arguments whose defaults are the paper's
values (bruce_facts.md section 1, "Design figures"); ``paper_design_figures()``
collects the lot. Where the paper's inputs and printed results disagree, this
module computes what the formula gives and says so:

* **Pulley minimum radius** ``R_min = SF T_max / (sigma_y pi r_c^2)``. The
  printed 16.2 mm comes out with ``r_c = 1.2 mm``; the paper's printed
  ``r_c = 2.4 mm`` gives 4.05 mm. So in this formula the printed 2.4 mm acts
  as the cable *diameter* (2.4 mm is also about a standard 3/32 in cable). The
  default here is the 1.2 mm radius that reproduces the printed figure. The
  robot uses a 19 mm pulley, above both.
* **Ankle lower bar buckling** ``pi^2 E I / L^2 >= SF T_max / l``. The paper
  prints ``I = pi r^2 / 4``; that is dimensionally wrong (a second moment of
  area is m^4) and would give r = 5.3 um. With the correct ``I = pi r^4 / 4``
  the minimum radius is 2.30 mm; the paper states a 3 mm minimum, i.e. the
  figure rounded up (a margin on top of SF 1.5), not the formula's value.
* **Cable and hip joint stiffness** ``k_c = 0.5 r_c^2 E_c / R`` and
  ``k_j = k_c R^2 = 0.5 r_c^2 E_c R``. The printed 10 397 Nm/rad and 0.058 deg
  use ``r_c = 2.4 mm`` as a *radius* -- inconsistent with the pulley figure.
  If 2.4 mm is the diameter, the stiffness is a quarter (2 599 Nm/rad) and the
  worst rotation four times larger (0.23 deg); ``paper_design_figures()``
  reports both.
* **Contact-foot false positives.** The facts give the 1.5 g contact layer and
  the printed 80 g (toe) / 166 g (heel) accelerations, not the switch forces.
  The model is Newton's law on the layer: a swing-phase false contact needs
  ``a = F_switch / m_layer``. The switch forces are therefore back-computed:
  80 g x 1.5 g = 120 gf (1.18 N) and 166 g x 1.5 g = 249 gf (2.44 N). Round
  operating forces of 120 gf and 250 gf (common switch ratings) fit both
  printed figures if 250 gf / 1.5 g = 166.7 was truncated to 166; this module
  uses those two values as defaults and marks them as inferred, not given.
"""

import math

STANDARD_GRAVITY_M_S2 = 9.80665
GRAM_FORCE_N = 1e-3 * STANDARD_GRAVITY_M_S2

# Paper inputs (Liu et al.; bruce_facts.md section 1). These are
# the inputs of the paper's design formulas, kept as printed; the robot's own
# numbers are its parameter files' (RobotParams.motor_torque_peak).
SAFETY_FACTOR = 1.5
MOTOR_TORQUE_MAX_NM = 10.5  # Koala BEAR stall torque, 1.5 s (paper Table II)
CABLE_YIELD_STRENGTH_PA = 215e6
CABLE_SIZE_PRINTED_M = 2.4e-3  # the paper's "r_c"; acts as a diameter in the pulley figure
CABLE_MODULUS_PA = 190e9
PULLEY_RADIUS_USED_M = 19e-3
ANKLE_BAR_MODULUS_PA = 69e9  # aluminium
ANKLE_BAR_LENGTH_M = 0.1695  # calf, knee axis -> ankle axis
ANKLE_LEVER_ARM_M = 0.030
ANKLE_BAR_MIN_RADIUS_STATED_M = 3e-3
CONTACT_LAYER_MASS_KG = 1.5e-3
# Inferred from the printed accelerations (see module docstring), not given.
TOE_SWITCH_FORCE_INFERRED_N = 120 * GRAM_FORCE_N
HEEL_SWITCH_FORCE_INFERRED_N = 250 * GRAM_FORCE_N


def pulley_min_radius_m(
    *,
    safety_factor: float = SAFETY_FACTOR,
    torque_max_nm: float = MOTOR_TORQUE_MAX_NM,
    yield_strength_pa: float = CABLE_YIELD_STRENGTH_PA,
    cable_radius_m: float = CABLE_SIZE_PRINTED_M / 2,
) -> float:
    """Smallest pulley radius [m] keeping cable stress below yield: SF T / (sigma_y pi r_c^2)."""
    return safety_factor * torque_max_nm / (yield_strength_pa * math.pi * cable_radius_m**2)


def ankle_bar_min_radius_m(
    *,
    safety_factor: float = SAFETY_FACTOR,
    torque_max_nm: float = MOTOR_TORQUE_MAX_NM,
    youngs_modulus_pa: float = ANKLE_BAR_MODULUS_PA,
    length_m: float = ANKLE_BAR_LENGTH_M,
    lever_arm_m: float = ANKLE_LEVER_ARM_M,
) -> float:
    """Smallest solid round bar radius [m] that does not buckle (Euler, pinned-pinned).

    Solves ``pi^2 E (pi r^4 / 4) / L^2 = SF T_max / l`` for r; the bar load is
    the ankle torque over the lever arm l.
    """
    load_n = safety_factor * torque_max_nm / lever_arm_m
    return (4 * load_n * length_m**2 / (math.pi**3 * youngs_modulus_pa)) ** 0.25


def cable_stiffness_n_per_m(
    *,
    cable_radius_m: float = CABLE_SIZE_PRINTED_M,
    cable_modulus_pa: float = CABLE_MODULUS_PA,
    pulley_radius_m: float = PULLEY_RADIUS_USED_M,
) -> float:
    """Cable stiffness [N/m], paper formula ``0.5 r_c^2 E_c / R``."""
    return 0.5 * cable_radius_m**2 * cable_modulus_pa / pulley_radius_m


def hip_joint_stiffness_nm_per_rad(
    *,
    cable_radius_m: float = CABLE_SIZE_PRINTED_M,
    cable_modulus_pa: float = CABLE_MODULUS_PA,
    pulley_radius_m: float = PULLEY_RADIUS_USED_M,
) -> float:
    """Hip joint stiffness [Nm/rad] from cable stretch: ``k_c R^2 = 0.5 r_c^2 E_c R``."""
    k_c = cable_stiffness_n_per_m(
        cable_radius_m=cable_radius_m, cable_modulus_pa=cable_modulus_pa, pulley_radius_m=pulley_radius_m
    )
    return k_c * pulley_radius_m**2


def worst_joint_rotation_rad(
    *,
    torque_max_nm: float = MOTOR_TORQUE_MAX_NM,
    joint_stiffness_nm_per_rad: float | None = None,
) -> float:
    """Joint deflection [rad] under peak torque, ``T_max / k_j`` (k_j: paper default)."""
    if joint_stiffness_nm_per_rad is None:
        joint_stiffness_nm_per_rad = hip_joint_stiffness_nm_per_rad()
    return torque_max_nm / joint_stiffness_nm_per_rad


def false_contact_acceleration_g(
    *,
    switch_force_n: float,
    layer_mass_kg: float = CONTACT_LAYER_MASS_KG,
) -> float:
    """Acceleration [in g, standard gravity] of the foot at which the contact
    layer's own inertia actuates a switch: ``F_switch / (m_layer g0)``."""
    return switch_force_n / (layer_mass_kg * STANDARD_GRAVITY_M_S2)


def implied_switch_force_n(
    *,
    acceleration_g: float,
    layer_mass_kg: float = CONTACT_LAYER_MASS_KG,
) -> float:
    """Switch force [N] implied by a false-contact acceleration [g]; the inverse
    of :func:`false_contact_acceleration_g`."""
    return acceleration_g * layer_mass_kg * STANDARD_GRAVITY_M_S2


def paper_design_figures() -> dict:
    """All design figures with the paper's inputs, SI units (names carry units)."""
    k_j = hip_joint_stiffness_nm_per_rad()
    k_j_if_diameter = hip_joint_stiffness_nm_per_rad(cable_radius_m=CABLE_SIZE_PRINTED_M / 2)
    return {
        "pulley_min_radius_m": pulley_min_radius_m(),
        "pulley_min_radius_printed_rc_m": pulley_min_radius_m(cable_radius_m=CABLE_SIZE_PRINTED_M),
        "pulley_radius_used_m": PULLEY_RADIUS_USED_M,
        "ankle_bar_min_radius_m": ankle_bar_min_radius_m(),
        "ankle_bar_min_radius_stated_m": ANKLE_BAR_MIN_RADIUS_STATED_M,
        "cable_stiffness_n_per_m": cable_stiffness_n_per_m(),
        "hip_joint_stiffness_nm_per_rad": k_j,
        "worst_joint_rotation_rad": worst_joint_rotation_rad(joint_stiffness_nm_per_rad=k_j),
        "hip_joint_stiffness_if_rc_is_diameter_nm_per_rad": k_j_if_diameter,
        "worst_joint_rotation_if_rc_is_diameter_rad": worst_joint_rotation_rad(
            joint_stiffness_nm_per_rad=k_j_if_diameter
        ),
        "toe_switch_force_inferred_n": TOE_SWITCH_FORCE_INFERRED_N,
        "heel_switch_force_inferred_n": HEEL_SWITCH_FORCE_INFERRED_N,
        "toe_false_contact_accel_g": false_contact_acceleration_g(switch_force_n=TOE_SWITCH_FORCE_INFERRED_N),
        "heel_false_contact_accel_g": false_contact_acceleration_g(switch_force_n=HEEL_SWITCH_FORCE_INFERRED_N),
    }
