"""The batched continuous world equals M single envs; the observed map equals a full segmentation."""
from __future__ import annotations

import numpy as np
import pytest

from learned.batched_uav import BatchedUAVEnv
from learned.observed_map import ObservedMaps
from learned.rewards import RewardConfig
from learned.uav_geometry import RayCaster
from learned.uavenv import UAVConfig, UAVNavEnv
from worldgen.continuous import ContinuousWorld
from worldgen.errors import ParameterError
from worldgen.registry import load_world
from worldgen.segmentation import SegmentationParams, segment


@pytest.mark.parametrize("name, cfg", [
    ("fig13", UAVConfig(reward=RewardConfig(reading="potential", rs="hard"), map="observed", step_cap=20)),
    ("env1", UAVConfig(reward=RewardConfig(reading="literal", rs="soft"), crash="refuse", step_cap=15)),
    ("london", UAVConfig(reward=RewardConfig(model="traditional"), step_cap=12)),
])
def test_batched_equals_single_envs(name, cfg):
    M, T = 4, 40
    batch = BatchedUAVEnv(name, M, cfg, seeds=range(10, 10 + M))
    singles = [UAVNavEnv(name, config=cfg) for _ in range(M)]
    obs = batch.reset()
    for m, env in enumerate(singles):
        o, _ = env.reset(seed=m)
        np.testing.assert_array_equal(obs[m], o)
    rng = np.random.default_rng(5)
    ends = 0
    for _ in range(T):
        # mostly toward the goal, so that episodes also reach, crash and truncate
        acts = batch.sample_actions()
        acts[:, 1] = np.where(rng.random(M) < 0.5, acts[:, 1], np.arctan2(*(batch.core.goal_xy - batch.core.pos).T[::-1]))
        st = batch.step(acts)
        for m, env in enumerate(singles):
            o, r, term, trunc, info = env.step(acts[m])
            np.testing.assert_array_equal(st.next_obs[m], o)
            assert st.reward[m] == r and st.terminated[m] == term and st.truncated[m] == trunc
            assert st.crashed[m] == info["crashed"] and st.reached[m] == info["reached"]
            if term or trunc:
                ends += 1
                o, _ = env.reset()
                np.testing.assert_array_equal(st.obs[m], o)
    assert ends > 0
    assert (batch.episodes > 0).any()


def test_seeds_give_each_agent_its_own_action_stream():
    a = BatchedUAVEnv("fig13", 3, seeds=[1, 2, 1]).sample_actions()
    assert (a[0] == a[2]).all() and not (a[0] == a[1]).all()
    with pytest.raises(ParameterError):
        BatchedUAVEnv("fig13", 3, seeds=[1, 2])
    with pytest.raises(ParameterError):
        BatchedUAVEnv("fig13", 0)


@pytest.mark.parametrize("name, region, parts", [("fig13", 6, 2), ("env1", 6, 2), ("env1", 5, 1), ("london", 6, 2)])
def test_incremental_observed_segmentation_equals_full_recompute(name, region, parts):
    w = load_world(name)
    rc = RayCaster(ContinuousWorld.from_world(w), 36, 6 * w.cell_size)
    params = SegmentationParams(region, parts)
    om = ObservedMaps(w.occ, params, w.goal, 3)
    empty = segment(np.zeros(w.shape, dtype=bool), params, goal=w.goal)
    assert (om.table[0] == empty.table).all() and (om.multiplier[0] == empty.multiplier(w.goal)).all()
    free = np.argwhere(~w.occ)
    rng = np.random.default_rng(2)
    redone = 0
    for _ in range(12):
        cells = free[rng.integers(len(free), size=3)]
        _, hits = rc.cast((cells[:, ::-1] + 0.5) * w.cell_size)
        redone += om.observe(hits)
    assert redone > 0
    for m in range(3):
        assert not (om.occ[m] & ~w.occ).any()          # the observed map is a sub-map of the true one
        full = segment(om.occ[m], params, goal=w.goal)
        np.testing.assert_array_equal(om.table[m], full.table)
        np.testing.assert_array_equal(om.multiplier[m], full.multiplier(w.goal))
    om.reset(np.array([True, False, False]))
    assert not om.occ[0].any() and om.occ[1].any()


class FullCopyObservedMaps(ObservedMaps):
    """Reference: the reset as it was first written, every map copied back whole from the initial one."""

    def reset(self, which: np.ndarray) -> None:
        idx = np.flatnonzero(which)
        self.occ[idx] = self._occ0
        self.multiplier[idx] = self._mult0
        self.table[idx] = self._table0
        self.tile_m[idx] = self._tile_m0


