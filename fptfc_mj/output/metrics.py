"""Metrics of a run, computed from the logged trajectory and the scenario alone.

True and estimated errors are reported side by side: the paper's guarantees are about the
estimated sliding variable sigma_hat (built from observer states), while a robot's user cares
about the true formation error.

Two readings of the true velocity error. The *physical* one (the metrics' "true" keys) is
the robots' motion: ``pos`` and its rate ``vel``, compared with the reference's position
and rate (Remark 4.1: l_{m,1} = d/dt l_{m,0}; the leader's s_{0,1} is its position rate by
(4.2)), so that b_{m,1} = d/dt b_{m,0}. The *s1* one (keys with ``_s1``) puts the plant's
velocity state s_{m,1} in its place, as Remark 4.2 writes b_{m,1}: on the paper's plant (4.1)
the body moves at s1 + r1, so b_{m,1} on s1 cannot vanish while the formation holds (it is
-r_{m,1} then), sigma = 0 on s1 holds a robot about F r1 / gamma off its slot, and s1 cannot
be measured on a robot. On the wheeled robots s1 is the measured velocity: the readings
coincide.

Errors (per follower m, Euclidean norm over the two axes):
- position formation error b_{m,0} = s_{m,0} - s_{0,0} - l_{m,0} (Remark 4.2), estimated
  b_hat_{m,0} with s_hat in place of s;
- velocity formation error b_{m,1} = v_m - s_{0,1} - l_{m,1} (v_m the physical velocity), and
  ``b1_s1`` on s_{m,1};
- true sliding variable sigma = gamma e_0 + e_1 with e_tau = F (s_tau - s_{0,tau} - l_tau),
  the same (4.17)/(4.19) as the controller's sigma_hat but on the physical motion
  (``sigma_s1`` on s1);
- observer error s - s_hat: position, and velocity E_{m,1} = s_{m,1} - s_hat_{m,1} of (4.9)
  (the velocity estimate estimates s1); ``obs_rate_err`` compares s_hat_1 with the physical
  velocity instead;
- NN approximation error zeta_{m,n} = r_{m,n}(s) - r_hat_{m,n}, on the paper's state
  s = (s0, s1), with the drifts the plant has (none on a wheeled robot with
  ``loop.drifts: none``).

Attack measures: ``attack_error_ratio`` (one run) is the RMS position error during the
attack window over the RMS after T_phi and before the window; :func:`attack_effect` (two runs,
with and without the attack) gives the L2 gain from omega to the change of the error it
caused and the largest such change.
"""

from __future__ import annotations

import numpy as np

from fptfc_mj.method import control
from fptfc_mj.method.dynamics import drifts
from fptfc_mj.scenario import signals
from fptfc_mj.scenario.derived import derived, graph_matrices, plant_drifts
from fptfc_mj.scenario.schema import Scenario


def convergence_time(t: np.ndarray, inside: np.ndarray) -> float | None:
    """First time after which ``inside`` (K,) stays true to the end; None if it never does
    (or is false at the last sample)."""
    if inside.size == 0 or not inside[-1]:
        return None
    outside = np.where(~inside)[0]
    return float(t[0]) if outside.size == 0 else float(t[outside[-1] + 1])


def _rms(x: np.ndarray, axis=0):
    return np.sqrt(np.mean(x**2, axis=axis)) if x.shape[axis] else np.full(x.shape[1:], np.nan)


def _max(x: np.ndarray, axis=0):
    return np.max(x, axis=axis) if x.shape[axis] else np.full(x.shape[1:], np.nan)


def _norm(x: np.ndarray) -> np.ndarray:
    """The Euclidean norm over the last axis (two components, x and y): what
    ``np.linalg.norm(x, axis=-1)`` gives, bit for bit (sqrt(x0 x0 + x1 x1)), without
    numpy's reduction over a length-2 axis (~8x the cost on a run's (K, N, 2) arrays)."""
    a, b = x[..., 0], x[..., 1]
    return np.sqrt(a * a + b * b)


def _both(x: np.ndarray) -> np.ndarray:
    """``x.all(axis=-1)`` over two components (x and y), as one elementwise operation."""
    return x[..., 0] & x[..., 1]


