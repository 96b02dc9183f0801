# The flight contact model (expert/ocp.py, contact_model: flight): the settings it is planned with.
# Chosen on the nominal scenes by open-loop replays in MuJoCo (benchmarks/open_loop_replay.py); the
# figures behind each choice are in docs/notes/2026-12-25-plans-that-mujoco-follows.md.
strike:                 # how the strike is measured and fitted (expert/strike_calibration.py)
  height: 0.03          # C_r's height on the face at contact (m): 3 cm up, with lift, the object flies free
  coast: 0.015          # constant palm velocity before the contact (s): the servos settle
  hold: 0.018           # the palm keeps that velocity after it (s): MuJoCo's contact lasts 9-17 ms
  degree: 4             # of the fitted polynomial in (speed, lift, tilt)
  grid:                 # [low, high, points] of the measured grid; the OCP strikes inside it
    speed: [0.5, 1.2, 6]
    lift: [0.15, 0.6, 6]
    tilt: [0.05, 1.3, 9]
margins:                # expert.ocp.Margins
  palm_before_contact: 0.0005
  palm_after_contact: 0.002
  object: 0.001
  face_gap: 0.0         # 1 mm made catch-high infeasible and catch-low no softer (notes)
  landing_spin: 0.7     # landing funnel |dφ/dt| <= 0.7 + 5 φ + 40 φ² (rad/s): ≈ 1 rad/s at the env's 0.05 rad
  landing_slope: 5.0
  landing_curvature: 40.0
  touchdown_speed: 0.02
  touchdown_rate: 20.0
weights:                # expert.ocp.Weights: smoother palm commands than the pinned model's (servo tracking)
  r_force: 0.01
  r_torque: 1.0
funnel_schedule:        # IPOPT's continuation: [landing_spin, landing_slope, landing_curvature], loosest first,
  - [1000.0, 0.0, 0.0]  # each solve warm-started from the last; the margins' funnel is solved last
  - [3.0, 10.0, 40.0]
  - [1.5, 5.0, 40.0]
  - [1.0, 5.0, 40.0]
