# Which follower is attacked, by what kind of actuator attack, and how hard.
# The window is the paper's [5 s, 10 s) on both axes; the horizon is cut to 12 s.
# ramp is a stress test: its amplitude is a rate (m/s^2 per s), unbounded in time, outside
# the paper's bounded-attack assumption. noise: amplitude is the standard deviation.
# bernoulli: amplitude while on, a coin every 0.1 s with probability 0.5.
name: attacks
base: ../paper.yaml
set:
  - horizon=12.0
  - attacks[0].period=0.1
  - attacks[0].seed=7
grid:
  attacks[0].robots: [[3], [4], [7], [9]]
  attacks[0].kind: [sinusoid, bias, ramp, noise, bernoulli]
  attacks[0].amplitude: [0.5, 2.0]
batch: 16
plot:
  - overall.rms_pos_error_during_attack
  - overall.rms_pos_error_after_attack
  - overall.rms_pos_error_hat_during_attack
  - overall.envelope_violations_estimated
  - overall.peak_control
