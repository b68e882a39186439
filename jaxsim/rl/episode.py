"""The derotator environment's episode defaults and observation columns: plain data, no JAX.

jaxsim.rl.core builds the environment on them; `derot rl train`'s parser reads them for its help
(a parser imports no JAX). docs/rl.md explains each choice.
"""

RATE_HZ = 1000.0  # Hz, the micado controller's rate (jaxsim/configs/micado.toml controller.rate; a test checks it)
TICKS_PER_STEP = 5  # controller periods per env step: 200 Hz decisions on the 1 kHz micado controller
PRE_ROLL = 10.0  # s, classical loop alone from rest before the episode's first observation: the campaign's, so
# the episode is judged as an exposure is (the start transient and a slew are not the requirement's)
EXPOSURE = 10.0  # s, the episode (2000 steps of 5 ms): a stretch of an exposure
DIFFSIM_BATCH = 16  # scenarios (whole episodes) per gradient batch of jaxsim.rl.diffsim
DIFFSIM_LEARNING_RATE = 3e-3  # Adam's initial step size in diffsim (a cosine decay follows; docs/rl.md)

# name, unit, meaning: the columns of the observation vector, in this order
OBSERVATION: tuple[tuple[str, str, str], ...] = (
    ("position_error", "error_scale (rad)", "theta_ref - band encoder reading at the last tick of the step"),
    ("velocity_error", "velocity_scale (rad/s)", "omega_ref - motor-encoder velocity / N (bearing-referred)"),
    ("omega_ref", "omega_scale (rad/s)", "reference (preset-track) bearing velocity"),
    ("alpha_ref", "alpha_scale (rad/s^2)", "reference bearing acceleration"),
    ("sin_theta", "1", "sin of the bearing angle (encoder reading; 0 at the start of the track)"),
    ("cos_theta", "1", "cos of the bearing angle"),
    ("motor_velocity", "motor_velocity_scale (rad/s)", "motor-encoder velocity (backward difference), motor shaft"),
    ("classical_torque", "torque_scale (N m)", "motor torque command less the action's torque (the classical "
                                               "controller's part), motor shaft"),
    ("torque_sensor", "torque_scale (N m)", "the torque sensor's reading of the motor torque, motor shaft"),
)
