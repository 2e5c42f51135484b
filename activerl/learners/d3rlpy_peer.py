"""d3rlpy 2.8 beside our learners: the same networks, the same weights, the same transitions.

For the parity checks of `benchmarks/learner_parity.py` and `tests/learners/test_d3rlpy_parity.py`
(issue 45). Needs the `bench` extra (torch 2.13 CPU, d3rlpy 2.8.0); importing this module
without it raises ImportError, so callers guard with `pytest.importorskip` or a message.

    make_algo(name, config, spec)      d3rlpy's counterpart of our learner `name` with `config`'s
                                       hyper-parameters (networks, learning rates, batch, ...)
    copy_to_d3rlpy(state, algo)        our weights into it (targets and online nets alike)
    params_from_d3rlpy(algo, state)    its weights as our param pytrees (same keys as `state`)
    replay_buffer(transitions)         a d3rlpy ReplayBuffer holding exactly these transitions
    minibatch(batch)                   one of our (raw) batches as a d3rlpy TransitionMiniBatch
    peer_actor(algo, spec)             (LearnerDef, state) for `experiment.evaluation.evaluate`

Weights: a Flax Dense kernel is [in, out], a torch Linear weight [out, in]; our MLP layers
`Dense_0, Dense_1, ...` are d3rlpy's `_encoder._layers.0, .2, ...` (ReLUs between) and the last
Dense is the head (`_fc`, or `_mu` [+ `_logstd`] for Gaussian policies). Our critics stack the two
members on the leading axis; d3rlpy keeps a ModuleList.

Note: d3rlpy's `datasets.get_minari` concatenates each episode's T+1 Minari observations but
slices them with the T-row action indices, so episode k's observations run k rows behind its
actions (checked in the tests; with maze2d-medium's 600-step episodes, from episode 600 on an
episode's observations all come from earlier episodes). `replay_buffer` builds the episodes
itself. It also keeps the last transition of a time-out episode, which d3rlpy's own MDPDataset
drops (a time-out episode of T steps has T - 1 transitions there), by appending the final
observation with a zero dummy action that no transition reads as its own.
"""

from __future__ import annotations

import dataclasses
import math

import jax
import jax.numpy as jnp
import numpy as np

try:
    import d3rlpy
    import torch
    from d3rlpy.dataset import Episode, InfiniteBuffer, ReplayBuffer, TransitionMiniBatch
except ImportError as e:  # the `bench` extra is optional
    raise ImportError(f"activerl.learners.d3rlpy_peer needs the `bench` extra "
                      f"(pip install 'torch==2.13.0' 'd3rlpy==2.8.0'): {e}") from e

from activerl.datasets.transitions import DataSpec, Transitions
from activerl.learners.protocol import LearnerDef

# --- Building d3rlpy's counterpart ---


def _encoder(hidden_dims) -> d3rlpy.models.VectorEncoderFactory:
    return d3rlpy.models.VectorEncoderFactory(hidden_units=list(hidden_dims))


def _action_scaler(spec: DataSpec):
    low, high = np.asarray(spec.action_low), np.asarray(spec.action_high)
    if np.all(low == -1.0) and np.all(high == 1.0):
        return None  # our unit_actions is then the identity too
    return d3rlpy.preprocessing.MinMaxActionScaler(minimum=low, maximum=high)


def _reward_scaler(scale: float, shift: float):
    if shift == 0.0:
        return None if scale == 1.0 else d3rlpy.preprocessing.MultiplyRewardScaler(scale)
    if scale == 1.0:
        return d3rlpy.preprocessing.ConstantShiftRewardScaler(shift)
    raise ValueError(f"d3rlpy has no reward scaler for r * {scale} + {shift}; use a scale or a shift")


def observation_scaler(spec: DataSpec | None):
    """d3rlpy's StandardObservationScaler: fitted by d3rlpy on its buffer if `spec` is None, else
    our statistics exactly (`spec.obs_std` already holds std + eps, so d3rlpy's eps is 0)."""
    if spec is None:
        return d3rlpy.preprocessing.StandardObservationScaler()
    return d3rlpy.preprocessing.StandardObservationScaler(
        mean=np.asarray(spec.obs_mean, np.float32), std=np.asarray(spec.obs_std, np.float32), eps=0.0)


