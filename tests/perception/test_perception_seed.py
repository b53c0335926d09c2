"""Each episode its own perception random stream: trials of one experiment do not share the
error model's residual sequence (or the oracle's faults), and the same seed repeats it."""

import numpy as np

from optnav.messages import EpisodeContext
from optnav.navigators import make_controller
from optnav.navigators.common import make_perception
from optnav.scenario import load_scenario


def _sequence(perception, n: int = 40) -> np.ndarray:
    proc = perception.impl.process_
    return np.array([proc.step(0.2 * k)[:2] for k in range(n)])


def test_error_model_stream_follows_the_episode_seed():
    sc = load_scenario("paper-vision", ["perception.mode=error-model"])
    p = make_perception(sc)
    p.reset(11)
    a = _sequence(p)
    p.reset(12)
    b = _sequence(p)
    p.reset(11)
    c = _sequence(p)
    assert np.array_equal(a, c)  # same seed, same sequence
    assert not np.allclose(a, b)  # another episode, another sequence
    assert np.std(a[:, 0]) > 0  # the model does draw errors here


def test_navigator_reset_reseeds_its_perception():
    """The vision navigator's reset(ctx) hands the episode's seed to its perception."""
    sc = load_scenario("paper-vision", ["perception.mode=error-model"])
    ctl = make_controller(sc.controller.kind, sc)
    seqs = []
    for seed in (101, 102, 101):
        ctl.reset(EpisodeContext(scenario=sc, field=None, route=None, geo=None, dt=0.05, seed=seed))
        seqs.append(_sequence(ctl.perception))
    assert np.array_equal(seqs[0], seqs[2])
    assert not np.allclose(seqs[0], seqs[1])


def test_oracle_faults_follow_the_episode_seed():
    sc = load_scenario("paper-vision", ["perception.mode=oracle", "perception.oracle_noise=0.05"])
    p = make_perception(sc)
    draws = []
    for seed in (5, 6, 5):
        p.reset(seed)
        draws.append(p.impl.rng.random(4))
    assert np.array_equal(draws[0], draws[2]) and not np.allclose(draws[0], draws[1])


def test_reseed_keeps_the_error_scale():
    """A reseeded error model draws at the scenario's error_model_scale, not at the fitted 1."""
    sc = load_scenario("paper-vision", ["perception.mode=error-model", "perception.error_model_scale=0.5"])
    full = load_scenario("paper-vision", ["perception.mode=error-model", "perception.error_model_scale=1.0"])
    p, q = make_perception(sc), make_perception(full)
    p.reset(3)
    q.reset(3)
    a, b = _sequence(p, 200), _sequence(q, 200)
    np.testing.assert_allclose(np.std(a, axis=0), 0.5 * np.std(b, axis=0), rtol=1e-6)