def _either(x: np.ndarray) -> np.ndarray:
    """``x.any(axis=-1)`` over two components, as one elementwise operation."""
    return x[..., 0] | x[..., 1]


def _larger(x: np.ndarray) -> np.ndarray:
    """``x.max(axis=-1)`` over two components, as one elementwise operation (NaN
    propagates as in the reduction)."""
    return np.maximum(x[..., 0], x[..., 1])


def _followers(roles: np.ndarray) -> slice | np.ndarray:
    """The followers' robot indices: a slice where they are contiguous (robots 3-9 of the
    paper), so that gathering them is a view, not a copy; the indices otherwise."""
    fi = np.flatnonzero(np.asarray(roles) == 1)
    if fi.size and np.array_equal(fi, np.arange(fi[0], fi[0] + fi.size)):
        return slice(int(fi[0]), int(fi[0]) + fi.size)
    return fi


def errors(arrays: dict, sc: Scenario) -> dict[str, np.ndarray]:
    """Error signals over the followers: each (K, N) norms or (K, N, 2) per axis (see the
    module docstring for the two readings). Every one is array code over all samples at
    once; the formation's offsets and the drift terms are evaluated once."""
    a = arrays
    fi = _followers(a["roles"])
    t = a["t"]
    offs = signals.formation_offsets(sc, t)[:, fi]                 # (K, N, 3, 2)
    lead = a["leader"]                                             # (K, 3, 2)
    pos, vel = a["pos"][:, fi], a["vel"][:, fi]                    # the physical motion
    s1 = a.get("s1", a["vel"])[:, fi]                              # the velocity state
    pos_hat, vel_hat = a["pos_hat"][:, fi], a["vel_hat"][:, fi]
    b = _position_error(a, sc, offs[:, :, 0])
    b0, b0_hat = b["b0"], b["b0_hat"]
    ref1 = lead[:, None, 1] + offs[:, :, 1]
    b1, b1_s1, b1_hat = vel - ref1, s1 - ref1, vel_hat - ref1
    g = graph_matrices(sc)
    e0 = control.consensus_error(g.F, pos, lead[:, None, 0], offs[:, :, 0])
    e1 = control.consensus_error(g.F, vel, lead[:, None, 1], offs[:, :, 1])
    e1_s1 = control.consensus_error(g.F, s1, lead[:, None, 1], offs[:, :, 1])
    gamma = sc.controller.gamma
    r1, r2 = drifts(pos, s1, *plant_drifts(sc))
    r_hat = a["r_hat"][:, fi]
    return {
        "b0": b0, "b1": b1, "b1_s1": b1_s1, "b0_hat": b0_hat, "b1_hat": b1_hat,  # (K, N, 2)
        "pos_err": _norm(b0), "vel_err": _norm(b1), "vel_err_s1": _norm(b1_s1),
        "pos_err_hat": _norm(b0_hat), "vel_err_hat": _norm(b1_hat),
        "sigma": control.sliding_surface(e0, e1, gamma),
        "sigma_s1": control.sliding_surface(e0, e1_s1, gamma),
        "sigma_hat": a["sigma_hat"][:, fi],
        "obs_pos_err": _norm(pos - pos_hat),
        "obs_vel_err": _norm(s1 - vel_hat),
        "obs_rate_err": _norm(vel - vel_hat),
        "vel_s1_gap": _norm(vel - s1),
        "zeta": np.stack([r1 - r_hat[..., 0], r2 - r_hat[..., 1]], axis=-1),  # (K, N, 2, 2)
        "r": np.stack([r1, r2], axis=-1),                                # (K, N, 2, 2)
        "u_norm": _norm(a["u_cmd"][:, fi]),
        "clipped": _either(a["clipped"][:, fi]),
    }


SPACING_PAIRWISE_ROBOTS = 64
"""Up to this many robots :func:`formation_spacing` takes every pair's distance at every
sample in array code; above it, a k-d tree per distinct configuration."""
SPACING_CHUNK = 2**22
"""Pair distances :func:`formation_spacing` holds at once (32 MB of float64)."""