def make_algo(name: str, config, spec: DataSpec, fit_scaler: bool = False):
    """d3rlpy's counterpart of our learner `name`, built for `spec`'s dimensions, with
    `config`'s hyper-parameters. Observations are standardised with our statistics
    (`fit_scaler=False`) or with a scaler d3rlpy fits itself (`fit_scaler=True`; call
    `fit_scalers(algo, buffer)` before training)."""
    common = dict(
        batch_size=config.batch_size,
        observation_scaler=observation_scaler(None if fit_scaler else spec) if config.normalize_obs else None,
        action_scaler=_action_scaler(spec),
    )
    if name == "td3bc":
        cfg = d3rlpy.algos.TD3PlusBCConfig(
            **common, actor_learning_rate=config.actor_lr, critic_learning_rate=config.critic_lr,
            actor_encoder_factory=_encoder(config.hidden_dims),
            critic_encoder_factory=_encoder(config.hidden_dims), gamma=config.discount, tau=config.tau,
            target_smoothing_sigma=config.policy_noise, target_smoothing_clip=config.noise_clip,
            alpha=config.alpha, update_actor_interval=config.policy_freq)
        if config.bc_weight != 1.0 or config.critic_layer_norm:
            raise ValueError("d3rlpy's TD3PlusBC has no `bc_weight` or critic LayerNorm; use the defaults")
    elif name == "iql":
        actor_optim = d3rlpy.optimizers.AdamFactory()
        if config.actor_lr_cosine_steps:
            actor_optim = d3rlpy.optimizers.AdamFactory(
                lr_scheduler_factory=d3rlpy.optimizers.CosineAnnealingLRFactory(T_max=config.actor_lr_cosine_steps))
        if config.critic_lr != config.value_lr:
            raise ValueError(f"d3rlpy's IQL steps Q and V with one optimiser: `critic_lr` "
                             f"({config.critic_lr}) must equal `value_lr` ({config.value_lr})")
        cfg = d3rlpy.algos.IQLConfig(
            **common, reward_scaler=_reward_scaler(config.reward_scale, config.reward_shift),
            actor_learning_rate=config.actor_lr, critic_learning_rate=config.critic_lr,
            actor_optim_factory=actor_optim, actor_encoder_factory=_encoder(config.hidden_dims),
            critic_encoder_factory=_encoder(config.hidden_dims),
            value_encoder_factory=_encoder(config.hidden_dims), gamma=config.discount, tau=config.tau,
            expectile=config.expectile, weight_temp=config.temperature, max_weight=config.max_weight)
    elif name == "bc":
        cfg = d3rlpy.algos.BCConfig(
            **common, learning_rate=config.lr, encoder_factory=_encoder(config.hidden_dims),
            policy_type="stochastic" if config.stochastic else "deterministic")
    elif name == "cql":
        if config.target_entropy is not None:
            raise ValueError(f"d3rlpy's CQL tunes its temperature towards -act_dim; "
                             f"`target_entropy` must be None, actually: {config.target_entropy}")
        # d3rlpy's CQL is the Lagrange form 5 * (gap - 10) scaled by a tuned alpha'; with
        # alpha_learning_rate 0 alpha' stays 1 and the penalty's gradient is cql_alpha * gap's.
        cfg = d3rlpy.algos.CQLConfig(
            **common, reward_scaler=_reward_scaler(config.reward_scale, config.reward_shift),
            actor_learning_rate=config.actor_lr, critic_learning_rate=config.critic_lr,
            temp_learning_rate=config.entropy_lr,
            alpha_learning_rate=config.cql_alpha_lr if config.cql_lagrange else 0.0,
            actor_encoder_factory=_encoder(config.hidden_dims),
            critic_encoder_factory=_encoder(config.hidden_dims), gamma=config.discount, tau=config.tau,
            conservative_weight=config.cql_alpha, n_action_samples=config.cql_n_actions,
            alpha_threshold=config.cql_target_gap / config.cql_alpha if config.cql_lagrange else 0.0)
    else:
        raise ValueError(f"no d3rlpy counterpart for learner {name!r}; known: bc, cql, iql, td3bc")
    algo = cfg.create(device="cpu:0")
    algo.create_impl((spec.obs_dim,), spec.act_dim)
    return algo


