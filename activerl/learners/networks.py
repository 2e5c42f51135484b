"""Networks shared by every learner and every uncertainty model, and the conversions at their inputs
and outputs.

All networks work in a *unit* action space [-1, 1]^A and on standardised observations;
`unit_actions` / `env_actions` map to and from the task's action bounds, and `standardise`
applies the offline statistics kept in the `DataSpec` (never refitted on a growing buffer). The
conversions themselves are written once, in `activerl.datasets.scaling`.

Ensembles put the member axis first (`[E, B, ...]`), as RLPD's `Ensemble` and OGBench's
`ensemblize` do, so a reduction over members never mixes with one over actions or batch.
"""

from __future__ import annotations

from collections.abc import Sequence

import flax.linen as nn
import flax.struct
import jax
import jax.numpy as jnp

from activerl.datasets import scaling
from activerl.datasets.scaling import unit_actions
from activerl.datasets.transitions import DataSpec

# --- Inputs and outputs ---


def standardise(spec: DataSpec, obs: jax.Array, enabled: bool = True) -> jax.Array:
    """(obs - mean) / std with the statistics fitted once on the offline data; `obs` if not `enabled`
    (a config's `normalize_obs`)."""
    return scaling.standardise(obs, spec.obs_mean, spec.obs_std) if enabled else obs


# --- Building blocks ---

# The initial weights of every Dense layer, by the name a learner config's `network_init` holds.
# "flax": Flax's default, lecun-normal kernels and zero biases. "pytorch": torch.nn.Linear's
# default, kernels and biases uniform in +-1/sqrt(fan_in) (kaiming_uniform with a = sqrt(5)), which
# d3rlpy, CORL and the TD3+BC and IQL reference codes' PyTorch ports start from.
NETWORK_INITS = ("flax", "pytorch")


def check_network_init(config) -> None:
    """Fail early, naming the config, when its `network_init` is not one of NETWORK_INITS."""
    if config.network_init not in NETWORK_INITS:
        raise ValueError(f"Expect `{type(config).__name__}.network_init` in {NETWORK_INITS}, "
                         f"actually: {config.network_init!r}")


def dense(features: int, fan_in: int, init: str) -> nn.Dense:
    """A Dense layer of `features` outputs on `fan_in` inputs, initialised as `init` names."""
    if init == "flax":
        return nn.Dense(features)
    if init != "pytorch":
        raise ValueError(f"Expect a network init in {NETWORK_INITS}, actually: {init!r}")
    bound = fan_in ** -0.5

    def uniform(key, shape, dtype=jnp.float32):
        return jax.random.uniform(key, shape, dtype, -bound, bound)

    return nn.Dense(features, kernel_init=uniform, bias_init=uniform)


class MLP(nn.Module):
    """Dense layers with a ReLU between them, none on the output: `hidden_dims` (256,) is two Dense."""

    hidden_dims: Sequence[int]  # widths of the hidden layers
    out_dim: int
    # LayerNorm after each hidden Dense, before the ReLU (as RLPD's and ReBRAC's critics): it
    # bounds the features, and so how far the critic can extrapolate to unseen actions
    layer_norm: bool = False
    # initial weights, one of NETWORK_INITS
    init_scheme: str = "flax"

    @nn.compact
    def __call__(self, x: jax.Array) -> jax.Array:
        for h in self.hidden_dims:
            x = dense(h, x.shape[-1], self.init_scheme)(x)
            x = nn.relu(nn.LayerNorm()(x) if self.layer_norm else x)
        return dense(self.out_dim, x.shape[-1], self.init_scheme)(x)


class Critic(nn.Module):
    """Q(s, a) -> [...] (the trailing unit axis dropped)."""

    hidden_dims: Sequence[int]
    layer_norm: bool = False
    init_scheme: str = "flax"

    @nn.compact
    def __call__(self, obs: jax.Array, actions: jax.Array) -> jax.Array:
        x = jnp.concatenate([obs, actions], -1)
        return MLP(self.hidden_dims, 1, self.layer_norm, self.init_scheme)(x)[..., 0]


class ValueNet(nn.Module):
    """V(s) -> [...]."""

    hidden_dims: Sequence[int]
    init_scheme: str = "flax"

    @nn.compact
    def __call__(self, obs: jax.Array) -> jax.Array:
        return MLP(self.hidden_dims, 1, init_scheme=self.init_scheme)(obs)[..., 0]


class CriticEnsemble(nn.Module):
    """`n` independent critics evaluated on the same inputs: output [E, ...]."""

    hidden_dims: Sequence[int]
    n: int = 2
    layer_norm: bool = False
    init_scheme: str = "flax"

    @nn.compact
    def __call__(self, obs: jax.Array, actions: jax.Array) -> jax.Array:
        members = nn.vmap(Critic, variable_axes={"params": 0}, split_rngs={"params": True},
                          in_axes=None, out_axes=0, axis_size=self.n)
        return members(self.hidden_dims, self.layer_norm, self.init_scheme)(obs, actions)  # [E, ...]


def first_member(ensemble_params):
    """A `CriticEnsemble`'s parameters -> its first member's, as a standalone `Critic` takes them."""
    (members,) = ensemble_params["params"].values()
    return {"params": jax.tree.map(lambda x: x[0], members)}


# --- Policy heads ---