def formation_spacing(sc: Scenario, t: np.ndarray, offsets: np.ndarray | None = None) -> float:
    """The smallest distance between two robots' desired positions s_{0,0} + l_m over ``t``
    (every robot, leaders included), m. Half of it is the error at which a robot can be
    nearer another robot's slot than its own: the scale "small" is judged against.

    The reference position s_{0,0}(t) is common to every slot at one instant, so the
    distances are those between the offsets l_m(t): (K, R, 2) of
    :func:`fptfc_mj.scenario.signals.formation_offsets`, each pair at each sample
    (O(K R^2), chunked), or, above :data:`SPACING_PAIRWISE_ROBOTS` robots, a k-d tree per
    distinct configuration (a fixed formation is one configuration).

    Args:
        sc: the scenario.
        t: (K,) times, s.
        offsets: (K, R, 2) l_{m,0}(t) already evaluated at ``t`` (a run's logged
            ``offset``), m; evaluated from the scenario when None.
    """
    if offsets is None:
        offsets = signals.formation_offsets(sc, t)[:, :, 0]              # (K, R, 2)
    offsets = np.asarray(offsets, float)
    K, R = offsets.shape[:2]
    if R < 2 or K == 0:
        return float("inf")
    if R <= SPACING_PAIRWISE_ROBOTS:
        rows = max(1, SPACING_CHUNK // (R * (R - 1) // 2))
        x, y = offsets[..., 0], offsets[..., 1]
        best = np.inf
        for a in range(0, K, rows):
            xa, ya = x[a:a + rows], y[a:a + rows]
            nearest = np.inf                  # over the chunk's pairs; NaN if one is NaN
            for m in range(R - 1):            # robot m against every robot after it
                dx = xa[:, m:m + 1] - xa[:, m + 1:]                          # (rows, R-m-1)
                dy = ya[:, m:m + 1] - ya[:, m + 1:]
                dx *= dx
                dy *= dy
                dx += dy
                nearest = np.minimum(nearest, np.min(dx))
            best = min(best, float(np.sqrt(nearest)))
        return best
    import scipy.spatial

    if (offsets == offsets[:1]).all():
        distinct = offsets[:1]
    else:
        distinct = np.unique(offsets.reshape(K, -1), axis=0).reshape(-1, R, 2)
    return float(min(scipy.spatial.cKDTree(p).query(p, k=2)[0][:, 1].min() for p in distinct))


def attack_effect(attacked: dict, clean: dict, sc: Scenario) -> dict:
    """What the attack did, from two runs of one scenario: with its attacks (``attacked``)
    and without them (``clean``, same everything else).

    - ``attack_gain`` (s^2): ||b_att - b_clean||_2 / ||omega||_2, b the (K, N, 2) position
      formation error, omega the injected signal; both norms L2 over time, followers and
      axes, so the ratio is the gain from the injected acceleration (m/s^2) to the change of
      the formation error it caused (m), the transient after the window included.
    - ``max_attack_deviation`` (m): max over time and followers of |b_att - b_clean|, how far
      the attack pushed any follower from where it would have been.

    Each also with suffix ``_hat`` for the estimated error (observer states). None when the
    attacked run has no attack.
    """
    fi = np.where(attacked["roles"] == 1)[0]
    n = min(attacked["t"].size, clean["t"].size)
    omega = attacked["attack"][:n, fi]
    den = float(np.sqrt(np.sum(omega**2)))
    out = {}
    b_att, b_clean = _position_error(attacked, sc), _position_error(clean, sc)
    for sfx, key in (("", "b0"), ("_hat", "b0_hat")):
        diff = b_att[key][:n] - b_clean[key][:n]
        out[f"attack_gain{sfx}"] = None if den == 0.0 else _f(np.sqrt(np.sum(diff**2)) / den)
        out[f"max_attack_deviation{sfx}"] = (
            None if den == 0.0 else _f(np.linalg.norm(diff, axis=-1).max()))
    return out


def observer_models_effect(attacked: dict, flipped: dict, clean: dict, sc: Scenario) -> dict:
    """How far the attack moves the followers under each observer model, from three runs of
    one scenario: ``attacked`` (as given), ``flipped`` (the same with
    ``observer.sees_attack`` the other way) and ``clean`` (without the attack).

    Returns ``max_attack_deviation_matched_observer`` (m): max |b_att - b_clean| with the
    observer driven by mu + omega (the paper's matched model (4.7)), and
    ``max_attack_deviation_unmatched_observer`` with it driven by mu alone; None without an
    attack signal.
    """
    own = attack_effect(attacked, clean, sc)["max_attack_deviation"]
    other = attack_effect(flipped, clean, sc)["max_attack_deviation"]
    matched, unmatched = (own, other) if sc.observer.sees_attack else (other, own)
    return {"max_attack_deviation_matched_observer": matched,
            "max_attack_deviation_unmatched_observer": unmatched}


NO_INJECTION = ("the run's actuator attack signal omega is zero throughout (an attack on a "
                "sensor or the links, or a window past the horizon): no gain or deviation "
                "from it")
"""Why :func:`attack_effect`'s and :func:`observer_models_effect`'s numbers are null."""


def effect_reasons(effect: dict) -> dict[str, str]:
    """``null_reasons`` entries (``overall.NAME``) for the null numbers of ``effect``, a
    result of :func:`attack_effect` or :func:`observer_models_effect`."""
    return {f"overall.{k}": NO_INJECTION for k, v in effect.items() if v is None}


def _position_error(a: dict, sc: Scenario, offs: np.ndarray | None = None
                    ) -> dict[str, np.ndarray]:
    """(K, N, 2) position formation errors b0 (true) and b0_hat (estimated); ``offs`` the
    followers' (K, N, 2) l_{m,0} where evaluated already."""
    fi = _followers(a["roles"])
    if offs is None:
        offs = signals.formation_offsets(sc, a["t"])[:, fi, 0]
    lead = a["leader"][:, None, 0]
    return {"b0": a["pos"][:, fi] - lead - offs, "b0_hat": a["pos_hat"][:, fi] - lead - offs}


CONTACT_SAMPLES = 2000
"""Most samples :func:`contact_summary` checks (evenly spaced); every sample up to that."""


def contacts(pos: np.ndarray, radius: float) -> tuple[np.ndarray, np.ndarray]:
    """Robots that touch or overlap: centres at most 2 ``radius`` apart (discs in the plane).

    Args:
        pos: (S, R, 2) positions per sample, m (non-finite rows never touch).
        radius: robot radius, m.

    Returns:
        ``(pairs, touching)``: (S,) int, touching pairs per sample, and (S, R) bool, robots
        touching at least one other.
    """
    pos = np.asarray(pos, float)
    S, R = pos.shape[:2]
    pairs = np.zeros(S, np.int64)
    touching = np.zeros((S, R), bool)
    if R < 2:
        return pairs, touching
    reach = 2.0 * radius * (1.0 + 1e-9)
    if R <= 64:
        iu, ju = np.triu_indices(R, 1)
        for a in range(0, S, 256):
            p = pos[a:a + 256]
            d = np.linalg.norm(p[:, iu] - p[:, ju], axis=-1)                  # (s, P)
            hit = d <= reach
            pairs[a:a + 256] = hit.sum(axis=1)
            rows, cols = np.nonzero(hit)
            touching[a + rows, iu[cols]] = True
            touching[a + rows, ju[cols]] = True
        return pairs, touching
    import scipy.spatial

    for s in range(S):
        p = pos[s]
        ok = np.isfinite(p).all(axis=1)
        idx = np.flatnonzero(ok)
        found = scipy.spatial.cKDTree(p[ok]).query_pairs(reach, output_type="ndarray")
        pairs[s] = len(found)
        touching[s, idx[found.ravel()]] = True
    return pairs, touching


def contact_summary(arrays: dict, radius: float) -> dict:
    """metrics.json's ``contacts``: robots touching or overlapping (centres at most two radii
    apart) over the run, from the logged true positions, at up to :data:`CONTACT_SAMPLES`
    evenly spaced samples."""
    t = np.asarray(arrays["t"], float)
    K = t.size
    step = max(1, int(np.ceil(K / CONTACT_SAMPLES)))
    idx = np.arange(0, K, step)
    pairs, touching = contacts(np.asarray(arrays["pos"], float)[idx], radius)
    dt = float(t[1] - t[0]) if K > 1 else 0.0
    first = np.flatnonzero(pairs)
    names = [str(n) for n in np.asarray(arrays["names"])]
    ever = np.flatnonzero(touching.any(axis=0))
    return {
        "radius": float(radius), "sample_step": step * dt, "samples_checked": int(idx.size),
        "samples_with_contact": int((pairs > 0).sum()),
        "fraction_of_time": float((pairs > 0).mean()) if idx.size else 0.0,
        "max_pairs": int(pairs.max()) if idx.size else 0,
        "robots_ever_touching": int(ever.size),
        "robots": [names[i] for i in ever[:50]],
        "first_contact_time": float(t[idx[first[0]]]) if first.size else None,
    }


def attack_window(sc: Scenario) -> tuple[float, float] | None:
    """The span [first start, last stop) of the scenario's attacks, or None."""
    if not sc.attacks:
        return None
    return min(a.start for a in sc.attacks), max(a.stop for a in sc.attacks)


def compute(arrays: dict, sc: Scenario, *, loop_seconds: float | None = None,
            complete: bool = True, error: str | None = None) -> dict:
    """metrics.json content: per follower and overall. A diverged run's figures may
    overflow (its squares do, near where it stopped): they are null in the JSON, as every
    non-finite figure is, without numpy's warnings on the terminal."""
    with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
        return _compute(arrays, sc, loop_seconds=loop_seconds, complete=complete,
                        error=error)


def _compute(arrays: dict, sc: Scenario, *, loop_seconds: float | None, complete: bool,
             error: str | None) -> dict:
    a = arrays
    t = a["t"]
    e = errors(a, sc)
    fi = np.where(a["roles"] == 1)[0]
    names = [str(n) for n in a["names"][fi]]
    rho = a["rho"]
    theta_T = sc.performance.theta_T
    T_phi = sc.performance.T_phi
    after = t >= T_phi
    abs_sigma_hat = np.abs(e["sigma_hat"])
    abs_sigma2, abs_sigma2_s1 = np.abs(e["sigma"]), np.abs(e["sigma_s1"])  # (K, N, 2)
    sig_hat_in = _both(abs_sigma_hat <= theta_T)                           # (K, N)
    sig_in = _both(abs_sigma2 <= theta_T)
    sig_in_s1 = _both(abs_sigma2_s1 <= theta_T)
    abs_sigma = _larger(abs_sigma2)                                         # (K, N)
    abs_sigma_s1 = _larger(abs_sigma2_s1)
    true_exit = _either(abs_sigma2 >= rho[:, None, None])
    true_exit_s1 = _either(abs_sigma2_s1 >= rho[:, None, None])
    zeta_peak = [_larger(np.abs(e["zeta"][..., n])) for n in (0, 1)]       # (K, N) each
    window = attack_window(sc)
    phases = {"after_T_phi": after}
    if window is not None:
        on, off = window
        phases = {"before_attack": after & (t < on), "during_attack": (t >= on) & (t < off),
                  "after_attack": t >= off}

    def per(values, reducer, mask):
        return reducer(values[_samples(mask)]) if mask.any() else np.nan

    def each(values, reducer, mask=None):
        """``reducer`` over the samples in ``mask`` (None: every sample) of each follower's
        column of ``values`` (K, N): (N,), NaN where there is no sample. Each follower's
        samples are one contiguous row, reduced as that column alone would be (the same
        pairwise sums, bit for bit)."""
        rows = np.ascontiguousarray((values if mask is None else values[_samples(mask)]).T)
        if rows.shape[-1] == 0:
            return np.full(rows.shape[0], np.nan)
        return reducer(rows, axis=-1)

    columns = {
        "max_abs_sigma_after_T_phi": each(abs_sigma, np.max, after),
        "max_abs_sigma_s1_after_T_phi": each(abs_sigma_s1, np.max, after),
        "max_pos_error_after_T_phi": each(e["pos_err"], np.max, after),
        "rms_pos_error_after_T_phi": each(e["pos_err"], _rms, after),
        "max_vel_error_after_T_phi": each(e["vel_err"], np.max, after),
        "rms_vel_error_after_T_phi": each(e["vel_err"], _rms, after),
        "max_vel_error_s1_after_T_phi": each(e["vel_err_s1"], np.max, after),
        "max_pos_error_hat_after_T_phi": each(e["pos_err_hat"], np.max, after),
        "rms_pos_error_hat_after_T_phi": each(e["pos_err_hat"], _rms, after),
        "max_vel_error_hat_after_T_phi": each(e["vel_err_hat"], np.max, after),
        "rms_vel_error_hat_after_T_phi": each(e["vel_err_hat"], _rms, after),
        "max_observer_pos_error": each(e["obs_pos_err"], np.max),
        "max_observer_vel_error": each(e["obs_vel_err"], np.max),
        "max_nn_error_zeta1": each(zeta_peak[0], np.max),
        "max_nn_error_zeta2": each(zeta_peak[1], np.max),
        "peak_control": each(e["u_norm"], np.max),
        "rms_control": each(e["u_norm"], _rms),
        "rms_observer_pos_error_after_T_phi": each(e["obs_pos_err"], _rms, after),
        "rms_observer_vel_error_after_T_phi": each(e["obs_vel_err"], _rms, after),
    }
    for phase, mask in phases.items():
        columns[f"rms_pos_error_{phase}"] = each(e["pos_err"], _rms, mask)
        columns[f"rms_pos_error_hat_{phase}"] = each(e["pos_err_hat"], _rms, mask)
    counts = {"envelope_violations_estimated": e["clipped"].sum(axis=0),
              "envelope_exits_true": true_exit.sum(axis=0),
              "envelope_exits_true_s1": true_exit_s1.sum(axis=0)}
    followers = {}
    for j, name in enumerate(names):
        m = {
            "convergence_time_estimated": convergence_time(t, sig_hat_in[:, j]),
            "convergence_time_true": convergence_time(t, sig_in[:, j]),
            "convergence_time_true_s1": convergence_time(t, sig_in_s1[:, j]),
            **{key: int(v[j]) for key, v in counts.items()},
            **{key: _f(v[j]) for key, v in columns.items()},
        }
        followers[name] = m

    def worst(key, fn=max):
        vals = [v[key] for v in followers.values() if v[key] is not None]
        return fn(vals) if vals else None

    def latest(key):
        times = [v[key] for v in followers.values()]
        return None if None in times or not times else max(times)

    conv_hat, conv_true = latest("convergence_time_estimated"), latest("convergence_time_true")
    conv_s1 = latest("convergence_time_true_s1")

    def within(conv):
        """Whether the bound holds from T_phi to the end: None where no sample comes at
        or after T_phi (inside by then and after is not measured, as REPORT.md says)."""
        return bool(conv is not None and conv <= T_phi) if after.any() else None

    overall = {
        "convergence_time_estimated": conv_hat,
        "convergence_time_true": conv_true,
        "convergence_time_true_s1": conv_s1,
        "converged_within_T_phi_estimated": within(conv_hat),
        "converged_within_T_phi_true": within(conv_true),
        "converged_within_T_phi_true_s1": within(conv_s1),
        "envelope_violations_estimated": int(e["clipped"].sum()),
        "envelope_exits_true": int(true_exit.sum()),
        "envelope_exits_true_s1": int(true_exit_s1.sum()),
        "max_abs_sigma_after_T_phi": worst("max_abs_sigma_after_T_phi"),
        "max_abs_sigma_s1_after_T_phi": worst("max_abs_sigma_s1_after_T_phi"),
        "max_vel_s1_gap": _f(_max(e["vel_s1_gap"].max(axis=-1))) if e["vel_s1_gap"].size
        else None,
        "max_pos_error_after_T_phi": worst("max_pos_error_after_T_phi"),
        "rms_pos_error_after_T_phi": _f(per(e["pos_err"], _rms_all, after)),
        "max_pos_error_hat_after_T_phi": worst("max_pos_error_hat_after_T_phi"),
        "rms_pos_error_hat_after_T_phi": _f(per(e["pos_err_hat"], _rms_all, after)),
        "max_vel_error_after_T_phi": worst("max_vel_error_after_T_phi"),
        "max_vel_error_s1_after_T_phi": worst("max_vel_error_s1_after_T_phi"),
        "max_vel_error_hat_after_T_phi": worst("max_vel_error_hat_after_T_phi"),
        "max_observer_pos_error": worst("max_observer_pos_error"),
        "max_observer_vel_error": worst("max_observer_vel_error"),
        "max_nn_error_zeta1": worst("max_nn_error_zeta1"),
        "max_nn_error_zeta2": worst("max_nn_error_zeta2"),
        "peak_control": worst("peak_control"),
        "rms_control": _f(per(e["u_norm"], _rms_all, np.ones_like(after))),
        "rms_observer_pos_error_after_T_phi": _f(per(e["obs_pos_err"], _rms_all, after)),
        "rms_observer_vel_error_after_T_phi": _f(per(e["obs_vel_err"], _rms_all, after)),
        "rms_observer_rate_error_after_T_phi": _f(per(e["obs_rate_err"], _rms_all, after)),
        "max_observer_pos_error_after_T_phi": _f(per(e["obs_pos_err"], np.max, after)),
        "max_observer_vel_error_after_T_phi": _f(per(e["obs_vel_err"], np.max, after)),
        # a run that failed before its first sample: the slots' spacing at t = 0
        "formation_spacing": (formation_spacing(sc, t, a["offset"]) if t.size
                              else formation_spacing(sc, np.zeros(1))),
    }
    for n in (0, 1):
        overall[f"rms_nn_error_zeta{n + 1}_after_T_phi"] = _f(
            per(e["zeta"][..., n], _rms_all, after))
        overall[f"rms_drift_r{n + 1}_after_T_phi"] = _f(per(e["r"][..., n], _rms_all, after))
    for phase, mask in phases.items():
        overall[f"rms_pos_error_{phase}"] = _f(per(e["pos_err"], _rms_all, mask))
        overall[f"rms_pos_error_hat_{phase}"] = _f(per(e["pos_err_hat"], _rms_all, mask))
    if window is not None:
        for sfx in ("", "_hat"):
            before = overall[f"rms_pos_error{sfx}_before_attack"]
            during = overall[f"rms_pos_error{sfx}_during_attack"]
            overall[f"attack_error_ratio{sfx}"] = (
                None if not before or during is None else during / before)
    simulated = float(t[-1] + derived(sc).dt) if t.size else 0.0   # each sample covers dt
    timing = {"loop_seconds": loop_seconds, "simulated_seconds": simulated,
              "steps": int(t.size),
              "us_per_step": None if not loop_seconds or not t.size
              else 1e6 * loop_seconds / t.size,
              "real_time_factor": None if not loop_seconds else simulated / loop_seconds}
    networks = bool(np.isfinite(a["r_hat"][:, fi]).any()) if t.size else True
    reasons = null_reasons(overall, followers, t, sc, phases, simulated, complete, error,
                           networks=networks)
    return {"complete": bool(complete), "error": error, "controller": sc.controller.kind,
            "T_phi": T_phi, "theta_T": theta_T,
            "attack_window": list(window) if window else None, "overall": overall,
            "followers": followers,
            "contacts": contact_summary(a, sc.robots.radius)
            | {"collisions": sc.realism.collisions is not None},
            "timing": timing, "null_reasons": reasons}


def names(sc: Scenario, companions: bool = True) -> tuple[set[str], set[str]] | None:
    """(overall names, per-follower names) that a run of ``sc`` can have in metrics.json: its
    :func:`compute` keys (which depend on the scenario, not on the values: taken from a log
    of three samples of zeros), with the attack companions' names whether or not a run takes
    them (``companions=False``: without them, for a sweep's variant, which takes none). A
    superset, so a name outside it is never there; None where it cannot be made."""
    from fptfc_mj.scenario.derived import derived
    from fptfc_mj.trajectory import TrajectoryLog

    d = derived(sc)   # the robots' names do not matter: only the metrics' are wanted
    log = TrajectoryLog(3, d.robots, [f"robot_{i + 1}" for i in range(d.robots)], d.roles)
    for v in log.arrays.values():   # the values do not matter, only that they are finite
        v[...] = 0
    log.arrays["t"][:] = np.arange(3) * d.dt
    log.steps = 3
    a = log.finished()
    try:
        with np.errstate(all="ignore"):
            m = compute(a, sc, complete=True)
            overall = set(m["overall"])
            if sc.attacks and companions:
                overall |= set(attack_effect(a, a, sc)) | set(observer_models_effect(a, a, a,
                                                                                     sc))
    except Exception:   # the check is only a help: without it, the run judges as before
        return None
    each = set().union(*(set(v) for v in m["followers"].values())) if m["followers"] else set()
    return overall, each


NO_NETWORK = "this controller has no neural network"
"""Why the NN errors zeta of a controller without networks (no ``r_hat`` logged) are null."""


def null_reasons(overall: dict, followers: dict, t: np.ndarray, sc: Scenario, phases: dict,
                 simulated: float, complete: bool, error: str | None, *,
                 networks: bool = True) -> dict[str, str]:
    """Why each null metric is null, keyed ``overall.NAME`` / ``followers.F.NAME``: a
    horizon that ends before the samples a metric needs, a phase with no sample, a
    never-settled convergence, a controller without networks (``networks`` false: its
    ``r_hat`` is NaN throughout), or non-finite values of a diverged run."""
    T_phi = sc.performance.T_phi
    window = attack_window(sc)
    # what ended the samples: the horizon, or the run stopping before it
    ended = (f"horizon {simulated:g} s ends" if complete
             else f"the run stopped at t = {float(t[-1]) if t.size else 0.0:g} s,")
    why_phase = {}
    for phase, mask in phases.items():
        if mask.any():
            continue
        if phase == "after_T_phi" or (phase == "before_attack" and simulated <= T_phi):
            why_phase[phase] = f"after T_phi: {ended} at or before T_phi = {T_phi:g} s"
        elif phase == "before_attack":
            why_phase[phase] = (f"before the attack: no sample in [T_phi = {T_phi:g} s, "
                                f"attack start {window[0]:g} s)")
        elif phase == "during_attack":
            why_phase[phase] = (f"during the attack: {ended} before the attack starts at "
                                f"{window[0]:g} s")
        else:
            why_phase[phase] = (f"after the attack: {ended} before the attack stops at "
                                f"{window[1]:g} s")
    if "after_T_phi" not in phases and not (t >= T_phi).any():
        why_phase["after_T_phi"] = f"after T_phi: {ended} at or before T_phi = {T_phi:g} s"

    def reason(name: str) -> str:
        if name.startswith("converged_within_T_phi") and "after_T_phi" in why_phase:
            return why_phase["after_T_phi"]
        for phase, text in why_phase.items():
            if name.endswith(phase) or (phase in ("before_attack", "during_attack")
                                        and name.startswith("attack_error_ratio")):
                return text
        if "nn_error_zeta" in name and not networks:
            return NO_NETWORK
        if name.startswith("convergence_time"):
            return "never stays within theta_T to the end of the run"
        if name.startswith("attack_"):
            return "no attack signal in the run, or its reference run is missing"
        if not complete:
            return f"not finite: the run stopped early ({error})"
        return "not finite"

    out = {}
    for name, value in overall.items():
        if value is None:
            out[f"overall.{name}"] = reason(name)
    for follower, values in followers.items():
        for name, value in values.items():
            if value is None:
                out[f"followers.{follower}.{name}"] = reason(name)
    return out


def _samples(mask: np.ndarray) -> slice | np.ndarray:
    """The samples of a (K,) ``mask``: a slice where they are one contiguous run (every
    phase of a run is: after T_phi, before, during and after the attack), so that
    selecting them is a view, not a copy, of the same values in the same order; the mask
    itself otherwise."""
    idx = np.flatnonzero(mask)
    if idx.size and idx[-1] - idx[0] + 1 == idx.size:
        return slice(int(idx[0]), int(idx[-1]) + 1)
    return mask


def _rms_all(x: np.ndarray) -> float:
    return float(np.sqrt(np.mean(x**2)))


def _f(x) -> float | None:
    x = float(np.asarray(x))
    return None if not np.isfinite(x) else x