def fit_scalers(algo, buffer: ReplayBuffer) -> None:
    """Fit the algorithm's unfitted scalers on `buffer`, as `fit()` does before training."""
    from d3rlpy.algos.utility import build_scalers_with_transition_picker

    build_scalers_with_transition_picker(algo, buffer)


# --- Weights: ours <-> d3rlpy's ---


def _linears(encoder, head) -> list:
    """The torch Linear layers of an MLP: the encoder's, then the head."""
    return [m for m in encoder._layers if isinstance(m, torch.nn.Linear)] + [head]


def _mlp_to_torch(mlp: dict, linears: list) -> None:
    """Our `{"Dense_k": {"kernel", "bias"}}` into torch Linears (in place)."""
    if len(mlp) != len(linears):
        raise ValueError(f"our MLP has {len(mlp)} Dense layers, the d3rlpy network {len(linears)} Linears")
    with torch.no_grad():
        for k, lin in enumerate(linears):
            dense = mlp[f"Dense_{k}"]
            lin.weight.copy_(torch.from_numpy(np.asarray(dense["kernel"], np.float32).T.copy()))
            lin.bias.copy_(torch.from_numpy(np.asarray(dense["bias"], np.float32).copy()))


def _mlp_from_torch(linears: list) -> dict:
    return {f"Dense_{k}": {"kernel": jnp.asarray(lin.weight.detach().numpy().T),
                           "bias": jnp.asarray(lin.bias.detach().numpy())} for k, lin in enumerate(linears)}


def _critics_to_torch(critic: dict, q_funcs) -> None:
    mlp = critic["params"]["VmapCritic_0"]["MLP_0"]
    for e, q in enumerate(q_funcs):
        _mlp_to_torch(jax.tree_util.tree_map(lambda x, e=e: x[e], mlp), _linears(q._encoder, q._fc))


def _critics_from_torch(q_funcs) -> dict:
    members = [_mlp_from_torch(_linears(q._encoder, q._fc)) for q in q_funcs]
    return {"params": {"VmapCritic_0": {"MLP_0": jax.tree_util.tree_map(lambda *x: jnp.stack(x), *members)}}}


def _logit(p: np.ndarray) -> np.ndarray:
    return np.log(p) - np.log1p(-p)


def _gaussian_policy_to_torch(actor: dict, policy, config, state_dependent: bool) -> None:
    mlp = actor["params"]["MLP_0"]
    if state_dependent:  # our TanhGaussianActor's last Dense outputs [mean | log_std]
        last = mlp[f"Dense_{len(mlp) - 1}"]
        a = last["kernel"].shape[-1] // 2
        head = {"kernel": last["kernel"][:, :a], "bias": last["bias"][:a]}
        log_std = {"kernel": last["kernel"][:, a:], "bias": last["bias"][a:]}
        _mlp_to_torch({**mlp, f"Dense_{len(mlp) - 1}": head}, _linears(policy._encoder, policy._mu))
        _mlp_to_torch({"Dense_0": log_std}, [policy._logstd])
        return
    _mlp_to_torch(mlp, _linears(policy._encoder, policy._mu))
    p = np.asarray(actor["params"]["log_std"], np.float64)
    if not getattr(config, "log_std_sigmoid", False):
        # d3rlpy: log_std = min + sigmoid(p) (max - min); ours: clip(p, min, max). The p giving
        # the same log_std (the same policy; its gradient in p differs, so Adam's step does too).
        lo, hi = config.log_std_min, config.log_std_max
        p = _logit(np.clip((np.clip(p, lo, hi) - lo) / (hi - lo), 1e-6, 1 - 1e-6))
    with torch.no_grad():
        policy._logstd.copy_(torch.from_numpy(p.astype(np.float32)[None]))


def _gaussian_policy_from_torch(policy, config, state_dependent: bool) -> dict:
    mlp = _mlp_from_torch(_linears(policy._encoder, policy._mu))
    if state_dependent:
        last, log_std = f"Dense_{len(mlp) - 1}", _mlp_from_torch([policy._logstd])["Dense_0"]
        mlp[last] = {"kernel": jnp.concatenate([mlp[last]["kernel"], log_std["kernel"]], -1),
                     "bias": jnp.concatenate([mlp[last]["bias"], log_std["bias"]], -1)}
        return {"params": {"MLP_0": mlp}}
    p = policy._logstd.detach().numpy()[0]
    if not getattr(config, "log_std_sigmoid", False):
        lo, hi = config.log_std_min, config.log_std_max
        p = lo + (hi - lo) / (1 + np.exp(-p.astype(np.float64)))
    return {"params": {"MLP_0": mlp, "log_std": jnp.asarray(p, jnp.float32)}}


