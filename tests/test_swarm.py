"""Generated swarms: shapes, topologies, sparse graph operations against the dense path."""

from __future__ import annotations

import math

import numpy as np
import pytest
import yaml

from fptfc_mj import controllers, paths
from fptfc_mj.errors import ScenarioError
from fptfc_mj.method import control, graph
from fptfc_mj.scenario import from_dict, load, to_dict
from fptfc_mj.scenario.schema import Swarm
from fptfc_mj.scenario.swarm import edges, graph_matrices, shape_expressions, slot_positions
from fptfc_mj.sim.core import Simulation

SWARM_100 = paths.SCENARIOS / "swarm_100.yaml"


def _slots(**kw) -> np.ndarray:
    sw = Swarm(**kw)
    return slot_positions(sw, shape_expressions(sw)[0])


def test_shapes_by_hand():
    ring = _slots(followers=8, shape="circle", radius=0.5)
    np.testing.assert_allclose(np.linalg.norm(ring, axis=1), 0.5)
    np.testing.assert_allclose(ring[2], [0.0, 0.5], atol=1e-15)           # 90 degrees
    grid = _slots(followers=10, shape="grid", spacing=0.3)                 # 4 columns
    np.testing.assert_allclose(grid[:5], [[-0.45, -0.3], [-0.15, -0.3], [0.15, -0.3],
                                          [0.45, -0.3], [-0.45, -0.6]], atol=1e-15)
    v = _slots(followers=4, shape="v", spacing=1.0, angle=30.0)
    s, c = math.sin(math.radians(30)), math.cos(math.radians(30))
    np.testing.assert_allclose(v, [[s, -c], [-s, -c], [2 * s, -2 * c], [-2 * s, -2 * c]],
                               atol=1e-15)


def test_rotating_ring_velocity_is_the_derivative_of_its_offset():
    sw = Swarm(followers=6, shape="rotating_ring", radius=2.0, rate=0.7)
    from fptfc_mj.scenario import expr

    (ox, oy), (vx, vy), (ax, ay) = shape_expressions(sw)
    t, m, h = np.linspace(0, 3, 7)[:, None], np.arange(2, 8.0)[None], 1e-6
    ev = lambda src, tt: expr.parse(src, ("t", "m"), path="x")(t=tt, m=m)  # noqa: E731
    for pos, vel in ((ox, vx), (oy, vy), (vx, ax), (vy, ay)):
        fd = (ev(pos, t + h) - ev(pos, t - h)) / (2 * h)
        np.testing.assert_allclose(ev(vel, t), fd, atol=1e-6)


@pytest.mark.parametrize("topology", ["ring", "line", "tree", "knn"])
def test_topologies_are_rooted_at_follower_one(topology):
    sw = Swarm(followers=40, topology=topology, k=2, shape="grid", seed=3)
    pairs = edges(sw, _slots(followers=40, shape="grid"))
    assert not np.any(pairs[:, 0] == 0)                        # follower 1 hears no one
    assert np.all(pairs[:, 0] != pairs[:, 1])
    e = np.column_stack([pairs, np.ones(len(pairs))])
    assert graph.reached_from_pinned(40, e).all()
    dense = np.zeros((40, 40))
    dense[pairs[:, 0], pairs[:, 1]] = 1.0
    assert graph.rooted_spanning_tree(dense)
    if topology == "line":
        assert len(pairs) == 39
    if topology == "ring":
        assert len(pairs) == 2 * 39


def test_sparse_graph_operations_equal_the_dense_ones():
    rng = np.random.default_rng(0)
    sw = Swarm(followers=30, topology="knn", k=3, shape="circle", seed=1)
    pairs = edges(sw, _slots(followers=30, shape="circle"))
    w = rng.uniform(0.2, 1.5, len(pairs))
    dense_a = np.zeros((30, 30))
    dense_a[pairs[:, 0], pairs[:, 1]] = w
    d = graph.matrices(dense_a)
    s = graph.sparse_matrices(30, np.column_stack([pairs, w]))
    np.testing.assert_allclose(s.F.toarray(), d.F, atol=1e-15)
    x = rng.normal(size=(3, 30, 2))
    np.testing.assert_allclose(s.F @ x, d.F @ x, atol=1e-13)
    np.testing.assert_allclose(s.F_inv @ x, d.F_inv @ x, atol=1e-9)
    recv = x + rng.normal(size=x.shape)
    off, x0 = rng.normal(size=x.shape), rng.normal(size=(3, 1, 2))
    np.testing.assert_allclose(control.consensus_error(s.F, x, x0, off, recv),
                               control.consensus_error(d.F, x, x0, off, recv), atol=1e-12)


