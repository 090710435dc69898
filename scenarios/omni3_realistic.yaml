# yaml-language-server: $schema=../docs/scenario.schema.json
# The paper's Sec. 5 task on the three-omni-wheel base (assets/omni3) with every realism
# effect a wheeled robot takes: physical collisions, the floor's traction, the motors'
# torque and back-EMF limits (robots.omni3), 5 mm sensor noise and a 1 cm bias, control at
# 100 Hz, 20 ms latency and 5 % packet loss on the broadcasts (the values of
# scenarios/paper_realistic.yaml). scenarios/omni3_feasible.yaml with the changes below,
# each commented at its key; docs/robots.md, "Every realism effect on", has the numbers.
#
# On this robot the paper's controller (controller.kind fptfc) loses the claims: with the
# paper's observer gains the estimates run away from bumped and saturated robots (12 s:
# 1.56 m after T_phi), with omni3_feasible's fast observer and gamma 0.26 m (the 20 ms
# latency biases (4.17) by the neighbours' motion), and the search of
# scenarios/tune/omni3_realistic.yaml over its gains finds no better than 0.17 m at 10 s
# (0.194 m at 20 s, above the criterion 0.191 m). Two departures from the paper keep them
# (fptfc_mj/controllers/variants.py, docs/method.md "Departures from the paper"): the
# observer integrates the robot's measured motion instead of the command, and the
# neighbours' broadcasts are carried forward over the known latency. With them the paper's
# own observer gains and gamma are back (20 s: 0.049 m after T_phi, no exit).
#
# A mass mismatch too: the robots are 30 % heavier (1.04 kg) than the 0.8 kg the loop is
# tuned and feeds forward for (realism.mismatch.mass: a payload on the plate); with it the
# claims still hold (20 s: 0.048 m after T_phi, no exit).
#
# The paper scenario's own notes (scenarios/paper_omni3.yaml):
# Every number below is the paper's unless a comment says it is an interpretation.
# The paper's example is one-dimensional (v = 1); here each robot moves in the plane and the
# 1-D formulas apply per axis (the paper's Kronecker products with I_v, v = 2).
name: omni3_realistic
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
    # Changed (paper: -2.3): leader robot 2 starts where its plan starts, its ring slot at
    # t = 0. From -2.3 its own tracking loop asks 400 x 2.8 = 1120 m/s^2 at t = 0 (285 x the
    # traction; check warns): the claims still hold (12 s: 0.057 m, no exit), on a leader
    # that slides at full torque through the formation.
    - [0.5, 0.0]
    - [2.1, 0.0]
    - [-1.5, 0.0]
    - [1.8, 0.0]
    - [-2.45, 0.0]
    - [0.95, 0.0]
    - [-1.1, 0.0]
    - [2.6, 0.0]
  # The MuJoCo robot: a 0.8 kg holonomic base, 0.14 m across, on three 38 mm omni wheels
  # 120 degrees apart, each driven by a DC gearmotor through the robot's own wheel-speed
  # loop (docs/robots.md). robots.mass is the slide robot's and is not used here.
  model: omni3
  mass: 1.0            # kg; the slide robot's (unused by omni3: robots.omni3.mass)
  # m: the bumper radius; robots 2 and 6 start 0.15 m apart, so the base is 0.14 m across
  radius: 0.07
  omni3:
    mass: 0.8              # kg: plate, battery, three gearmotors, three wheels
    wheel_radius: 0.019    # m: 38 mm omni wheels
    wheel_distance: 0.055  # m: centre to each wheel
    traction: 0.8          # rubber on the floor, along the rolling direction
    roller_friction: 0.001 # along the axle: rollers turn freely (docs/robots.md)
    heading_gain: 10.0     # 1/s: the heading is held at 0 (the formation is planar)
    # Pololu 25D HP 6 V 4.4:1 gearmotor at 6 V: 2200 rpm no-load, 1.2 kg cm stall
    motor: {stall_torque: 0.118, free_speed: 230.4, torque_limit: 0.118}
    # Changed (paper scenario: forces): no drift forces. The paper's r1 as a force through
    # the loop's damping, b r1 = 32 N s/m x 1.2 m/s, is ~38 N against the ~6 N the tyres
    # give (check: the reference then needs 66 m/s^2 of a drive that gives 3.9); with them
    # the formation is lost (12 s: 5.4 m after T_phi).
    loop: {bandwidth: 40.0, integral: 10.0, drifts: none}

