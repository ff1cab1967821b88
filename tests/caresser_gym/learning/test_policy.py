"""Tests of the learning component (caresser_gym.learning.policy): Policy files, planning, MCE-IRL."""

import json

import jax
import numpy as np
import pytest

from caresser_gym.bn.inference import therapist_level_table
from caresser_gym.learning.evaluation import action_match
from caresser_gym.learning.policy import (
    LearningConfig,
    Policy,
    learn,
    load_reward,
    plan,
    save_reward,
)
from caresser_gym.patients.profile import default_patient
from caresser_gym.sim.goal import GoalConfig, run_goal, therapist_policy

# Planning is compared with float64 numpy backward induction.
pytestmark = pytest.mark.usefixtures("float64")


@pytest.fixture(scope="module")
def profile():
    return default_patient()


def test_policy_json_round_trip_keeps_probabilities_exactly(tmp_path):
    rng = np.random.default_rng(0)
    probs = rng.dirichlet(np.ones(7), size=61)
    policy = Policy(probs)
    path = policy.save(tmp_path / "policy.json")
    loaded = Policy.load(path)
    np.testing.assert_array_equal(loaded.probabilities, policy.probabilities)
    data = json.loads(path.read_text())
    assert data["format"] == "caresser-policy/1" and data["n_states"] == 61
    assert data["states"][32]["tokens_placed"] == 2 and data["states"][32]["attempt"] == 3
    assert data["states"][5]["level"] == int(probs[5].argmax())


def test_policy_rejects_bad_tables(tmp_path):
    with pytest.raises(ValueError, match=r"shape \(61, L\)"):
        Policy(np.full((36, 7), 1 / 7))
    with pytest.raises(ValueError, match="state 3 sum to"):
        bad = np.full((61, 7), 1 / 7)
        bad[3, 0] = 0.9
        Policy(bad)
    with pytest.raises(ValueError, match="non-negative"):
        Policy(np.full((61, 7), np.nan))
    (tmp_path / "p.json").write_text('{"format": "other"}')
    with pytest.raises(ValueError, match="caresser-policy/1"):
        Policy.load(tmp_path / "p.json")
    (tmp_path / "q.json").write_text('{"format": "caresser-policy/1", "states": []}')
    with pytest.raises(ValueError, match="'n_states' is a required property"):
        Policy.load(tmp_path / "q.json")


def test_from_levels_and_uniform_policies():
    levels = np.arange(61) % 7
    policy = Policy.from_levels(levels, 7)
    assert policy.deterministic and np.array_equal(policy.levels, levels)
    uniform = Policy.uniform()
    assert not uniform.deterministic and np.allclose(uniform.probabilities, 1 / 7)


def test_plan_equals_numpy_backward_induction(mdp):
    rng = np.random.default_rng(1)
    reward = rng.normal(size=(61, 7))
    reward[mdp.layout.terminal] = 0
    policy, q = plan(mdp, reward)
    v = np.zeros(61)
    for _ in range(mdp.horizon):
        q_ref = reward + mdp.transition_matrix @ v
        v = q_ref.max(axis=1)
    np.testing.assert_allclose(q, q_ref, atol=1e-9)
    live = np.arange(mdp.layout.n_live)
    assert np.array_equal(policy.levels[live], q_ref.argmax(axis=1)[live])


def test_plan_boltzmann_policy_is_a_softmax_of_q(mdp):
    rng = np.random.default_rng(2)
    reward = rng.normal(size=(61, 7))
    reward[mdp.layout.terminal] = 0
    # Two steps, not the default 20: the softmax of the first step's Q is the same relation at
    # any horizon, and the unrolled 20-step Boltzmann plan is a program no other test here runs.
    config = LearningConfig(policy="boltzmann", temperature=0.5, horizon=2)
    policy, q = plan(mdp, reward, config)
    expected = np.exp((q - q.max(axis=1, keepdims=True)) / 0.5)
    expected /= expected.sum(axis=1, keepdims=True)
    live = np.arange(mdp.layout.n_live)
    np.testing.assert_allclose(policy.probabilities[live], expected[live], atol=1e-9)


