"""Uncertainty models; importing this package registers them.

- `representation`: the paper's contrastive representation ensemble (`representation.py`)
- `dynamics`: the reference code's dynamics-model ensemble (`dynamics.py`)
- `rnd`: random network distillation, the novelty baseline (`rnd.py`)

All follow the interface in `protocol.py`; `metrics.disagreement` turns member outputs into scores;
`score_in_chunks` scores many states in bounded-memory chunks.
"""

from activerl.uncertainty import dynamics, representation, rnd  # noqa: F401  (register the models)
from activerl.uncertainty.metrics import METRICS, disagreement
from activerl.uncertainty.protocol import UncertaintyDef, get_uncertainty_model, register, score_in_chunks
from activerl.uncertainty.training import UncertaintyState

__all__ = ["METRICS", "UncertaintyDef", "UncertaintyState", "disagreement", "get_uncertainty_model",
           "register", "score_in_chunks"]
