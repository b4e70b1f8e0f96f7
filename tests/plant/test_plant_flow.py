"""Flow perturbations (appendix D): the spec grammar, the medium velocity, and their effect on
the trajectory."""

from __future__ import annotations

import math

import numpy as np
import pytest

from pdfs_plant import FishPlant, FlowSpec, FlowSpecError
from pdfs_plant.flow import FlowField


def test_parse_the_example_and_round_trip():
    s = FlowSpec.parse("lateral=0.2,gust=0.2,jet=3:1.5,inflow=0.05")
    assert s.lateral_hz == 0.2 and s.lateral_amp == 0.05
    assert s.gust_frac == 0.2 and s.gust_period == 1.0
    assert s.inflow == 0.05
    assert len(s.jets) == 1 and s.jets[0].t0 == 3.0 and s.jets[0].duration == 1.5 and s.jets[0].speed == 0.15
    assert FlowSpec.parse(s.to_string()) == s
    assert FlowSpec.parse("") == FlowSpec() == FlowSpec.parse("none") == FlowSpec.parse(None)
    assert FlowSpec().to_string() == "none"
    two = FlowSpec.parse("jet=1:0.5:-0.2, jet=4:1, lateral=0.1:0.08")
    assert [j.speed for j in two.jets] == [-0.2, 0.15] and two.lateral_amp == 0.08


@pytest.mark.parametrize("text, words", [
    ("lateral", "no value"),
    ("wind=0.3", "unknown flow part"),
    ("lateral=abc", "not a number"),
    ("lateral=0", "must be > 0"),
    ("lateral=0.2,lateral=0.3", "given twice"),
    ("gust=0.2", "needs a mean inflow"),
    ("inflow=0.05,gust=1.5", "below 1"),
    ("jet=3", "takes 2 to 5"),
    ("jet=3:1:0.2:0.5", "needs both X0 and WIDTH"),
    ("jet=3:1:0.2:0.5:0", "plume width"),
    ("jet=3:-1", "must be > 0"),
    ("inflow=-0.1", ">= 0"),
    ("inflow=0.1,,jet=1:1", "empty part"),
    ("lateral=nan", "finite"),
])
def test_bad_specs_say_what_to_fix(text, words):
    with pytest.raises(FlowSpecError, match=words):
        FlowSpec.parse(text)


def test_medium_velocity_terms():
    rngs = [np.random.default_rng(1), np.random.default_rng(2)]
    spec = FlowSpec.parse("inflow=0.1,gust=0.2:0.5,lateral=0.25:0.04,jet=2:1:0.3")
    ff = FlowField(spec, rngs)
    t = np.arange(0, 20, 0.01)
    v0 = np.stack([ff.velocity(np.array([x, x]))[0] for x in t])
    # gusts: the inflow speed stays within +-20 %, and it does vary
    speed = -v0[:, 0]
    assert speed.min() >= 0.08 - 1e-12 and speed.max() <= 0.12 + 1e-12 and np.ptp(speed) > 0.02
    # lateral: 0.25 Hz with 0.04 m/s amplitude (plus the jet inside its window)
    lat = v0[:, 1].copy()
    outside = (t < 2) | (t > 3)
    z = np.exp(-2j * math.pi * 0.25 * t[outside])
    amp = 2 * abs((lat[outside] * z).mean())
    assert amp == pytest.approx(0.04, rel=0.05)
    # the jet adds 0.3 m/s in the middle of its window and nothing outside
    mid = np.argmin(abs(t - 2.5))
    base = 0.04 * math.sin(2 * math.pi * 0.25 * 2.5 + ff._lat_phase[0])
    assert lat[mid] - base == pytest.approx(0.3, abs=1e-9)
    # two fish, two realisations; the same seed, the same realisation
    v1 = np.stack([ff.velocity(np.array([x, x]))[1] for x in t[:200]])
    assert not np.allclose(v0[:200], v1)
    again = FlowField(spec, [np.random.default_rng(1)])
    assert np.array_equal(again.velocity(np.array([4.2])), ff.velocity(np.array([4.2, 4.2]))[:1])
    w_a = np.stack([FlowField(spec, [np.random.default_rng(9)]).velocity(np.array([x]))[0] for x in (1.0, 7.0)])
    w_b = FlowField(spec, [np.random.default_rng(9)]).velocity(np.array([1.0]))[0]
    assert np.array_equal(w_a[0], w_b)  # independent of the order and times of the calls


def _drive(flow, seconds=6.0, seed=0):
    p = FishPlant(flow=flow, seed=seed)
    a = math.radians(20)
    ph = np.array([0.0, -math.pi / 3, -2 * math.pi / 3])
    tr = []
    for _ in range(int(seconds * 200)):
        p.step(a * np.sin(2 * math.pi * 3.0 * p.t + ph), 5)
        tr.append(p.pose().copy())
    return p, np.array(tr)


@pytest.fixture(scope="module")
def still():
    return _drive(None)


def test_inflow_slows_the_fish(still):
    _, tr0 = still
    _, tr = _drive("inflow=0.1")
    assert tr[-1, 0] < tr0[-1, 0] - 0.4  # 0.1 m/s head-on current for 6 s