def copy_to_d3rlpy(state, algo) -> None:
    """Our state's networks (online and target) into d3rlpy's algorithm, in place. The optimiser
    states are not copied: call this on a fresh state and a fresh algorithm (Adam at step 0)."""
    m, name = algo.impl.modules, _name(state)
    if name == "bc":
        if state.config.stochastic:
            _gaussian_policy_to_torch(state.actor, m.imitator, state.config, False)
        else:
            _mlp_to_torch(state.actor["params"]["MLP_0"], _linears(m.imitator._encoder, m.imitator._fc))
        return
    if name == "td3bc":
        _mlp_to_torch(state.actor["params"]["MLP_0"], _linears(m.policy._encoder, m.policy._fc))
        _mlp_to_torch(state.target_actor["params"]["MLP_0"],
                      _linears(m.targ_policy._encoder, m.targ_policy._fc))
    elif name == "iql":
        _gaussian_policy_to_torch(state.actor, m.policy, state.config, False)
        _mlp_to_torch(state.value["params"]["MLP_0"], _linears(m.value_func._encoder, m.value_func._fc))
    elif name == "cql":
        _gaussian_policy_to_torch(state.actor, m.policy, state.config, True)
        with torch.no_grad():
            m.log_temp._parameter.fill_(float(state.log_alpha))
            m.log_alpha._parameter.fill_(float(state.log_alpha_prime))
    _critics_to_torch(state.critic, m.q_funcs)
    _critics_to_torch(state.target_critic, m.targ_q_funcs)


def params_from_d3rlpy(algo, state) -> dict:
    """d3rlpy's networks as our param pytrees: {field of `state`: params} for its networks."""
    m, name = algo.impl.modules, _name(state)
    if name == "bc":
        if state.config.stochastic:
            return {"actor": _gaussian_policy_from_torch(m.imitator, state.config, False)}
        mlp = _mlp_from_torch(_linears(m.imitator._encoder, m.imitator._fc))
        return {"actor": {"params": {"MLP_0": mlp}}}
    out = {"critic": _critics_from_torch(m.q_funcs), "target_critic": _critics_from_torch(m.targ_q_funcs)}
    if name == "td3bc":
        out["actor"] = {"params": {"MLP_0": _mlp_from_torch(_linears(m.policy._encoder, m.policy._fc))}}
        out["target_actor"] = {"params": {"MLP_0": _mlp_from_torch(
            _linears(m.targ_policy._encoder, m.targ_policy._fc))}}
    elif name == "iql":
        out["actor"] = _gaussian_policy_from_torch(m.policy, state.config, False)
        value = _mlp_from_torch(_linears(m.value_func._encoder, m.value_func._fc))
        out["value"] = {"params": {"MLP_0": value}}
    elif name == "cql":
        out["actor"] = _gaussian_policy_from_torch(m.policy, state.config, True)
    return out


def _name(state) -> str:
    from activerl.learners.checkpoint import learner_of

    return learner_of(state.config).name


# --- Data ---


def _segments(t: Transitions) -> list[tuple[int, int]]:
    """[start, stop) of each chain: a new one after every terminal or time-out, where the
    episode id changes, and where `next_observations[i] != observations[i + 1]`."""
    n = len(t)
    cut = t.terminals[:-1] | t.timeouts[:-1] | (t.episode_ids[1:] != t.episode_ids[:-1])
    cut |= np.any(t.next_observations[:-1] != t.observations[1:], axis=1)
    stops = np.concatenate([np.flatnonzero(cut) + 1, [n]])
    starts = np.concatenate([[0], stops[:-1]])
    return list(zip(starts.tolist(), stops.tolist(), strict=True))


