# The re-plan at the strike (expert/strike_replan.py). Chosen on the nominal scenes and the tuning seeds
# 2000-2011 of catch-low (one factor at a time); reported on seeds from 3000 (benchmarks/strike_replan.py).
# The figures behind each value: docs/notes/2026-12-25-strike-replan.md.
margins:                    # the re-planned tail's, in place of the plan's (flight.yaml)
  face_gap: 0.002           # 0 lets the palm graze the face mid-flight (+0.57 rad/s); 2 mm: landings 1.0 rad/s
  palm_after_contact: 0.005 # the landing pushes the servo-held palm 1.8 mm down: 2 mm lets its rear hit the table
elastic_weight: 1000.0      # the L1 penalty of the elastic first knot (expert/solver/elastic.py)
max_iter: 500               # IPOPT's, per re-plan
shift_blend: 0.1            # s: the smoothstep that blends the object's offset in and the servos' start offset out
