"""Training seeds come from SeedSequence, as evaluation's do (issue 26 part 4)."""

from __future__ import annotations

import numpy as np

from frontier4d.evaluation.seeding import derived_seed, map_hash, trial_seeds
from frontier4d.learning import dagger, training


def test_derived_seed_is_the_first_word_of_the_seed_sequence() -> None:
    ss = np.random.SeedSequence([7, 3, 11])
    assert derived_seed(7, 3, 11) == int(ss.generate_state(1, dtype=np.uint32)[0])


def test_evaluation_seeds_are_unchanged() -> None:
    t = trial_seeds(5, "generated-1", 3)
    for k, seed in ((1, t.env_seed), (2, t.policy_seed)):
        ss = np.random.SeedSequence([5, map_hash(t.map_name), 3, k])
        expected = ss.generate_state(1, dtype=np.uint32)[0]
        assert seed == int(expected)


def test_dqn_episode_seeds_are_per_stream_and_reproducible() -> None:
    online = [training.episode_seed(0, e) for e in range(2000)]
    demos = [training.episode_seed(0, e, training.DEMO_EPISODES) for e in range(2000)]
    assert len(set(online)) == 2000 and not set(online) & set(demos)
    assert training.episode_seed(0, 5) == training.episode_seed(0, 5) != training.episode_seed(1, 5)


def test_dagger_seeds_do_not_collide_above_a_thousand_episodes() -> None:
    # the old seed * 1_000_003 + iteration * 1_000 + episode gave episode 1000 of iteration 0 the seed
    # of episode 0 of iteration 1
    assert dagger.episode_seed(0, 0, 1000) != dagger.episode_seed(0, 1, 0)
    seeds = {dagger.episode_seed(3, it, e) for it in range(3) for e in range(1500)}
    assert len(seeds) == 4500
    assert dagger.episode_seed(3, 1, 0, dagger.DAGGER_SHUFFLE) not in seeds
