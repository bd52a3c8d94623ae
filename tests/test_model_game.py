"""The game: head-on, crossing, groups, walls, and the Nash property of sequential best response."""
import numpy as np

from pipeline.model.game import (pedestrian_agent, play, robot_agent, solve_perspective)
from pipeline.model.groups import recognise_groups
from pipeline.model.kinematics import substeps
from pipeline.model.params import load_params
from scenes.obstacles import obstacle_map

P = load_params()
BETA = P.beta_m


def ped(i, x, y, vx, vy):
    return pedestrian_agent([i], [[x, y]], [[vx, vy]], P)


def min_pair_distance(result, k=6):
    """Smallest distance between members of different agents over the horizon (fine samples)."""
    pts = [substeps(p, k) for p in result.paths]
    best = np.inf
    for a in range(len(pts)):
        for b in range(a + 1, len(pts)):
            d = np.linalg.norm(pts[a][:, None] - pts[b][None], axis=-1)
            best = min(best, d.min())
    return best


def deviates(result, i):
    return not np.all(result.table.u[result.strategies[i]] == 0)


def test_head_on_pair_both_deviate_keep_beta_and_reach_their_goals():
    a = ped(1, 0.0, 0.0, 1.2, 0.0)
    b = ped(2, 8.0, 0.1, -1.2, 0.0)
    straight = play([a, b], P.with_(max_iterations=1))
    assert straight.collision_agents.all()           # the first estimates collide
    r = solve_perspective([a, b], P)
    assert r.converged
    assert deviates(r, 0) and deviates(r, 1)          # both step aside
    # each passes on its own right: a (heading +x) goes to −y, b (heading −x) to +y
    assert r.paths[0][0, :, 1].min() < -0.3 and r.paths[1][0, :, 1].max() > 0.4
    # in the Nash game only one needs to yield, and the pair keeps the vital space
    n = play([a, b], P)
    assert n.converged and (deviates(n, 0) != deviates(n, 1))
    assert min_pair_distance(n) >= BETA - 1e-9
    # goals: back on the line at the end of the horizon, within one step of the goal
    for res in (r, n):
        for k, ag in enumerate([a, b]):
            assert np.linalg.norm(res.paths[k][0, -1] - ag.goal) < 0.6


def test_crossing_agents_keep_the_vital_space_at_equilibrium():
    # A eastbound and B northbound reach (4.8, 0) at the same time
    a = ped(1, 0.0, 0.0, 1.0, 0.0)
    b = ped(2, 4.8, -4.8, 0.0, 1.0)
    assert play([a, b], P.with_(max_iterations=1)).collision_agents.all()
    r = play([a, b], P)
    assert r.converged and not r.fallback.any()
    assert min_pair_distance(r) >= BETA - 1e-9
    assert deviates(r, 0) or r.decelerated[0]


def test_a_group_moves_as_one():
    pos = np.array([[0.0, 0.0], [0.0, 0.8], [10.0, 0.4]])
    vel = np.array([[1.2, 0.0], [1.2, 0.05], [-1.2, 0.0]])
    groups = recognise_groups(pos, vel, max_distance=P.group_distance_m,
                              max_heading=P.group_heading_rad, min_speed=P.min_moving_speed_mps)
    assert groups == [[0, 1], [2]]
    agents = [pedestrian_agent([10 + k for k in g], pos[g], vel[g], P) for g in groups]
    r = solve_perspective(agents, P)
    paths = r.member_paths()
    offset = paths[10] - paths[11]
    np.testing.assert_allclose(offset, np.repeat(offset[:1], len(offset), axis=0), atol=1e-12)
    np.testing.assert_allclose(offset[0], [0.0, -0.8], atol=1e-12)
    assert deviates(r, 0)                              # the pair steps aside together
    assert min_pair_distance(r) >= BETA - 1e-9


def test_standing_or_diverging_people_are_not_grouped():
    pos = np.array([[0.0, 0.0], [0.0, 0.8], [5.0, 0.0], [5.0, 0.8]])
    vel = np.array([[0.1, 0.0], [0.1, 0.0], [1.2, 0.0], [0.0, 1.2]])
    groups = recognise_groups(pos, vel, max_distance=P.group_distance_m,
                              max_heading=P.group_heading_rad, min_speed=P.min_moving_speed_mps)
    assert groups == [[0], [1], [2], [3]]