def _tiny(**swarm):
    raw = yaml.safe_load(SWARM_100.read_text())
    raw["swarm"].update({"followers": 6, **swarm})
    raw["horizon"] = 0.05
    raw["attacks"] = []
    return raw


@pytest.mark.parametrize("kind", controllers.KINDS)
def test_edges_and_the_equal_dense_adjacency_give_the_same_run(kind):
    """Every controller on a generated swarm's sparse graph against the same graph given as
    a dense adjacency (the baselines' local gains 1 / (d_m + c_m) read a sparse F too)."""
    data = _tiny(topology="tree", shape="v")
    data["controller"] = {**data.get("controller", {}), "kind": kind}
    sc = from_dict(data)
    g = graph_matrices(sc)
    assert isinstance(g.F, graph.SparseOperator)
    dense = to_dict(sc)
    a = np.zeros((6, 6))
    for m, n, w in sc.graph.edges:
        a[m - 1, n - 1] = w
    dense["graph"] = {"adjacency": a.tolist(), "normalize": True}
    dense["swarm"] = None
    sd = from_dict(dense)
    run_s, run_d = Simulation(sc).run(), Simulation(sd).run()
    assert run_s.complete and run_d.complete
    for name in ("pos", "pos_hat", "u_cmd", "sigma_hat"):
        np.testing.assert_allclose(run_s.arrays[name], run_d.arrays[name], rtol=0, atol=1e-9)


def test_swarm_generates_robots_and_refuses_given_ones():
    sc = from_dict(_tiny())
    assert len(sc.robots.initial_position) == 7 and sc.robots.leaders == (1,)
    assert sc.formation.zero_offset == (1,)
    bad = _tiny()
    bad["robots"]["initial_position"] = [[0, 0]] * 7
    with pytest.raises(ScenarioError) as err:
        from_dict(bad)
    assert err.value.path == "robots.initial_position"


@pytest.mark.parametrize("override", [
    "robots=7", 'graph="x"', "formation=[1]", "graph=[]", "robots=[]", "graph=false",
    "robots=null", "leader.position=[t]", "leader.position=[t, 0, 0]", 'leader.position="t"',
    'leader.position=["1/t", "0"]', 'leader.position=["0", "sqrt(-1)"]',
    'leader.position=["9**9**9", "0"]',
])
def test_a_bad_section_beside_a_swarm_is_refused_as_without_one(override):
    """The swarm writes into robots, graph and formation and places its start around the
    leader at t = 0: a section that is no mapping, or a leader position that is no pair
    or not finite at t = 0, gets the error the parser gives a scenario without a swarm
    (the paper's), at the key the user wrote."""
    errors = []
    for path in (paths.SCENARIOS / "paper.yaml", SWARM_100):
        with pytest.raises(ScenarioError) as err:
            load(path, [override])
        errors.append((err.value.path, err.value.message))
    assert errors[1] == errors[0]
    assert errors[1][0].split(".")[0].split("[")[0] == override.split(".")[0].split("=")[0]


def test_a_bad_section_in_a_swarm_file_is_one_line_exit_2(tmp_path, capsys):
    from fptfc_mj import cli

    raw = yaml.safe_load(SWARM_100.read_text())
    raw["robots"] = 7
    path = tmp_path / "s.yaml"
    path.write_text(yaml.safe_dump(raw))
    assert cli.main(["check", str(path)]) == 2
    assert capsys.readouterr().err == "fptfc-mj: error: robots: expected a mapping, got int 7\n"