def soft_backward_induction(mdp, reward):
    """The maximum-causal-entropy plan by numpy: ``Q = R + T V``, ``V = log sum_a exp Q`` over
    the horizon, the absorbing terminal state worth 0; the first step's Q and policy."""
    v = np.zeros(mdp.n_states)
    for _ in range(mdp.horizon):
        q = reward + mdp.transition_matrix @ v
        top = q.max(axis=1, keepdims=True)
        v = (top + np.log(np.exp(q - top).sum(axis=1, keepdims=True)))[:, 0]
        v[mdp.layout.terminal] = 0.0
    return q, np.exp(q - v[:, None])


def test_plan_mce_policy_is_the_soft_backward_induction_of_the_reward(mdp):
    rng = np.random.default_rng(4)
    reward = rng.normal(size=(61, 7))
    reward[mdp.layout.terminal] = 0
    policy, q = plan(mdp, reward, LearningConfig(policy="mce"))
    q_ref, pi_ref = soft_backward_induction(mdp, reward)
    live = np.arange(mdp.layout.n_live)
    np.testing.assert_allclose(q[live], q_ref[live], atol=1e-9)
    np.testing.assert_allclose(policy.probabilities[live], pi_ref[live], atol=1e-9)
    np.testing.assert_allclose(policy.probabilities.sum(axis=1), 1.0, atol=1e-12)
    assert not policy.deterministic and np.all(policy.probabilities[live] > 0)


def test_plan_greedy_policy_is_one_hot_on_the_argmax_of_q(mdp):
    rng = np.random.default_rng(5)
    reward = rng.normal(size=(61, 7))
    reward[mdp.layout.terminal] = 0
    policy, q = plan(mdp, reward, LearningConfig(policy="greedy"))
    assert policy.deterministic and LearningConfig().deterministic
    live = np.arange(mdp.layout.n_live)
    np.testing.assert_array_equal(policy.probabilities[live], np.eye(7)[q[live].argmax(axis=1)])
    assert not LearningConfig(policy="mce").deterministic


def test_the_mce_policy_is_the_one_mce_irl_fits_to_goal_episodes(profile, mdp):
    from caresser_gym.learning.policy import fit_reward

    episodes = run_goal(profile.patient, profile.therapist, GoalConfig(), np.random.default_rng(3))
    reward, result = fit_reward(mdp, episodes.demonstrations())
    policy, _ = plan(mdp, reward, LearningConfig(policy="mce"))
    fitted = np.asarray(result.policy)[0]
    live = np.arange(mdp.layout.n_live)
    np.testing.assert_allclose(policy.probabilities[live], fitted[live], atol=1e-8)
    learned = learn(mdp, episodes, LearningConfig(policy="mce"))
    np.testing.assert_allclose(learned.policy.probabilities, policy.probabilities, atol=1e-8)
    # The soft policy keeps the greedy policy's level where the demonstrator is sure of it.
    greedy = learn(mdp, episodes)
    visited = np.unique(episodes.states[episodes.mask])
    assert action_match(learned.policy.levels, greedy.policy.levels, visited) >= 0.95


def test_learn_reproduces_the_goal_therapist_in_visited_states(profile, mdp):
    episodes = run_goal(profile.patient, profile.therapist, GoalConfig(), np.random.default_rng(0))
    learned = learn(mdp, episodes)
    assert learned.converged
    demonstrator = therapist_policy(therapist_level_table(profile.therapist)).argmax(axis=1)
    visited = np.unique(episodes.states[episodes.mask])
    assert action_match(learned.policy.levels, demonstrator, visited) >= 0.95
    assert learned.reward.shape == (61, 7) and np.all(learned.reward[mdp.layout.terminal] == 0)


def test_learn_converges_in_float32_to_the_float64_policy(profile, mdp):
    """The gradient tolerance follows the precision: in float32 (the pipeline's precision with
    x64 off) a 1e-4 tolerance sits below the gradient's round-off floor and was never met."""
    episodes = run_goal(profile.patient, profile.therapist, GoalConfig(), np.random.default_rng(0))
    double = learn(mdp, episodes)
    with jax.enable_x64(False):
        single = learn(mdp, episodes)
    assert single.converged and single.iterations < 100
    assert np.array_equal(single.policy.levels, double.policy.levels)
    assert LearningConfig().gradient_tolerance(np.float32) == 1e-3
    assert LearningConfig().gradient_tolerance(np.float64) == 1e-4
    assert LearningConfig(grad_tol=1e-2).gradient_tolerance(np.float32) == 1e-2