def test_a_wall_is_avoided():
    grid = np.zeros((400, 400), dtype=bool)       # 4 × 4 m at 1 cm, origin (0, 0)
    grid[150:250, 300:305] = True                 # wall x ≈ 3.0–3.04 m, y 1.5–2.5 m
    om = obstacle_map(grid, (0.0, 0.0), 0.01)
    a = ped(1, 0.5, 2.0, 1.0, 0.0)
    r = play([a], P, om)
    assert r.collision_obstacles[0]               # the straight first estimate meets the wall
    assert deviates(r, 0) and not r.fallback[0]
    assert not om.occupied(substeps(r.paths[0], 50)).any()
    straight = np.array([[[0.5, 2.0], [1.7, 2.0], [2.9, 2.0], [4.1, 2.0], [5.3, 2.0]]])
    assert om.occupied(substeps(straight, 50)).any()
    # the wall (5 cm) lies between two of the 4-per-step samples, yet it is not stepped over
    assert not om.occupied(substeps(straight, P.obstacle_substeps)).any()


def test_returned_equilibrium_admits_no_profitable_unilateral_deviation():
    rng = np.random.default_rng(7)
    agents = []
    for k in range(6):      # a small crossing crowd: three eastbound, three northbound
        if k % 2 == 0:
            agents.append(ped(k, rng.uniform(-1, 0), rng.uniform(-1.5, 1.5) + 0.0, 1.1, 0.0))
        else:
            agents.append(ped(k, rng.uniform(2, 4), rng.uniform(-5, -3), 0.0, 1.2))
    agents.append(robot_agent(0, [0.5, -3.0], np.pi / 4, 1.0, [6.0, 3.0]))
    r = play(agents, P)
    assert r.converged
    assert r.collision_agents.any()
    for i in range(len(agents)):
        J, feasible = r.unilateral_costs(i)
        s = r.strategies[i]
        assert feasible[s]
        heading_only = np.zeros_like(feasible)
        heading_only[:r.table.n_heading] = True
        # no feasible heading strategy (all 2401) — nor deceleration — is cheaper
        assert J[s] <= J[feasible & heading_only].min() + 1e-12
        assert J[s] <= J[feasible].min() + 1e-12


def test_iteration_cap_is_reported():
    a = ped(1, 0.0, 0.0, 1.2, 0.0)
    b = ped(2, 8.0, 0.1, -1.2, 0.0)
    r = play([a, b], P.with_(max_iterations=1))
    assert not r.converged and r.iterations == 1
    r = play([a, b], P)
    assert r.converged and r.iterations == 2      # one sweep of changes, one that confirms


def test_boxed_in_agent_falls_back_and_is_flagged():
    # a ring of 8 standing people 0.7 m around a walker: no strategy keeps β from all of them
    ang = np.arange(8) * np.pi / 4
    ring = [ped(10 + k, 0.7 * np.cos(t) + 0.0, 0.7 * np.sin(t), 0.0, 0.0) for k, t in enumerate(ang)]
    walker = ped(1, 0.0, 0.0, 1.0, 0.0)
    r = play([walker] + ring, P)
    assert r.converged
    # the gaps (0.54 m chords) are narrower than the relaxed vital space (0.693 m), so the
    # walker has no feasible strategy and takes the least violating one
    assert r.fallback[0]
    J, feasible = r.unilateral_costs(0)
    assert not feasible.any()
    va = r._game.violation(0, r.strategies)
    assert va[r.strategies[0]] <= va.min() + 1e-4


def test_prefix_tree_check_equals_the_direct_check_of_all_strategies():
    from pipeline.model.game import _Game
    rng = np.random.default_rng(3)
    agents = [ped(k, *rng.uniform(-3, 3, 2), *rng.normal(0, 1.0, 2)) for k in range(8)]
    agents.append(pedestrian_agent([50, 51], [[0.0, 0.0], [0.0, 0.7]], [[1.0, 0.0], [1.0, 0.0]], P))
    game = _Game(agents, P, None)
    strategies = rng.integers(0, game.table.n_heading, len(agents))
    for i in range(len(agents)):
        direct = game.violation(i, strategies)[:game.table.n_heading]
        tree = game.heading_violation(i, strategies, amount=True)
        np.testing.assert_allclose(tree, direct, atol=1e-9)
        np.testing.assert_array_equal(game.heading_violation(i, strategies, amount=False), direct > 0)
        assert (direct > 0).any()          # the check is not vacuous in this crowd
        # the pruning of far sample points in `others` changes nothing
        from pipeline.model.costs import vital_space_violation
        allpts = game.current_sub(strategies)[game.nb_rows[i]]
        dense = vital_space_violation(game.vital_points(i), allpts, game.pair_beta(i))
        np.testing.assert_allclose(game.violation(i, strategies), dense, atol=1e-9)