@pytest.mark.parametrize("swarm, key", [
    ({"shape": "v", "spacing": 1.0e308}, "swarm.spacing"),
    ({"shape": "grid", "spacing": 1.0e300}, "swarm.spacing"),
    ({"shape": "grid", "spacing": 1.0e155}, "swarm.spacing"),
    ({"shape": "circle", "radius": 1.0e300}, "swarm.radius"),
    ({"shape": "rotating_ring", "radius": 1.0e300}, "swarm.radius"),
    ({"shape": "circle", "spacing": 1.0e300}, "swarm.spacing"),
])
@pytest.mark.parametrize("topology", ["knn", "ring"])
def test_slots_too_far_apart_for_a_float_are_refused_at_the_size_key(swarm, key, topology):
    """A squared distance overflows past ~1e154 m (the k-d tree then answers with an index
    past the last follower): refused at the key that sets the size, not at a generated
    graph.edges entry or in a scipy traceback."""
    with pytest.raises(ScenarioError) as err:
        from_dict(_tiny(topology=topology, followers=30, **swarm))
    assert err.value.path == key
    assert err.value.message.startswith(f"{swarm[key.split('.')[1]]!r} m spreads the "
                                        "formation's slots over")


def test_a_huge_but_computable_swarm_keeps_the_neighbours_of_a_small_one():
    """Below the overflow the knn graph is that of the same grid at unit spacing (k-nearest
    is scale-free; 2**500 scales every coordinate exactly). Such a swarm is refused as a
    scenario (its starts are past MuJoCo's range, below); its graph is still the same."""
    kw = {"followers": 30, "topology": "knn", "shape": "grid", "spread": 0.0}
    graphs = [edges(Swarm(**kw, spacing=s), _slots(**kw, spacing=s)) for s in (1.0, 2.0**500)]
    assert np.array_equal(graphs[0], graphs[1]) and len(graphs[0]) >= 29


@pytest.mark.parametrize("swarm, key, said", [
    ({"shape": "grid", "spacing": 1.0e10}, "swarm.spacing",
     "10000000000.0 m puts slots 5e+10 m from the origin at t = 0; "),
    ({"shape": "circle", "radius": 1.0e10}, "swarm.radius",
     "10000000000.0 m puts slots 1e+10 m from the origin at t = 0; "),
    ({"spread": 1.0e30}, "swarm.spread", "1e+30 m starts followers up to "),
    ({"spread": 1.0e308}, "swarm.spread", "1e+308 m starts followers up to "),
])
def test_starts_past_mujocos_range_are_refused_at_the_swarm_key(swarm, key, said):
    """A start at 1e10 m or more (mjMAXVAL) was a run diverged at t = 0 (mjWARN_BADQPOS),
    and check passed it; it is refused at the key that put it there, not at the generated
    robots.initial_position."""
    with pytest.raises(ScenarioError) as err:
        from_dict(_tiny(followers=30, **swarm))
    assert err.value.path == key
    assert err.value.message.startswith(said)
    assert err.value.message.endswith("MuJoCo takes a position, velocity or control of "
                                      "1e+10 (mjMAXVAL) or more as diverged")


@pytest.mark.parametrize("rate", [1.0e9, -3.0e9])
def test_a_rate_whose_formation_passes_mujocos_range_is_refused_at_swarm_rate(rate):
    """A rotating ring's generated velocity and acceleration (r w, r w^2) of 1e10 or more
    were refused at formation.acceleration[0], a key the file has not and may not have."""
    with pytest.raises(ScenarioError) as err:
        from_dict(_tiny(shape="rotating_ring", rate=rate))
    assert err.value.path == "swarm.rate"
    assert err.value.message.startswith("the generated formation.")


def test_shipped_swarm_scenarios_load():
    for name, count in (("swarm_100.yaml", 101), ("swarm_1000.yaml", 1001)):
        sc = load(paths.SCENARIOS / name)
        assert len(sc.robots.initial_position) == count
        assert graph.reached_from_pinned(
            count - 1, np.array(sc.graph.edges, float) - [1, 1, 0]).all()


def test_estimates_can_start_at_the_first_sensed_positions():
    raw = _tiny()
    raw["observer"]["start_at_sensed"] = True
    a = Simulation(from_dict(raw)).run().arrays
    fi = a["roles"] == 1
    np.testing.assert_allclose(a["pos_hat"][0, fi], a["pos"][0, fi], atol=1e-12)
    raw["observer"]["start_at_sensed"] = False
    b = Simulation(from_dict(raw)).run().arrays
    assert np.all(b["pos_hat"][0, fi] == 0.0)
