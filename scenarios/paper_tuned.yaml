# yaml-language-server: $schema=../docs/scenario.schema.json
# The paper's Sec. 5 example (scenarios/paper.yaml) with the smallest set of changes under which
# its claims hold for the robots' TRUE formation error, on their physical motion (docs/tuning.md):
# found by `fptfc-mj tune scenarios/tune/paper_observer.yaml` (seed 0, best trial 94), then
# reduced to the four of its ten keys that change the outcome (the others: networks' width and
# centres, chi, gamma, varrho move max true error after T_phi by <= 0.006 m):
#   observer.y1 1 -> 5.22, observer.y2 50 -> 2854: poles -2.61 +- 53.4i (the paper's:
#     -0.5 +- 7.05i), the start-up estimate error decays 5x faster, and the steady error
#     the unlearnt drift r_2 causes, |zeta_2| / y2, is 57x smaller;
#   observer.start_at_sensed false -> true: estimates start at the first sensed position (the
#     paper starts them at 0, up to 2.6 m off); peak control 157 -> 79;
#   performance.theta0 8 -> 23.5: rho(0) = 24.5 holds the start-up transient (with theta0 = 8
#     the estimate is clipped at the envelope in 527 samples).
# Unchanged: the plant, graph, formation, attack, T_phi = 2 s and theta_T = 1.
# On the robots' physical motion (positions and their rate) every true-error claim holds: the
# true sigma never leaves +-rho, every follower is inside +-theta_T by 1.46 s, max error after
# T_phi 0.065 m. Read on the paper's velocity state s1 instead, the pinned follower's (robot 3)
# sigma stays ~1 off sigma_hat and leaves +-theta_T: r_1 enters ds0/dt = s1 + r1 exactly as s1
# does, so positions cannot tell them apart, and a perfect formation has b_m,1 = -r_m,1 on s1
# (fptfc-mj check prints the shift as a warning; REPORT.md shows the s1 reading beside).
#
# The paper scenario's own notes:
# The paper's Sec. 5 example: nine planar robots, FDI on the actuator channel.
#
# Every number below is the paper's unless a comment says it is an interpretation.
# The paper's example is one-dimensional (v = 1); here each robot moves in the plane and the
# 1-D formulas apply per axis (the paper's Kronecker products with I_v, v = 2).
name: paper_tuned
horizon: 20.0          # s; the paper's figures run to 20 s
seed: 0

robots:
  # Interpretation: "agents 1 and 2 are the leaders"; robots 3-9 are the seven followers,
  # rows 1-7 of the 7x7 adjacency. Robot 1 carries the reference (l_1 = 0, as the paper says)
  # and robot 2 is a leader robot that moves along the reference plus its own ring offset.
  leaders: [1, 2]
  # The paper's nine initial positions s_{m,0}(0) go on the x axis; y starts at 0
  # (interpretation: the paper gives no second coordinate). Initial velocity states are 0.
  initial_position:
    - [0.0, 0.0]
    - [-2.3, 0.0]
    - [2.1, 0.0]
    - [-1.5, 0.0]
    - [1.8, 0.0]
    - [-2.45, 0.0]
    - [0.95, 0.0]
    - [-1.1, 0.0]
    - [2.6, 0.0]
  mass: 1.0            # kg; the paper's model has unit mass
  radius: 0.1          # m

leader:
  # Interpretation: (4.2) gives the leader's acceleration r_{0,0}(t) = -4 sin(t); with
  # s_{0,0}(0) = 0 (robot 1 starts at 0) and s_{0,1}(0) = 4 the reference is x = 4 sin(t),
  # bounded as the paper assumes. The y reference is 0: the leader sweeps the x axis.
  position: ["4*sin(t)", "0"]
  velocity: ["4*cos(t)", "0"]
  acceleration: ["-4*sin(t)", "0"]
  tracking_gains: [400.0, 40.0]   # leader robots' own PD loop around the feed-forward

formation:
  # The paper: l_{m,0} = 0.5 cos(1.2 t + pi/4 (m - 2)), l_{m,1} = -0.6 sin(...).
  # Interpretation: that is the x component; the y component is the quarter-turn partner
  # 0.5 sin(...), so robots 2-9 fill eight slots 45 degrees apart on a 0.5 m ring that turns
  # at 1.2 rad/s around robot 1 (l_1 = 0, as the paper states).
  offset: ["0.5*cos(1.2*t + pi/4*(m - 2))", "0.5*sin(1.2*t + pi/4*(m - 2))"]
  velocity: ["-0.6*sin(1.2*t + pi/4*(m - 2))", "0.6*cos(1.2*t + pi/4*(m - 2))"]
  acceleration: ["-0.72*cos(1.2*t + pi/4*(m - 2))", "-0.72*sin(1.2*t + pi/4*(m - 2))"]
  zero_offset: [1]