def episodes(t: Transitions) -> list:
    """d3rlpy Episodes whose transitions are exactly `t`'s rows, in order.

    A terminal chain of T rows is an Episode of T steps, terminated (d3rlpy then feeds a zero
    next observation to the last one, masked by the terminal). Any other chain becomes T + 1
    steps: the final next observation appended with a zero action and reward, so d3rlpy's
    T transitions are ours (its own MDPDataset would keep T - 1)."""
    out = []
    for s, e in _segments(t):
        obs, act, rew = t.observations[s:e], t.actions[s:e], t.rewards[s:e, None]
        if t.terminals[e - 1]:
            out.append(Episode(observations=obs, actions=act, rewards=rew, terminated=True))
            continue
        out.append(Episode(
            observations=np.concatenate([obs, t.next_observations[e - 1:e]]),
            actions=np.concatenate([act, np.zeros((1, t.act_dim), act.dtype)]),
            rewards=np.concatenate([rew, np.zeros((1, 1), rew.dtype)]), terminated=False))
    return out


def replay_buffer(t: Transitions) -> ReplayBuffer:
    """A d3rlpy ReplayBuffer of exactly `t`'s transitions (see `episodes`)."""
    if len(t) == 0:
        raise ValueError(f"{t.source}: cannot build a d3rlpy ReplayBuffer from no transitions")
    buf = ReplayBuffer(InfiniteBuffer(), episodes=episodes(t),
                       action_space=d3rlpy.ActionSpace.CONTINUOUS, action_size=t.act_dim)
    if buf.transition_count != len(t):
        raise AssertionError(f"{t.source}: the d3rlpy buffer holds {buf.transition_count} transitions, "
                             f"the data {len(t)}")
    return buf


def minibatch(batch) -> TransitionMiniBatch:
    """Our raw batch (environment actions, unstandardised observations) as d3rlpy's."""
    def col(x):
        return np.asarray(x, np.float32).reshape(len(x), -1)

    b = len(batch.observations)
    return TransitionMiniBatch(
        observations=col(batch.observations), actions=col(batch.actions), rewards=col(batch.rewards),
        next_observations=col(batch.next_observations), next_actions=col(batch.actions),
        terminals=col(batch.terminals), intervals=np.ones((b, 1), np.float32), transitions=[])


# --- A d3rlpy policy as one of our actors ---


def peer_actor(algo, spec: DataSpec, name: str = "d3rlpy") -> tuple[LearnerDef, jax.Array]:
    """(LearnerDef, state) whose deterministic `act` is `algo.predict` (d3rlpy's own scalers
    included), clipped to the action bounds, so `evaluate(task, defn, state, ...)` scores a
    d3rlpy policy exactly as ours. The state is a placeholder; only `act` is provided."""
    low = np.asarray(spec.action_low, np.float32)
    high = np.asarray(spec.action_high, np.float32)

    def predict(obs):
        return np.clip(algo.predict(np.asarray(obs, np.float32)), low, high).astype(np.float32)

    def act(state, obs, key=None, deterministic=True):
        if not deterministic:
            raise ValueError(f"{name}: only the deterministic d3rlpy policy is wrapped")
        if obs.ndim != 2 or obs.shape[1] != spec.obs_dim:
            raise ValueError(f"Expect observations of shape [B, {spec.obs_dim}], "
                             f"actually: {tuple(obs.shape)}")
        out = jax.ShapeDtypeStruct((obs.shape[0], spec.act_dim), jnp.float32)
        return jax.pure_callback(predict, out, obs)

    def missing(*_, **__):
        raise NotImplementedError(f"{name}: a wrapped d3rlpy policy only acts deterministically")

    defn = LearnerDef(name=name, config_cls=type(None), init=missing, update=missing, train=missing, act=act,
                      sample_actions=missing, exploration_action=missing, begin_finetune=missing,
                      save=missing, load=missing, stochastic=False)
    return defn, jnp.zeros(())


def adam_hyperparameters(algo) -> list[dict]:
    """Each d3rlpy optimiser's param-group settings (lr, betas, eps, weight decay, amsgrad)."""
    out = []
    for field in dataclasses.fields(algo.impl.modules):
        wrapper = getattr(algo.impl.modules, field.name)
        if hasattr(wrapper, "optim") and wrapper is not None and hasattr(wrapper.optim, "param_groups"):
            g = wrapper.optim.param_groups[0]
            out.append({"optimiser": field.name, **{k: g[k] for k in ("lr", "betas", "eps", "weight_decay",
                                                                       "amsgrad")}})
    return out


def torch_default_bound(fan_in: int) -> float:
    """PyTorch nn.Linear's init bound for weights and biases: 1 / sqrt(fan_in)."""
    return 1.0 / math.sqrt(fan_in)
