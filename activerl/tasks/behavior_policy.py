"""A trained behaviour policy as a small file, run in NumPy: the medium datasets' data source.

A shipped policy is two files in `activerl/tasks/behavior_policies/`:

| file              | holds                                                                   |
|-------------------|-------------------------------------------------------------------------|
| `<name>.msgpack`  | the SAC actor's Dense kernels and biases, in layer order                |
| `<name>.json`     | the SAC config, the DataSpec, the env, provenance (command, seed, steps,|
|                   | evaluation) and the SHA-256 of the msgpack file, checked on load        |

The actor is SAC's tanh-Gaussian MLP (`TanhGaussianActor`: ReLU hidden layers, a last layer
giving [mean, log_std] in unit action space). `act` runs it in NumPy, so data generation needs
no JAX and a batch of envs costs one small matmul chain per step (set OPENBLAS_NUM_THREADS=1:
threaded BLAS makes these tiny matmuls many times slower).
"""

from __future__ import annotations

import dataclasses
import hashlib
import importlib.resources
import json
import os
from pathlib import Path

import flax.serialization
import numpy as np

from activerl.datasets.scaling import env_actions, standardise
from activerl.datasets.transitions import DataSpec
from activerl.files import atomic_write_bytes, atomic_write_json, read_json

FORMAT_VERSION = 1
SHIPPED_PACKAGE = "activerl.tasks.behavior_policies"


