# The state estimator's own parameters (expert/estimation.py). The measurement noise is not here: it is the
# env's randomisation spec (RandomizationConfig.obs_noise_pos / obs_noise_vel of the env's preset), read from
# the env the estimator is built for. Every number below is a measured spread, not a tuned gain: the RMS of
# the model's one-step (10 ms) prediction error on the true states of the expert's episodes at `default`,
# seeds 1000..1029 of every id (tuning seeds), as `python benchmarks/estimator_models.py` prints it.
# Order of every triple: x (m...), z (m...), angle (rad...).

# The palm's servo model, v(t+dt) = v_cmd + (kp/kv) * servo_error(t+dt): RMS of its error (m/s, m/s, rad/s)
# while the object stands (the palm is free) and once it has been struck (contact forces on the palm).
servo_velocity_sd:
  standing: [0.0003, 0.0005, 0.0033]
  moving: [0.010, 0.012, 0.083]

# The struck object's constant-velocity model, driven by continuous white acceleration of spectral density
# a² dt with a (m/s², m/s², rad/s²) the RMS of (v(t+dt) - v(t)) / dt over every step after the strike.
object_accel_sd: [4.6, 5.3, 167.0]

# The strike: the object counts as struck from the first observation with palm-object contact or with an
# observed spin above impact_spin (rad/s; the expert's own test, 200 sd of `default`'s velocity noise).
impact_spin: 1.0
# Re-initialisation at the strike: the object's prior is widened to these sd (m, m, rad; m/s, m/s, rad/s),
# so that the first observations after the strike set its state. Measured post-impact object velocity RMS:
# 0.22, 0.11, 6.0 (the model's impact map misses it by 0.03-0.06 m/s and 0.4-1.2 rad/s, still 10-200 times
# the velocity noise: its prior would add nothing the first measurement does not give).
impact_position_sd: [0.005, 0.005, 0.1]
impact_velocity_sd: [1.0, 1.0, 20.0]

# Measurement sd used where the env's spec has no noise (randomization "none"): the filter then follows the
# observation to within these.
noise_floor_pos: 1.0e-6
noise_floor_vel: 1.0e-5

# Prior sd of the palm's servo-reference offset and of the standing object's pose at reset (m, m, rad):
# broad, so that the first observation sets them.
initial_sd: [1.0, 1.0, 3.0]

# Model failure (the palm on the table, a servo at its force limit, the object's contacts changing within a
# step): a velocity innovation beyond this chi-square(3) quantile widens that velocity's prior until the
# innovation is typical, so the measurement carries the step (a statistical level, not a tuned gain).
model_gate: 0.999