@flax.struct.dataclass
class PolicyOutput:
    """A policy's output in unit action space.

    Deterministic: `log_std` is None and the action is `mean`.
    Gaussian (`squash=False`, IQL/BC style): `mean` is already in [-1, 1]; samples are clipped.
    Tanh-Gaussian (`squash=True`, SAC/CQL style): `mean` is pre-tanh; action = tanh(sample).
    """

    mean: jax.Array  # [..., A]
    log_std: jax.Array | None = None  # [..., A] (broadcast), None for deterministic actors
    squash: bool = flax.struct.field(pytree_node=False, default=False)

    def mode(self) -> jax.Array:
        return jnp.tanh(self.mean) if self.squash else self.mean

    def sample(self, key: jax.Array, shape: tuple[int, ...] = ()) -> jax.Array:
        """Draws `shape + mean.shape` unit actions."""
        if self.log_std is None:
            return jnp.broadcast_to(self.mean, shape + self.mean.shape)
        eps = jax.random.normal(key, shape + self.mean.shape)
        u = self.mean + jnp.exp(self.log_std) * eps
        return jnp.tanh(u) if self.squash else jnp.clip(u, -1.0, 1.0)

    def sample_and_log_prob(self, key: jax.Array) -> tuple[jax.Array, jax.Array]:
        """Tanh-Gaussian reparameterised sample and its log-density (summed over actions)."""
        std = jnp.exp(self.log_std)
        u = self.mean + std * jax.random.normal(key, self.mean.shape)
        log_prob = gaussian_log_prob(self.mean, self.log_std, u)
        if self.squash:
            # log|d tanh(u)/du| = 2 (log 2 - u - softplus(-2u)), stable for large |u|.
            log_prob -= jnp.sum(2.0 * (jnp.log(2.0) - u - jax.nn.softplus(-2.0 * u)), -1)
            return jnp.tanh(u), log_prob
        return u, log_prob

    def log_prob(self, actions: jax.Array) -> jax.Array:
        """Log-density of unit actions under the (unsquashed) Gaussian, summed over actions."""
        return gaussian_log_prob(self.mean, self.log_std, actions)


def gaussian_log_prob(mean: jax.Array, log_std: jax.Array, x: jax.Array) -> jax.Array:
    z = (x - mean) * jnp.exp(-log_std)
    return jnp.sum(-0.5 * z**2 - log_std - 0.5 * jnp.log(2.0 * jnp.pi), -1)


class DeterministicActor(nn.Module):
    """pi(s) = tanh(MLP(s)) in unit space (TD3, TD3+BC, deterministic BC)."""

    hidden_dims: Sequence[int]
    act_dim: int
    init_scheme: str = "flax"

    @nn.compact
    def __call__(self, obs: jax.Array) -> PolicyOutput:
        return PolicyOutput(jnp.tanh(MLP(self.hidden_dims, self.act_dim, init_scheme=self.init_scheme)(obs)))


class GaussianActor(nn.Module):
    """N(tanh(MLP(s)), exp(log_std)) with a state-independent log-std (IQL, Gaussian BC).

    The log-std parameter p (initially 0) gives log_std = clip(p, min, max) (the IQL reference
    code's; log_std starts at 0), or with `log_std_sigmoid` min + sigmoid(p) (max - min)
    (d3rlpy's `use_std_parameter`; log_std starts at the middle, -1.5 for [-5, 2])."""

    hidden_dims: Sequence[int]
    act_dim: int
    log_std_min: float
    log_std_max: float
    init_scheme: str = "flax"
    log_std_sigmoid: bool = False

    @nn.compact
    def __call__(self, obs: jax.Array) -> PolicyOutput:
        mean = jnp.tanh(MLP(self.hidden_dims, self.act_dim, init_scheme=self.init_scheme)(obs))
        p = self.param("log_std", nn.initializers.zeros, (self.act_dim,))
        if self.log_std_sigmoid:
            span = self.log_std_max - self.log_std_min
            return PolicyOutput(mean, self.log_std_min + jax.nn.sigmoid(p) * span)
        return PolicyOutput(mean, jnp.clip(p, self.log_std_min, self.log_std_max))


class TanhGaussianActor(nn.Module):
    """tanh(N(mu(s), sigma(s))) with a state-dependent log-std (SAC, CQL)."""

    hidden_dims: Sequence[int]
    act_dim: int
    log_std_min: float
    log_std_max: float
    init_scheme: str = "flax"

    @nn.compact
    def __call__(self, obs: jax.Array) -> PolicyOutput:
        out = MLP(self.hidden_dims, 2 * self.act_dim, init_scheme=self.init_scheme)(obs)
        mean, log_std = jnp.split(out, 2, -1)
        return PolicyOutput(mean, jnp.clip(log_std, self.log_std_min, self.log_std_max), squash=True)


def soft_update(target, online, tau: float):
    """Polyak averaging: target <- tau * online + (1 - tau) * target."""
    return jax.tree_util.tree_map(lambda t, o: (1.0 - tau) * t + tau * o, target, online)


def prepare_batch(spec: DataSpec, batch, normalize_obs: bool):
    """The batch as networks see it: standardised observations, unit actions."""
    return batch.replace(
        observations=standardise(spec, batch.observations, normalize_obs),
        next_observations=standardise(spec, batch.next_observations, normalize_obs),
        actions=unit_actions(spec, batch.actions),
    )
