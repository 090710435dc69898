# The paper's Fig. 8: the prescribed convergence time T_phi of the performance function.
# Every other value is the paper scenario's (scenarios/paper.yaml), attack included.
name: tphi
base: ../paper.yaml
grid:
  performance.T_phi: [0.5, 1.0, 2.0, 3.0, 4.0]
plot:
  - overall.convergence_time_estimated
  - overall.max_pos_error_hat_after_T_phi
  - overall.max_pos_error_after_T_phi
  - overall.envelope_violations_estimated
  - overall.peak_control