def test_lateral_oscillation_moves_the_fish_sideways(still):
    _, tr0 = still
    p, tr = _drive("lateral=0.3:0.1")
    dev = tr[:, 1] - tr0[:, 1]
    assert np.ptp(dev) > 0.05
    assert np.all(np.isfinite(tr))


def test_jet_pushes_during_its_window(still):
    _, tr0 = still
    _, tr = _drive("jet=2:1.5:0.2")
    t = (np.arange(len(tr)) + 1) * 0.005
    dev = tr[:, 1] - tr0[:, 1]
    assert np.abs(dev[t < 2.0]).max() < 1e-9  # identical before the jet
    assert dev[np.argmin(abs(t - 4.0))] > 0.05  # pushed towards +y


def test_gusts_are_seeded(still):
    _, a = _drive("inflow=0.05,gust=0.2:0.3", seed=1)
    _, b = _drive("inflow=0.05,gust=0.2:0.3", seed=1)
    _, c = _drive("inflow=0.05,gust=0.2:0.3", seed=2)
    assert np.array_equal(a, b)
    assert np.abs(a - c).max() > 1e-4


def test_jet_plume_round_trip_and_profile():
    s = FlowSpec.parse("jet=1:2:0.2:0.8:0.3")
    (j,) = s.jets
    assert (j.x0, j.width) == (0.8, 0.3) and FlowSpec.parse(s.to_string()) == s
    assert j.profile(np.array([0.8]))[0] == 1.0
    assert j.profile(np.array([0.95]))[0] == pytest.approx(math.exp(-1.0))  # 1/e at half width
    assert FlowSpec.parse("jet=1:2").jets[0].profile(None) == 1.0  # uniform jet


def test_jet_plume_acts_only_where_the_fish_is(still):
    """A plume far from the fish's path changes nothing; one across its path pushes it while
    it crosses, less than a uniform jet of the same speed and window."""
    p0, tr0 = still
    _, far = _drive("jet=1:4:0.2:50:0.3")
    assert np.abs(far - tr0).max() < 1e-12
    _, near = _drive("jet=1:4:0.2:0.6:0.3")
    _, uniform = _drive("jet=1:4:0.2")
    dy_near = near[-1, 1] - tr0[-1, 1]
    dy_uniform = uniform[-1, 1] - tr0[-1, 1]
    assert 0.005 < dy_near < 0.8 * dy_uniform, (dy_near, dy_uniform)


def test_jet_plume_same_in_the_batch_and_the_inline_plant():
    from pdfs_plant import PlantBatch

    flow = "jet=0.5:2:0.2:0.3:0.3"
    p = FishPlant(flow=flow, seed=4)
    b = PlantBatch(2, flow=flow, seed=4)
    a = math.radians(20)
    ph = np.array([0.0, -math.pi / 3, -2 * math.pi / 3])
    for _ in range(600):
        sp = a * np.sin(2 * math.pi * 3.0 * p.t + ph)
        p.step(sp, 5)
        b.step(sp, 5)
    assert np.allclose(p.pose(), b.pose()[0], rtol=0, atol=1e-9)
    assert abs(p.pose()[1]) > 1e-3  # the plume did push


def _batch_run(flow, n=4, seed=7, frames=500):
    from pdfs_plant import PlantBatch

    b = PlantBatch(n, flow=flow, seed=seed, nthread=1)
    a = math.radians(20)
    ph = np.array([0.0, -math.pi / 3, -2 * math.pi / 3])
    for k in range(frames):
        b.step(a * np.sin(2 * math.pi * 3.0 * (k * 0.005) + ph), 5)
        if k == frames // 2:
            b.reset(idx=[1, 2])            # per-fish resets redraw per-fish realisations
    return b, b.pose(), b.energy_j


def test_per_fish_flows_give_each_fish_what_it_would_get_alone():
    """A batch with a list of flows: fish i moves bitwise as fish i of a batch where every fish
    has fish i's flow (same seed), resets of some fish included; specs are dealt round-robin."""
    mix = ["", "inflow=0.05,gust=0.2", "lateral=0.2:0.1", "jet=0.5:1:0.2:0.3:0.3"]
    b, pose, energy = _batch_run(mix)
    assert b.flow is None and list(b.flows) == [FlowSpec.parse(s) for s in mix]
    for i, spec in enumerate(mix):
        _, p1, e1 = _batch_run(spec)
        assert np.array_equal(pose[i], p1[i]), (i, spec)
        assert energy[i] == e1[i]
    still = _batch_run("")[1]
    assert np.all(np.abs(pose[1:] - still[1:]).max(axis=1) > 1e-3)   # each flow did act


def test_per_fish_flow_lists_are_checked_and_dealt_round_robin():
    from pdfs_plant import PlantBatch

    b = PlantBatch(5, flow=["", "lateral=0.2"], seed=0, nthread=1)
    assert [s.is_still for s in b.flows] == [True, False, True, False, True]
    assert PlantBatch(3, flow=["lateral=0.2"] * 3, seed=0, nthread=1).flow == FlowSpec.parse("lateral=0.2")
    with pytest.raises(FlowSpecError, match="at most one per fish"):
        PlantBatch(2, flow=["", "", "lateral=0.2"])
    with pytest.raises(FlowSpecError, match="empty list"):
        PlantBatch(2, flow=[])
    with pytest.raises(FlowSpecError, match="unknown flow part"):
        PlantBatch(2, flow=["", "wind=3"])
