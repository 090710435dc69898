# The search behind scenarios/omni3_realistic.yaml: the omni3 base with every realism effect
# it takes (collisions, traction and motor limits, 5 mm sensor noise, 1 cm bias, 100 Hz
# control, 20 ms latency, 5 % packet loss), omni3_feasible's reference (a 2 m circle at
# 0.5 rad/s, inside the traction) and envelope (theta_T = 1, T_phi = 6 s: the search was run
# there; the shipped scenario's T_phi = 4 s came after it, one run at a time).
#
# Does the paper's controller keep the claims there for some set of its parameters, and
# which departure from the paper does it need (docs/robots.md, "Every realism effect on")?
# The searched keys: the controller (the paper's fptfc and the variants of
# fptfc_mj/controllers/variants.py), the observer gains (natural frequency 0.7 to 45 rad/s),
# gamma, varrho and theta_0. The plant, graph, formation, attack, reference, T_phi and
# theta_T stay.
name: omni3_realistic
base: ../omni3_realistic.yaml
# 10 s: T_phi = 6 s and most of the attack window [5, 10) s; one trial is ~3 s of wall time
# on one core (96 trials: ~5 min with --workers 1).
set: [horizon=10.0, performance.T_phi=6.0]
space:
  controller.kind: {choice: [fptfc, fptfc_predict, fptfc_odometry, fptfc_odometry_predict]}
  observer.y1: {range: [0.5, 60.0], log: true}
  observer.y2: {range: [0.5, 2000.0], log: true}
  controller.gamma: {range: [1.0, 10.0], log: true}
  controller.varrho: {range: [0.5, 5.0], log: true}
  performance.theta0: {range: [8.0, 60.0], log: true}
objective: {minimize: overall.max_pos_error_after_T_phi}
constraints:
  # REPORT.md's claims on the physical motion and on the estimates (half the slot
  # spacing is 0.191 m)
  overall.envelope_violations_estimated: {max: 0}
  overall.envelope_exits_true: {max: 0}
  overall.convergence_time_estimated: {max: 6.0}   # T_phi
  overall.convergence_time_true: {max: 6.0}
  overall.max_pos_error_hat_after_T_phi: {max: 0.19}
  overall.max_pos_error_after_T_phi: {max: 0.19}
trials: 96
batch: 8
seed: 0
sampler: tpe
