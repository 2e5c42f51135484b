"""An experiment fully described by one frozen config tree, saved as `config.json` with the run.

    ExperimentConfig        task, method, seed, the schedule (E, X, Y, offline and model steps)
      agent                 mu = (I, pi, beta): collect.config.AgentConfig
      learner_config        the learner's own frozen config ({"type": name, "params": {...}})
      model_config          the uncertainty model's ({"type": name, "params": {...}})

Every node validates itself when it is built. `config.json` carries `schema_version`; schema 1 (no
version: every run committed before the agent became a tree) is read by `from_dict` through
`AgentConfig.from_legacy_dict`, and cache and behaviour keys are computed from the schema-1 layout,
so both stay what they were. `make_config` builds a run's config from the family's preset, the
method's preset and overrides, in that order.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import re
import typing

from activerl.checks import at_least, in_closed, non_negative
from activerl.collect.config import AgentConfig
from activerl.experiment.methods import get_method, make_agent_config
from activerl.experiment.presets import get_family_preset
from activerl.experiment.protocols import get_protocol
from activerl.learners.protocol import get_learner
from activerl.uncertainty.protocol import get_uncertainty_model

VARIANT_PATTERN = re.compile(r"[A-Za-z0-9][A-Za-z0-9._=-]*")
# The layout `to_dict` writes: 2 = the agent as a tree; 1 (no `schema_version` key) = a flat agent.
SCHEMA_VERSION = 2

# Fields added to a nested config after offline phases had been cached under hashes of it:
# (class name, field). `key_dict` leaves such a field out while it holds its default, so every
# config that existed before the field keeps its cache key (its offline phase is still found).
FIELDS_ADDED_LATER = frozenset({
    ("TD3BCConfig", "bc_weight"), ("TD3BCConfig", "critic_layer_norm"),
    # issue 45 (parity with d3rlpy): the initial weights, and IQL's log-std form and update order
    *((cls, "network_init") for cls in ("TD3BCConfig", "IQLConfig", "CQLConfig", "BCConfig", "SACConfig")),
    ("IQLConfig", "log_std_sigmoid"), ("IQLConfig", "q_target_after_value_step"),
    # issue 47: CQL's reward transform (IQL's two fields)
    ("CQLConfig", "reward_scale"), ("CQLConfig", "reward_shift"),
    # issue 50: learner updates interleaved with the collection (Table 3's loop)
    ("ExperimentConfig", "update_every"),
    # issue 48: when BPPO replaces pi_old
    ("BPPOConfig", "old_policy_update"), ("BPPOConfig", "restart_decay"),
})


def key_dict(value):
    """`dataclasses.asdict(value)` for cache keys: recursive, minus `FIELDS_ADDED_LATER` at their
    default. (Every other field counts, fine-tuning-only ones included: the cached offline state
    carries its config, so a run sharing it would fine-tune with the cached config's values; a
    learner with an `offline_view` leaves out what its offline phase never reads, and the loop puts
    the run's own config on the state it loads.)"""
    if isinstance(value, AgentConfig):  # keys from the schema-1 layout, so they did not move
        return value.legacy_dict()
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        out = {}
        for f in dataclasses.fields(value):
            v = getattr(value, f.name)
            if (type(value).__name__, f.name) in FIELDS_ADDED_LATER and v == f.default:
                continue
            out[f.name] = key_dict(v)
        return out
    if isinstance(value, (list, tuple)):
        return type(value)(key_dict(v) for v in value)
    if isinstance(value, dict):
        return {k: key_dict(v) for k, v in value.items()}
    return value


@dataclasses.dataclass(frozen=True)
class ExperimentConfig:
    task: str  # registry name, e.g. "maze2d-large-hard"
    method: str  # a preset of `activerl.experiment.methods`
    learner: str  # "td3bc", "iql", "cql", "bc", "bppo"
    seed: int  # seeds the learner, the models, the agent and the evaluation resets
    protocol: str  # the preset ("cpu", "paper", "online") the fields below start from
    epochs: int  # E: collect-train-refit-evaluate rounds
    steps_per_epoch: int  # X: environment steps collected per epoch (exactly)
    offline_steps: int  # learner gradient steps in the offline phase
    learner_steps_per_epoch: int  # Y: learner steps after each epoch's collection (online: ratio * X)
    model: str  # uncertainty model the agent scores with
    model_fit_steps: int  # its training steps in the offline phase
    model_refit_steps: int  # its training steps after each epoch
    refit_recent_fraction: float  # share of each refit batch drawn from the newest epoch
    eval_episodes: int  # evaluation episodes from rho per epoch
    agent: AgentConfig
    learner_config: typing.Any  # the learner's own frozen config
    model_config: typing.Any  # the uncertainty model's own frozen config
    num_samples: int | None = None  # size of the task's generated full dataset (None: default)
    dataset_seed: int = 0  # seed of the generated dataset (shared by every experiment seed)
    train_chunk: int = 5000  # gradient steps per jitted call (progress granularity)
    # Share of each learner batch drawn from the collected (online) data during fine-tuning.
    # 0.0 = uniform over the augmented buffer, as in the paper; 0.5 is RLPD-style symmetric
    # sampling, which lets a short fine-tuning phase actually see the new data.
    learner_online_fraction: float = 0.0
    # A label for a run that departs from its method's preset (e.g. "online0.5"); it names the
    # run directory `<learner>-<method>+<variant>` and the report's row, so variants sit beside
    # the preset. The offline phase does not depend on it and stays shared.
    variant: str = ""
    # Train while collecting: the epoch's Y updates are spread over its X steps, run after every
    # `update_every` collected steps (the paper's online loop updates after each one). None: all Y
    # after the collection.
    update_every: int | None = None

    def __post_init__(self):
        get_method(self.method)
        non_negative(self, "seed", "dataset_seed", "offline_steps", "learner_steps_per_epoch",
                     "model_fit_steps", "model_refit_steps")
        for name in ("epochs", "steps_per_epoch", "eval_episodes", "train_chunk"):
            at_least(self, name, 1)
        for name in ("num_samples", "update_every"):
            if getattr(self, name) is not None:
                at_least(self, name, 1)
        in_closed(self, "refit_recent_fraction", 0.0, 1.0)
        in_closed(self, "learner_online_fraction", 0.0, 1.0)
        if self.variant and not VARIANT_PATTERN.fullmatch(self.variant):
            raise ValueError(f"Expect `variant` to be a directory name matching {VARIANT_PATTERN.pattern}, "
                             f"actually: {self.variant!r}")
        for part, registry in (("learner", get_learner), ("model", get_uncertainty_model)):
            cls = registry(getattr(self, part)).config_cls
            given = type(getattr(self, f"{part}_config"))
            if given is not cls:
                raise ValueError(f"Expect `{part}_config` to be a {cls.__name__} (the config of {part} "
                                 f"{getattr(self, part)!r}), actually: {given.__name__}")
        if not isinstance(self.agent, AgentConfig):
            raise ValueError(f"Expect `agent` to be an AgentConfig, actually: {type(self.agent).__name__}")
        if not get_method(self.method).offline_data:
            self._validate_from_scratch()

    def _validate_from_scratch(self) -> None:
        """A method without offline data has nothing to train on, fit on or standardise with
        before its first collection, and no offline states to travel to."""
        where = f"method {self.method!r} starts without offline data"
        for name in ("offline_steps", "model_fit_steps"):
            if getattr(self, name) != 0:
                raise ValueError(f"Expect `{name}` = 0 ({where}; use protocol 'online'), "
                                 f"actually: {getattr(self, name)}")
        if self.learner_steps_per_epoch <= 0:
            raise ValueError(f"Expect `learner_steps_per_epoch` to be positive ({where}: the policy "
                             f"would stay random), actually: {self.learner_steps_per_epoch}")
        if getattr(self.learner_config, "normalize_obs", False):
            raise ValueError(f"Expect `normalize_obs` = False ({where}: there are no statistics to "
                             f"standardise observations with), actually: True")
        if self.agent.start.rule == "reach":
            raise ValueError(f"Expect `agent.start.rule` other than 'reach' ({where}: reach travels to "
                             "offline states)")

    @property
    def run_name(self) -> str:
        """The run's directory name (and report label): `<learner>-<method>[+<variant>]`."""
        return f"{self.learner}-{self.method}" + (f"+{self.variant}" if self.variant else "")

    @property
    def total_budget(self) -> int:
        return self.epochs * self.steps_per_epoch if get_method(self.method).collects else 0

    # --- serialisation ---
    def to_dict(self) -> dict:
        d = {"schema_version": SCHEMA_VERSION,
             **{f.name: getattr(self, f.name) for f in dataclasses.fields(self)}}
        d["agent"] = dataclasses.asdict(self.agent)
        d["learner_config"] = {"type": self.learner, "params": dataclasses.asdict(self.learner_config)}
        d["model_config"] = {"type": self.model, "params": dataclasses.asdict(self.model_config)}
        return d

    @staticmethod
    def from_dict(d: dict, source: str = "config") -> ExperimentConfig:
        """Rebuild a config from `to_dict`'s output of any schema (`source` names it in errors)."""
        d = dict(d)
        version = d.pop("schema_version", 1)
        if version not in (1, SCHEMA_VERSION):
            raise ValueError(f"{source}: unknown `schema_version` {version!r}; this activerl reads 1 and "
                             f"{SCHEMA_VERSION}")
        fields = {f.name for f in dataclasses.fields(ExperimentConfig)}
        unknown = set(d) - fields
        if unknown:
            raise ValueError(f"{source}: unknown field(s) {sorted(unknown)}; known: {sorted(fields)}")
        try:
            d["agent"] = (AgentConfig.from_legacy_dict if version == 1 else AgentConfig.from_dict)(d["agent"])
            d["learner_config"] = _rebuild(get_learner(d["learner_config"]["type"]).config_cls,
                                           d["learner_config"]["params"])
            d["model_config"] = _rebuild(get_uncertainty_model(d["model_config"]["type"]).config_cls,
                                         d["model_config"]["params"])
            return ExperimentConfig(**d)
        except (KeyError, TypeError) as e:
            raise ValueError(f"{source}: not a complete experiment config "
                             f"({type(e).__name__}: {e})") from None
        except ValueError as e:
            raise ValueError(f"{source}: {e}") from None

    def flat_dict(self) -> dict:
        """`to_dict` with nested fields as dotted names (to compare two configs field by field)."""
        def walk(prefix, value):
            if isinstance(value, dict):
                for k, v in value.items():
                    yield from walk(f"{prefix}.{k}" if prefix else k, v)
            else:
                yield prefix, value
        return dict(walk("", self.to_dict()))

    def offline_key(self, part: str) -> str:
        """A short hash of what the offline learner ("learner") or model ("model") depends on."""
        if part == "learner":
            view = get_learner(self.learner).offline_view
            config = self.learner_config if view is None else view(self.learner_config, self.offline_steps)
            return self._cache_key(learner=self.learner, config=key_dict(config),
                                   steps=self.offline_steps, eval_episodes=self.eval_episodes)
        return self._cache_key(model=self.model, config=key_dict(_fit_config(self.model_config)),
                               steps=self.model_fit_steps)

    def behaviour_key(self) -> str:
        """A short hash of everything the run does. Two configs with equal keys make the same run
        bit for bit (the loop reads nothing else, and is seeded), whatever their `method` and
        `variant` are called: I+P without the early stop is finetune, active-max is active."""
        m = get_method(self.method)
        spec = {k: v for k, v in key_dict(self).items() if k not in ("method", "variant")}
        return self._cache_key(config=spec, collects=m.collects, offline_data=m.offline_data)

    def artefact_key(self, config) -> str:
        """A short hash of what another offline artefact (built from `config`) depends on."""
        return self._cache_key(config=key_dict(config))

    def _cache_key(self, **fields) -> str:
        spec = {"task": self.task, "num_samples": self.num_samples, "dataset_seed": self.dataset_seed,
                "seed": self.seed, **fields}
        return hashlib.sha256(json.dumps(spec, sort_keys=True).encode()).hexdigest()[:10]


def _fit_config(model_config):
    """The model config as the fit sees it: the disagreement metric acts only when scoring, so
    every metric shares one cached offline model, keyed under the default metric (the key the
    cache had before this rule). The loop puts the run's own config on the loaded state."""
    for f in dataclasses.fields(model_config):
        if f.name == "metric":
            return dataclasses.replace(model_config, metric=f.default)
    return model_config


def _rebuild(cls, params: dict):
    fields = {f.name for f in dataclasses.fields(cls)}
    unknown = set(params) - fields
    if unknown:
        raise ValueError(f"{cls.__name__} has no field(s) {sorted(unknown)}; known: {sorted(fields)}")
    return cls(**{k: tuple(v) if isinstance(v, list) else v for k, v in params.items()})


def make_config(task: str, method: str, learner: str | None = None, seed: int = 0, protocol: str = "cpu",
                agent_overrides: dict | None = None, learner_overrides: dict | None = None,
                model_overrides: dict | None = None, **overrides) -> ExperimentConfig:
    """The config of one run: the task family's preset first, the method's preset next, then the
    overrides: `agent_overrides` by dotted name ({"exploration.epsilon": 0.3}), the learner's and the
    model's by field, `overrides` top-level fields (e.g. epochs). `learner` None: the family's."""
    from activerl.tasks import get_task  # tasks import gymnasium; keep config import light

    m = get_method(method)
    p = get_protocol(protocol)
    task_obj = get_task(task)
    preset = get_family_preset(task_obj.family)
    learner = learner or preset.learner
    ldef = get_learner(learner)
    model_name = overrides.pop("model", m.model)
    mdef = get_uncertainty_model(model_name)
    model_params = dict(model_overrides or {})
    if m.metric is not None:
        model_params.setdefault("metric", m.metric)
    hidden = {f.name: f for f in dataclasses.fields(mdef.config_cls)}.get("hidden")
    if hidden is not None and isinstance(hidden.default, int):  # the representation ensemble's width
        model_params.setdefault("hidden", preset.model_hidden)
    y_table = (p.learner_steps_per_epoch if p.learner_steps_per_epoch is not None
               else preset.learner_steps_per_epoch)
    if m.updates_per_transition is None and learner not in y_table:
        raise ValueError(f"protocol {protocol!r} has no Y for learner {learner!r}; "
                         f"it has {', '.join(y_table)}")
    learner_fields = {f.name for f in dataclasses.fields(ldef.config_cls)}
    missing = sorted(k for k, _ in m.learner_defaults if k not in learner_fields)
    if missing:
        raise ValueError(f"method {method!r} sets learner field(s) {missing}, which learner {learner!r} "
                         f"has not (`learner`); use one that has, e.g. td3bc")
    family_learner = dict(preset.learner_config) if learner == preset.learner else {}
    x = p.steps_per_epoch if p.steps_per_epoch is not None else preset.steps_per_epoch
    steps_per_epoch = overrides.get("steps_per_epoch", x)
    learner_steps = (y_table[learner] if m.updates_per_transition is None
                     else m.updates_per_transition * steps_per_epoch)
    fields = dict(
        task=task, method=method, learner=learner, seed=seed, protocol=protocol,
        epochs=p.epochs if p.epochs is not None else preset.epochs_for(task), steps_per_epoch=x,
        offline_steps=p.offline_steps, learner_steps_per_epoch=learner_steps,
        model=model_name, model_fit_steps=p.model_fit_steps, model_refit_steps=p.model_refit_steps,
        refit_recent_fraction=p.refit_recent_fraction, eval_episodes=p.eval_episodes,
        agent=make_agent_config(m, preset.agent_defaults(ldef.stochastic), **(agent_overrides or {})),
        learner_config=ldef.config_cls(**{**family_learner, **dict(m.learner_defaults),
                                          **(learner_overrides or {})}),
        model_config=mdef.config_cls(**model_params), update_every=p.update_every,
    )
    unknown = set(overrides) - set(fields) - {"num_samples", "dataset_seed", "train_chunk",
                                              "learner_online_fraction", "variant"}
    if unknown:
        raise ValueError(f"unknown experiment field(s) {sorted(unknown)}")
    fields.update(overrides)
    return ExperimentConfig(**fields)