@pytest.mark.slow
def test_learn_with_a_discounted_infinite_horizon(profile, mdp):
    episodes = run_goal(
        profile.patient, profile.therapist, GoalConfig(epochs=1), np.random.default_rng(0)
    )
    learned = learn(mdp, episodes, LearningConfig(infinite=True, discount=0.95))
    assert learned.policy.probabilities.shape == (61, 7)
    assert np.all(np.isfinite(learned.q))


def test_learn_rejects_episodes_of_another_shape(mdp, profile):
    episodes = run_goal(
        profile.patient, profile.therapist, GoalConfig(epochs=1, runs=2), np.random.default_rng(0)
    )
    bad = episodes._replace(n_levels=5)
    with pytest.raises(ValueError, match="do not fit the MDP"):
        learn(mdp, bad)


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"infinite": True, "discount": 1.0}, r"infinite horizon needs a discount in \(0, 1\)"),
        ({"discount": 0.0}, r"discount must be in \(0, 1\]"),
        ({"horizon": 0}, "horizon must be a positive int"),
        ({"temperature": 0.0}, "temperature must be > 0"),
        ({"max_iterations": 0}, "max_iterations must be a positive int"),
        ({"optimizer": "sgd"}, "optimizer must be 'lbfgs' or 'adam'"),
        ({"l2": -1.0}, "l2 must be >= 0"),
        (
            {"policy": "qnorm"},
            r"policy must be one of \['greedy', 'boltzmann', 'mce'\], got 'qnorm'",
        ),
        ({"grad_tol": 0.0}, "grad_tol must be > 0"),
    ],
)
def test_learning_config_rejects_bad_values(kwargs, message):
    with pytest.raises(ValueError, match=message):
        LearningConfig(**kwargs)


def test_save_reward_writes_a_state_column_and_one_column_per_level(tmp_path):
    import pandas as pd

    reward = np.random.default_rng(3).normal(size=(61, 7))
    reward[5, 2] = 0.1 + 0.2  # needs 17 digits to round-trip
    path = save_reward(reward, tmp_path / "out" / "reward.csv")
    table = pd.read_csv(path)
    assert list(table.columns) == ["state", *(f"lev_{a}" for a in range(7))]
    assert table["state"].tolist() == list(range(61))
    np.testing.assert_array_equal(table.drop(columns="state").to_numpy(), reward)
    with pytest.raises(ValueError, match=r"reward must be an \(S, L\) table, got shape \(61,\)"):
        save_reward(reward[:, 0], tmp_path / "bad.csv")


def test_load_reward_reads_back_what_save_reward_wrote_bit_for_bit(tmp_path):
    rng = np.random.default_rng(4)
    reward = rng.normal(size=(61, 7)) * 10.0 ** rng.integers(-300, 300, size=(61, 7))
    reward[0, 0], reward[1, 1], reward[2, 2] = 0.1 + 0.2, -0.0, 5e-324
    loaded = load_reward(save_reward(reward, tmp_path / "reward.csv"), n_levels=7)
    assert loaded.dtype == np.float64 and loaded.tobytes() == reward.tobytes()


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("state,lev_0,lev_1\n0,1.0\n", "is not a readable CSV file"),
        ("state,lev_0,lev_2\n0,1.0,2.0\n", r"the header must be state,lev_0,lev_1, got"),
        ("lev_0,lev_1\n1.0,2.0\n", r"the header must be state,lev_0"),
        ("state,lev_0,lev_1\n", r"has no states \(a header only\)"),
        ("state,lev_0,lev_1\n1,1.0,2.0\n", r"row 1: state must be 0 .* got '1'"),
        ("state,lev_0,lev_1\n0,1.0,nan\n", r"row 1, column lev_1: expected a finite number"),
        ("state,lev_0,lev_1\n0,1e999,0\n", r"row 1, column lev_0: expected a finite number"),
        ("state,lev_0,lev_1\n0, 1.0,0\n", r"expected a finite number, got ' 1.0'"),
        ("state,lev_0,lev_1\n0,\u0661,0\n", r"expected a finite number"),
    ],
)
def test_load_reward_names_the_file_and_the_bad_cell(tmp_path, text, message):
    path = tmp_path / "reward.csv"
    path.write_text(text, encoding="utf-8")
    with pytest.raises(ValueError, match=rf"^reward file '.*reward\.csv'.*{message}"):
        load_reward(path)
    with pytest.raises(ValueError, match=r"the header must be state,lev_0,.*lev_6"):
        load_reward(save_reward(np.zeros((3, 2)), tmp_path / "two.csv"), n_levels=7)