@pytest.mark.parametrize("name, region, parts", [("fig13", 6, 2), ("env1", 5, 1), ("london", 6, 2)])
def test_dirty_region_reset_equals_full_copy_over_random_episodes(name, region, parts):
    """Random episodes with restarts: the reset that copies back only the regions an episode changed
    leaves every array bit-equal to the whole-map copy, and the maps equal a full segmentation."""
    w = load_world(name)
    rc = RayCaster(ContinuousWorld.from_world(w), 36, 6 * w.cell_size)
    params = SegmentationParams(region, parts)
    M = 4
    fast, ref = ObservedMaps(w.occ, params, w.goal, M), FullCopyObservedMaps(w.occ, params, w.goal, M)
    _, start_hits = rc.cast(np.array(w.cell_to_xy(w.start))[None])
    fast.set_initial(start_hits[0])
    ref.set_initial(start_hits[0])
    seen = [fast.occ[0].copy() for _ in range(M)]              # plain reference of each observed map
    free = np.argwhere(~w.occ)
    rng = np.random.default_rng(4)
    resets = redone = 0
    for step in range(40):
        cells = free[rng.integers(len(free), size=M)]
        _, hits = rc.cast((cells[:, ::-1] + 0.5) * w.cell_size)
        which = rng.random(M) < 0.8
        redone += fast.observe(hits, which)
        ref.observe(hits, which)
        for m in np.flatnonzero(which):
            r, c = hits[m][hits[m, :, 0] >= 0].T
            seen[m][r[w.occ[r, c]], c[w.occ[r, c]]] = True
        done = rng.random(M) < 0.2
        fast.reset(done)
        ref.reset(done)
        for m in np.flatnonzero(done):
            seen[m] = fast._occ0.copy()
        resets += done.sum()
        for a in ("occ", "multiplier", "table", "tile_m"):
            np.testing.assert_array_equal(getattr(fast, a), getattr(ref, a), err_msg=f"{a} after step {step}")
        if step % 8 == 7:
            for m in range(M):
                np.testing.assert_array_equal(fast.occ[m], seen[m])
                full = segment(seen[m], params, goal=w.goal)
                np.testing.assert_array_equal(fast.table[m], full.table)
                np.testing.assert_array_equal(fast.multiplier[m], full.multiplier(w.goal))
    assert resets >= 10 and redone > 0


def test_an_agent_that_stays_put_keeps_the_readings_of_its_position():
    b = BatchedUAVEnv("env1", 4, UAVConfig(map="observed", reward=RewardConfig(rs="hard")), seeds=range(4))
    b.reset()
    for _ in range(3):
        b.step(b.sample_actions())
    before = [b.core.readings.copy(), b.core.observed.occ.copy(), b.core.observed.multiplier.copy()]
    acts = b.sample_actions()
    acts[:2, 0] = 0.0                                   # agents 0 and 1 hover, 2 and 3 fly
    st = b.step(acts)
    d, _ = b.core.rays.cast(st.position)
    np.testing.assert_array_equal(st.next_obs[:, :36], np.minimum(d / b.core.sensor_range, 1.0).astype(np.float32))
    for a, was in zip((b.core.observed.occ, b.core.observed.multiplier), before[1:]):
        np.testing.assert_array_equal(a[:2], was[:2])
    np.testing.assert_array_equal(b.core.readings[:2], before[0][:2])


def test_agent_masks_of_the_wrong_length_are_refused():
    b = BatchedUAVEnv("fig13", 3, UAVConfig(map="observed"))
    with pytest.raises(ParameterError):
        b.core.reset(np.ones(2, dtype=bool))
    with pytest.raises(ParameterError):
        b.core.observed.observe(np.full((3, 36, 2), -1), np.ones(4, dtype=bool))


def test_observed_map_mode_sees_walls_and_changes_the_rs_reward():
    w = load_world("fig13")
    cfg = RewardConfig(rs="hard")
    env = UAVNavEnv(w, map="observed", reward=cfg)
    env.reset()
    obs_map = env.core.observed
    assert obs_map.occ[0].sum() > 0
    assert not (obs_map.occ[0] & ~w.occ).any()
    known = UAVNavEnv(w, reward=cfg)
    known.reset()
    # with only a few walls seen, more cells keep multiplier 1 than on the true map
    assert obs_map.multiplier[0].sum() > known.core.reward.known_multiplier.sum()