graph:
  # The paper's 7x7 matrix, followers 1-7 = robots 3-9. Row 1 has no in-neighbour, so by
  # Sec. 2.1 follower 1 (robot 3) is pinned to the leader (c_1 = 1).
  # Interpretation: the matrix is printed as "normalized" but its rows sum to 1.5, 1.5, 0.8,
  # 0.6, 1.15, 0.95; normalize: true applies Sec. 2.1's definition (each row divided by its
  # sum), which is what Remark 2.1 and the matrix form of (4.17) need.
  adjacency:
    - [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
    - [0.8, 0.0, 0.7, 0.0, 0.0, 0.0, 0.0]
    - [0.6, 0.0, 0.0, 0.9, 0.0, 0.0, 0.0]
    - [0.0, 0.5, 0.0, 0.0, 0.3, 0.0, 0.0]
    - [0.0, 0.0, 0.4, 0.0, 0.0, 0.2, 0.0]
    - [0.0, 0.0, 0.0, 0.6, 0.0, 0.0, 0.55]
    - [0.0, 0.0, 0.0, 0.0, 0.95, 0.0, 0.0]
  normalize: true

nonlinearity:
  # r_{m,1} = 0.3 cos(s_{m,1}) + 0.9 cos(s_{m,0});  r_{m,2} = -s_{m,0} + 0.6 sin(s_{m,0}) - 0.3 cos(s_{m,1})
  r1: {cos_vel: 0.3, cos_pos: 0.9}
  r2: {pos: -1.0, sin_pos: 0.6, cos_vel: -0.3}

observer:
  y1: 5.221055253406225      # tuned (paper: 1.0)
  y2: 2853.7859832228623     # tuned (paper: 50.0)
  # The paper's matched assumption (Sec. 4.2): the observer is driven by mu + omega.
  sees_attack: true
  initial_position: 0.0   # unused with start_at_sensed
  initial_velocity: 0.0
  start_at_sensed: true   # tuned (the paper starts every estimate at 0)

network:
  # N_m = [-24, -16, -8, 0, 8, 16, 24]: seven centres. Interpretation: centre j is the point
  # (N_j, N_j) in each axis' (s0, s1) input plane; the paper's "Xi = I_{6x1}, beta = 0_{6x1}"
  # is read as Xi = identity and zero initial weights, one weight per centre (seven).
  centers: [-24.0, -16.0, -8.0, 0.0, 8.0, 16.0, 24.0]
  width: 0.02             # c; with centres 8 apart every feature is ~0 off the centres
  xi: 1.0
  alpha: [2.8, 1.8]
  initial_weight: 0.0

performance:
  # The Sec. 5 form: theta(t) = (theta0 - t/T_phi) b^(1 - T_phi/(T_phi - t)) + theta_T.
  # Interpretation: T_phi = "2 sigma" is read as 2 s, and the base b as e (the paper writes
  # b^(-K t) for exp(-K t) in the proof of Theorem 4.7). rho(0) = theta0 + theta_T = 9.
  form: exponential
  theta0: 23.481028835811102   # tuned (paper: 8.0)
  theta_T: 1.0
  T_phi: 2.0
  base: 2.718281828459045
  clip: 1.0e-6

controller:
  # gamma_m = 5, chi_1 = chi_2 = 10, varrho = diag(1.5, ...) (printed with six entries for
  # seven followers; read as 1.5 for every follower).
  gamma: 5.0
  chi: [10.0, 10.0]
  varrho: 1.5
  # (4.29) as written: F^{-1} couples every follower's terms (not a distributed law).
  f_inverse: global
  limit: null           # the paper has no actuator limit

attacks:
  # omega = 0.5 sin(2 t) on [5 s, 10 s] on "selected follower agents". Interpretation: the
  # paper does not say which; robots 4 and 7 (followers 2 and 5) on both axes.
  - kind: sinusoid
    robots: [4, 7]
    axes: [x, y]
    amplitude: 0.5
    frequency: 2.0
    phase: 0.0
    start: 5.0
    stop: 10.0

physics:
  timestep: 0.001       # s; the controller runs every physics step
  integrator: implicitfast
  servo_gain: 1.0e5     # N s/m; servo time constant m/kv = 10 us (1e4 lags at dt <= 0.25 ms)
  control_divisor: 1

video:
  width: 1280
  height: 720
  fps: 30
  camera: overhead
  trail: 2.0