leader:
  # Changed (paper: x = 4 sin t, which asks 4.72 m/s^2 and 4.6 m/s of robots whose tyres
  # give 3.9-4.5 m/s^2 and whose wheels top out at 4.38 m/s): a circle of radius 2 m at
  # 0.5 rad/s (1 m/s, 0.5 m/s^2) started from rest, phase phi = 0.5 (t - 1 + exp(-t)), so
  # that at t = 0 the followers at rest have only the ring's 0.6 m/s to catch up; with the
  # ring the reference asks at most 1.72 m/s^2 and 1.6 m/s. With 4 sin t (the rest of this
  # file kept) the robots saturate: 0.35 m after T_phi, 532 samples of the true sigma out.
  position: ["2*sin(0.5*(t - 1 + exp(-t)))", "2*(1 - cos(0.5*(t - 1 + exp(-t))))"]
  velocity: ["(1 - exp(-t))*cos(0.5*(t - 1 + exp(-t)))",
             "(1 - exp(-t))*sin(0.5*(t - 1 + exp(-t)))"]
  acceleration: ["exp(-t)*cos(0.5*(t - 1 + exp(-t))) - 0.5*(1 - exp(-t))**2*sin(0.5*(t - 1 + exp(-t)))",
                 "exp(-t)*sin(0.5*(t - 1 + exp(-t))) + 0.5*(1 - exp(-t))**2*cos(0.5*(t - 1 + exp(-t)))"]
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
  # The paper's gains (poles -0.5 +- 7.05i, damping 0.07; omni3_feasible: 28, 400). Driven
  # by the command, this slow observer lets the estimate of a bumped or saturated robot run
  # away (fptfc here, 12 s: 1.56 m after T_phi, the true sigma out in 3083 samples); driven
  # by the measured motion (controller.kind below) it follows the robot (0.049 m; with
  # omni3_feasible's 28, 400: 0.043 m).
  y1: 1.0
  y2: 50.0
  # The paper's matched assumption (Sec. 4.2): the observer is driven by mu + omega (with
  # the measured motion it replaces, this only shapes the step before a measurement).
  sees_attack: true
  initial_position: 0.0   # unused with start_at_sensed
  initial_velocity: 0.0
  # Changed (paper: estimates start at 0): the estimates start at the sensed positions.
  # From 0, with the paper's gains, the start-up is beyond the traction even with the
  # measured motion (12 s: 1.24 m after T_phi, 3861 true sigma exits).
  start_at_sensed: true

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
  # Changed (paper: 8): rho(0) = 41 holds sigma_hat(0) of robots that start up to 2.25 m
  # from their slots (with 8 here: sigma_hat clipped in 102 samples, the true sigma out in
  # 100, 12 s).
  theta0: 40.0
  theta_T: 1.0
  # Changed (paper: 2 s, "determined empirically from the MAS initial state configuration";
  # omni3_feasible: 6 s): 4 s, a time in which these robots cover their initial errors
  # within their traction. 12 s runs, the rest of this file: T_phi = 3.5 s holds too
  # (0.047 m), 3 s and 2 s do not (the true sigma out of rho in 1863 and 793 samples, the
  # robots at full torque chasing the faster envelope).
  T_phi: 4.0
  base: 2.718281828459045
  clip: 1.0e-6

controller:
  # Changed (paper: its NN observer and law, kind fptfc): the same observer, networks,
  # envelope and law (4.29), two pieces changed (fptfc_mj/controllers/variants.py):
  # - the observer's velocity line integrates the robot's measured acceleration (the change
  #   of its odometry velocity over each control period, 0.02 m/s noise) instead of
  #   mu + omega: a robot at its traction limit, or bumped, does not do what it was told;
  # - each received neighbour state is carried forward over the 20 ms latency with its
  #   desired acceleration before (4.17): a neighbour moving at 1.6 m/s is otherwise seen
  #   3 cm behind its place, and F^{-1} amplifies that along the graph.
  # One at a time (12 s, the rest of this file; max true error after T_phi): fptfc 1.56 m,
  # fptfc_predict 1.32 m, fptfc_odometry 0.197 m, both 0.049 m.
  kind: fptfc_odometry_predict
  # chi_1 = chi_2 = 10, varrho = diag(1.5, ...) (printed with six entries for seven
  # followers; read as 1.5 for every follower). gamma = 5, the paper's (omni3_feasible: 3;
  # here gamma 3 with T_phi 4 s lets the true sigma out in 20 samples). check warns that
  # the law asks 5.99 m/s^2 at t = 0, 1.5 x the traction: the robots saturate for a moment,
  # and the observer, on the measured motion, does not run away.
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
  timestep: 0.001       # s; physics at 1 kHz (the robots' wheel-speed loops run every step)
  integrator: implicitfast
  servo_gain: 1.0e5     # N s/m; servo time constant m/kv = 10 us (1e4 lags at dt <= 0.25 ms)
  # Changed (omni3_feasible: 1): control (observer, law, broadcast) at 100 Hz, the input
  # held between, as scenarios/paper_realistic.yaml.
  control_divisor: 10

realism:
  # Robot-robot contacts through a bumper of robots.radius (2 ms, the stiffest stable).
  collisions: {}
  # No acceleration clamp in the firmware: the motors' torque and the tyres' traction
  # (robots.omni3) are the limits (a clamp at the traction's 3.9 m/s^2: 0.048 m, the same).
  actuator_limits: null
  # Overhead camera tracking: 5 mm white noise per sample, 1 cm calibration bias.
  sensor: {noise_std: 0.005, bias: [0.01, -0.01]}
  # Wi-Fi broadcast of observer states: 20 ms latency (two control periods), 5 % loss.
  delay: {latency: 0.02}
  packet_loss: {probability: 0.05}
  # A 30 % heavier robot than the loop is tuned and feeds forward for (a 0.24 kg payload on
  # the plate; robots.omni3.mass 0.8 kg stays what the loop assumes), as paper_realistic's
  # 1.3 against 1.0 kg. The floor friction stays robots.omni3.traction (friction: null).
  mismatch: {mass: 1.04, friction: null}

video:
  width: 1280
  height: 720
  fps: 30
  # chase: follows robot 1 (the leader at the ring's centre) at 1 m, so the wheels show;
  # `--set video.camera=overhead` shows the whole arena
  camera: chase
  trail: 2.0