@dataclasses.dataclass(frozen=True)
class BehaviorPolicy:
    layers: tuple[tuple[np.ndarray, np.ndarray], ...]  # (kernel [in, out], bias [out]) per Dense layer
    spec: DataSpec  # obs/act dims, action bounds, observation statistics
    normalize_obs: bool  # standardise observations with spec's statistics before the MLP
    log_std_min: float
    log_std_max: float
    env: str  # locomotion env name, e.g. "hopper"
    info: dict  # config, provenance and evaluation, as stored in the JSON file

    def __post_init__(self):
        if not self.layers:
            raise ValueError(f"behaviour policy for {self.env}: no layers")
        n_in, n_out = self.layers[0][0].shape[0], self.layers[-1][0].shape[1]
        if n_in != self.spec.obs_dim or n_out != 2 * self.spec.act_dim:
            shapes = [w.shape for w, _ in self.layers]
            raise ValueError(f"behaviour policy for {self.env}: layer shapes {shapes} do not map "
                             f"obs {self.spec.obs_dim} to 2 x act {self.spec.act_dim}")

    def _mean_log_std(self, obs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        x = np.asarray(obs, np.float32)
        if x.ndim != 2 or x.shape[1] != self.spec.obs_dim:
            raise ValueError(f"Expect observations of shape [B, {self.spec.obs_dim}], actually: {x.shape}")
        if self.normalize_obs:
            x = standardise(x, self.spec.obs_mean, self.spec.obs_std)
        for w, b in self.layers[:-1]:
            x = np.maximum(x @ w + b, 0.0)
        w, b = self.layers[-1]
        mean, log_std = np.split(x @ w + b, 2, axis=-1)
        return mean, np.clip(log_std, self.log_std_min, self.log_std_max)

    def act(self, obs: np.ndarray, rng: np.random.Generator | None = None) -> np.ndarray:
        """Actions [B, A] within the bounds: tanh(mean) if `rng` is None, else a policy sample."""
        mean, log_std = self._mean_log_std(obs)
        u = mean if rng is None else mean + np.exp(log_std) * rng.standard_normal(mean.shape, np.float32)
        return env_actions(self.spec, np.tanh(u)).astype(np.float32)

    # --- files ---
    def save(self, directory: str | os.PathLike, name: str) -> tuple[Path, Path]:
        directory = Path(directory)
        weights = {str(i): {"kernel": np.asarray(w, np.float32), "bias": np.asarray(b, np.float32)}
                   for i, (w, b) in enumerate(self.layers)}
        blob = flax.serialization.msgpack_serialize(weights)
        wpath, jpath = directory / f"{name}.msgpack", directory / f"{name}.json"
        atomic_write_bytes(wpath, blob)
        atomic_write_json(jpath, {
            **self.info, "format_version": FORMAT_VERSION, "env": self.env, "spec": self.spec.to_dict(),
            "normalize_obs": self.normalize_obs, "log_std_min": self.log_std_min,
            "log_std_max": self.log_std_max, "weights_file": wpath.name,
            "weights_sha256": hashlib.sha256(blob).hexdigest()})
        return wpath, jpath

    @staticmethod
    def load(json_path: str | os.PathLike) -> BehaviorPolicy:
        jpath = Path(json_path)
        meta = read_json(jpath)
        for key in ("format_version", "env", "spec", "normalize_obs", "log_std_min", "log_std_max",
                    "weights_file", "weights_sha256"):
            if key not in meta:
                raise ValueError(f"{jpath}: field `{key}` is missing")
        if meta["format_version"] != FORMAT_VERSION:
            raise ValueError(f"{jpath}: field `format_version` is {meta['format_version']}, "
                             f"this activerl reads {FORMAT_VERSION}")
        wpath = jpath.with_name(meta["weights_file"])
        if not wpath.is_file():
            raise FileNotFoundError(f"{jpath}: its weights file {wpath} is missing")
        blob = wpath.read_bytes()
        if hashlib.sha256(blob).hexdigest() != meta["weights_sha256"]:
            raise ValueError(f"{wpath}: contents do not match `weights_sha256` in {jpath} "
                             f"(changed or corrupt)")
        raw = flax.serialization.msgpack_restore(blob)
        try:
            layers = tuple((np.asarray(raw[str(i)]["kernel"]), np.asarray(raw[str(i)]["bias"]))
                           for i in range(len(raw)))
        except KeyError as e:
            raise ValueError(f"{wpath}: layers must be numbered 0..{len(raw) - 1}, missing {e}") from e
        # `info` keeps the provenance and the weights' digest (datasets record it).
        info = {k: v for k, v in meta.items() if k not in (
            "format_version", "env", "spec", "normalize_obs", "log_std_min", "log_std_max", "weights_file")}
        return BehaviorPolicy(layers=layers, spec=DataSpec.from_dict(meta["spec"]),
                              normalize_obs=bool(meta["normalize_obs"]),
                              log_std_min=float(meta["log_std_min"]), log_std_max=float(meta["log_std_max"]),
                              env=meta["env"], info=info)

    @staticmethod
    def from_sac(state, env: str, info: dict) -> BehaviorPolicy:
        """The actor of a (single-seed) SAC state; `info` is stored with it (provenance)."""
        import dataclasses as dc

        params = state.actor["params"]["MLP_0"]
        names = sorted(params, key=lambda k: int(k.split("_")[1]))  # Dense_0, Dense_1, ...
        layers = tuple((np.asarray(params[n]["kernel"], np.float32),
                        np.asarray(params[n]["bias"], np.float32)) for n in names)
        cfg = state.config
        return BehaviorPolicy(layers=layers, spec=state.spec, normalize_obs=cfg.normalize_obs,
                              log_std_min=cfg.log_std_min, log_std_max=cfg.log_std_max, env=env,
                              info={"sac_config": dc.asdict(cfg), **info})


def shipped_policy_path(name: str) -> Path:
    """Where the shipped policy `name` (e.g. "hopper-medium") lives: its JSON file."""
    return Path(str(importlib.resources.files(SHIPPED_PACKAGE) / f"{name}.json"))


def load_shipped(name: str) -> BehaviorPolicy:
    path = shipped_policy_path(name)
    if not path.is_file():
        env = name.removesuffix("-medium")
        raise FileNotFoundError(
            f"no shipped behaviour policy {name!r} at {path}; train and export it with "
            f"`activerl behavior train {env}` then `activerl behavior export {env}`")
    return BehaviorPolicy.load(path)


def read_shipped_info(name: str) -> dict:
    return json.loads(shipped_policy_path(name).read_text())