def policy_document() -> dict:
    probs = np.full((61, 7), 0.0)
    probs[:, 2] = 1.0
    probs[5] = [0.5, 0.5, 0, 0, 0, 0, 0]
    return Policy(probs).to_dict()


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        (
            lambda d: d["states"].__setitem__(3, dict(d["states"][4])),
            r"states\[4\] repeats state 4",
        ),
        (
            lambda d: d["states"][0].__setitem__("state", 0.7),
            r"states\[0\]\.state: 0\.7 is not of type 'integer'",
        ),
        (lambda d: d.__setitem__("n_states", "61"), r"n_states: '61' is not of type 'integer'"),
        (
            lambda d: d.__setitem__("n_states", 46),
            r"n_states is 46, but max_attempts=4 has 15 x 4 \+ 1 = 61",
        ),
        (
            lambda d: d.__setitem__("n_levels", 6),
            r"state 0: probabilities has 7 entries, n_levels is 6",
        ),
        (
            lambda d: d["states"][9].__setitem__("level", 3),
            r"state 9: level is 3, but its most likely level is 2",
        ),
        (
            lambda d: d["states"][5].__setitem__("level", 1),
            r"state 5: level is 1, but its most likely level is 0",
        ),
        (
            lambda d: d.__setitem__("deterministic", True),
            r"deterministic is True, but the probabilities are not one-hot",
        ),
        (
            lambda d: d["states"][32].__setitem__("attempt", 2),
            r"state 32: attempt is 2, the state index gives 3",
        ),
        (
            lambda d: d["states"][60].__setitem__("terminal", False),
            r"state 60: terminal is False, the state index gives True",
        ),
        (
            lambda d: d["states"][1].__setitem__("state", 61),
            r"states\[1\]\.state is 61, not in 0\.\.60",
        ),
        (lambda d: d["states"].pop(), r"states lacks the state\(s\) \[60\]"),
        (
            lambda d: d["states"][7].__setitem__("probabilities", [0.5] * 7),
            r"policy probabilities of state 7 sum to 3\.5, not 1",
        ),
        (
            lambda d: d["states"][7].__setitem__("extra", 1),
            r"states\[7\]: Additional properties are not allowed",
        ),
        (lambda d: d.__setitem__("state_index", "mine"), r"state_index must be"),
    ],
)
def test_a_policy_file_must_agree_with_itself(tmp_path, edit, message):
    document = policy_document()
    edit(document)
    path = tmp_path / "policy.json"
    path.write_text(json.dumps(document))
    with pytest.raises(ValueError, match=rf"^policy file '.*policy\.json': {message}"):
        Policy.load(path)


def test_a_policy_file_with_a_repeated_key_is_refused(tmp_path):
    text = json.dumps(policy_document())
    path = tmp_path / "policy.json"
    path.write_text(text.replace('{"state": 4,', '{"state": 4, "state": 5,', 1))
    with pytest.raises(ValueError, match=r"policy\.json' repeats the key 'state' in one object"):
        Policy.load(path)


def test_policy_states_may_come_in_any_order_and_round_trip(tmp_path):
    document = policy_document()
    document["states"].reverse()
    path = tmp_path / "policy.json"
    path.write_text(json.dumps(document))
    policy = Policy.load(path)
    np.testing.assert_array_equal(
        policy.probabilities, Policy.from_dict(policy_document()).probabilities
    )
    assert not policy.deterministic and policy.levels[5] == 0
