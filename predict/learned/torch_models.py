"""The learned window regressors of windowed Transformer error compensation, in PyTorch on
the CPU: the Transformer encoder regressor and the MLP baseline of "Design of A Robotic Arm
Error Compensation System Based on the Transformer Model" (UR5, NIST logs; docs/reference.md
§9), with its training recipe.

Transformer: Linear(F -> d_model), sinusoidal positional encoding, a Transformer encoder,
the last time step's hidden state through a linear head to the D targets. MLP: the window
flattened, fully connected layers with ReLU, a linear output. Training: the chronological
split (predict.learned.window_data.SPLIT), MSE on z-scored targets, AdamW with a cosine
learning-rate schedule, mini-batches, gradient-norm clipping, early stopping restoring the
best validation weights (TrainConfig: the source's batch size, epochs and patience).

The source does not give the learning rate, the weight decay, the number of heads and
layers, the feed-forward width, the dropout, the clipping norm or the MLP's layer sizes; the
values in TrainConfig are chosen here (common defaults for an encoder of its width) and
stored in every model file. Mini-batches are drawn in a seeded random order from the
training part only.

Deterministic: the seed fixes the initial weights, dropout and batch order;
torch.use_deterministic_algorithms and a fixed thread count (TrainConfig.threads) fix the
arithmetic, so the same seed and data give byte-identical model files on the same build.

This module imports torch at import time: import it only when a learned model is used
(require_torch() turns a missing torch into predict.learned.window_data.LearnedUnavailable).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from contextlib import contextmanager
from dataclasses import asdict, dataclass

import numpy as np
import torch
from torch import nn

from predict.learned.window_data import LEARNED_KINDS, SPLIT, Scaling, chrono_split


@dataclass(frozen=True)
class TrainConfig:
    """Architecture and training hyper-parameters (the source's where it gives them)."""

    d_model: int = 128  # source: Linear(36 -> 128)
    heads: int = 4
    layers: int = 2
    ff: int = 256
    dropout: float = 0.1
    mlp_hidden: tuple[int, ...] = (256, 128)
    lr: float = 1e-3
    weight_decay: float = 1e-2
    epochs: int = 100  # source: up to 100
    batch: int = 256  # source
    patience: int = 20  # source
    clip_norm: float = 1.0
    threads: int = 1
    split: tuple[float, float, float] = SPLIT

    @classmethod
    def from_dict(cls, d: dict) -> TrainConfig:
        known = {k: v for k, v in d.items() if k in cls.__dataclass_fields__}
        for k in ("mlp_hidden", "split"):
            if k in known:
                known[k] = tuple(known[k])
        return cls(**known)


class PositionalEncoding(nn.Module):
    """Sinusoidal positional encoding (Vaswani et al.), added to the projected inputs."""

    def __init__(self, d_model: int, max_len: int):
        super().__init__()
        pos = torch.arange(max_len, dtype=torch.float32)[:, None]
        div = torch.exp(torch.arange(0, d_model, 2, dtype=torch.float32)
                        * (-math.log(10000.0) / d_model))
        pe = torch.zeros(max_len, d_model)
        pe[:, 0::2] = torch.sin(pos * div)
        pe[:, 1::2] = torch.cos(pos * div)[:, : d_model // 2]
        self.register_buffer("pe", pe, persistent=False)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return x + self.pe[: x.shape[1]]


class WindowTransformer(nn.Module):
    """The source's Transformer encoder regressor over a (batch, width, F) window."""

    def __init__(self, n_features: int, n_targets: int, width: int, cfg: TrainConfig):
        super().__init__()
        self.proj = nn.Linear(n_features, cfg.d_model)
        self.pos = PositionalEncoding(cfg.d_model, width)
        layer = nn.TransformerEncoderLayer(cfg.d_model, cfg.heads, cfg.ff, cfg.dropout,
                                           batch_first=True)
        self.encoder = nn.TransformerEncoder(layer, cfg.layers, enable_nested_tensor=False)
        self.head = nn.Linear(cfg.d_model, n_targets)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        h = self.encoder(self.pos(self.proj(x)))
        return self.head(h[:, -1])


class WindowMLP(nn.Module):
    """The source's MLP baseline: the window flattened into fully connected layers."""

    def __init__(self, n_features: int, n_targets: int, width: int, cfg: TrainConfig):
        super().__init__()
        layers: list[nn.Module] = [nn.Flatten()]
        n = n_features * width
        for h in cfg.mlp_hidden:
            layers += [nn.Linear(n, h), nn.ReLU(), nn.Dropout(cfg.dropout)]
            n = h
        layers.append(nn.Linear(n, n_targets))
        self.net = nn.Sequential(*layers)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.net(x)


MODULES = {"transformer": WindowTransformer, "mlp": WindowMLP}


def build_module(kind: str, n_features: int, n_targets: int, width: int,
                 cfg: TrainConfig) -> nn.Module:
    """An untrained module of the given kind."""
    if kind not in LEARNED_KINDS:
        raise ValueError(f"unknown learned model {kind!r}; choose from {', '.join(LEARNED_KINDS)}")
    return MODULES[kind](n_features, n_targets, width, cfg)


@contextmanager
def deterministic(seed: int, threads: int):
    """Seeded, deterministic CPU arithmetic on `threads` threads; global settings restored."""
    was_det = torch.are_deterministic_algorithms_enabled()
    was_threads = torch.get_num_threads()
    rng = torch.random.get_rng_state()
    torch.manual_seed(seed)
    torch.use_deterministic_algorithms(True)
    torch.set_num_threads(max(1, int(threads)))
    try:
        yield
    finally:
        torch.use_deterministic_algorithms(was_det)
        torch.set_num_threads(was_threads)
        torch.random.set_rng_state(rng)


def _mse(module: nn.Module, X: torch.Tensor, Y: torch.Tensor, batch: int) -> float:
    module.eval()
    with torch.inference_mode():
        se = sum(float(((module(X[i:i + batch]) - Y[i:i + batch]) ** 2).sum())
                 for i in range(0, len(X), batch))
    return se / max(1, Y.numel())


@dataclass
class Trained:
    """A trained module with what its model file keeps: the scaling, the float32 weights,
    the configuration and the record of the fit (epochs, best epoch, losses)."""

    module: nn.Module
    scaling: Scaling
    weights: dict[str, np.ndarray]
    config: dict
    training: dict


def train(kind: str, X: np.ndarray, Y: np.ndarray, cfg: TrainConfig = TrainConfig(),
          seed: int = 0, progress: Callable[[int, int, float], None] | None = None) -> Trained:
    """Train a learned window regressor on (M, width, F) windows and (M, D) targets, in time order.

    Scaling is fitted on the training part; early stopping watches the validation part;
    `training` records the epochs run, the best epoch and the scaled MSE of each part.
    progress(epoch, max_epochs, validation_mse) is called after every epoch.
    """
    X = np.asarray(X, float)
    Y = np.asarray(Y, float)
    tr, va, te = chrono_split(len(X), cfg.split)
    n_tr, n_va = tr.stop - tr.start, va.stop - va.start
    if n_tr < 2 or n_va < 1:
        raise ValueError(f"{len(X)} windows: too few for a {cfg.split} split")
    sc = Scaling.fit(X[tr], Y[tr])
    Zx = torch.from_numpy(sc.x(X).astype(np.float32))
    Zy = torch.from_numpy(((Y - sc.y_mean) / sc.y_std).astype(np.float32))
    with deterministic(seed, cfg.threads):
        module = build_module(kind, X.shape[2], Y.shape[1], X.shape[1], cfg)
        opt = torch.optim.AdamW(module.parameters(), lr=cfg.lr, weight_decay=cfg.weight_decay)
        sched = torch.optim.lr_scheduler.CosineAnnealingLR(opt, T_max=cfg.epochs)
        gen = torch.Generator().manual_seed(seed)
        Xtr, Ytr = Zx[tr], Zy[tr]
        best = (math.inf, 0, None)
        history = []
        epoch = 0
        for epoch in range(1, cfg.epochs + 1):
            module.train()
            order = torch.randperm(n_tr, generator=gen)
            for i in range(0, n_tr, cfg.batch):
                b = order[i:i + cfg.batch]
                opt.zero_grad(set_to_none=True)
                loss = nn.functional.mse_loss(module(Xtr[b]), Ytr[b])
                loss.backward()
                nn.utils.clip_grad_norm_(module.parameters(), cfg.clip_norm)
                opt.step()
            sched.step()
            v = _mse(module, Zx[va], Zy[va], cfg.batch)
            history.append(v)
            if progress is not None:
                progress(epoch, cfg.epochs, v)
            if not math.isfinite(v):
                break
            if v < best[0]:
                best = (v, epoch, {k: t.detach().clone() for k, t in module.state_dict().items()})
            elif epoch - best[1] >= cfg.patience:
                break
        if best[2] is None:
            raise ValueError(f"{kind}: training diverged (validation loss {history[-1]})")
        module.load_state_dict(best[2])
        mse = {"train": _mse(module, Zx[tr], Zy[tr], cfg.batch), "validation": best[0]}
        if te.stop > te.start:
            mse["test"] = _mse(module, Zx[te], Zy[te], cfg.batch)
    weights = {k: t.detach().numpy().astype(np.float32) for k, t in best[2].items()}
    config = {**asdict(cfg), "seed": int(seed), "torch": torch.__version__}
    return Trained(module.eval(), sc, weights, config,
                   {"n_windows": len(X), "epochs_run": epoch, "best_epoch": best[1],
                    "scaled_mse": mse, "validation_history": history})


def _module_of(model) -> nn.Module:
    """The torch module of a window model (predict.learned.model_file.WindowModel), built from
    its weights once and cached on it."""
    mod = getattr(model, "_module", None)
    if mod is None:
        cfg = TrainConfig.from_dict(model.config)
        mod = build_module(model.kind, len(model.features), len(model.targets), model.width, cfg)
        state = {k: torch.from_numpy(np.array(v, dtype=np.float32))
                 for k, v in model.weights.items()}
        try:
            mod.load_state_dict(state)
        except RuntimeError as exc:
            raise ValueError(f"model weights do not fit its configuration ({exc})") from None
        mod.eval()
        model._module = mod
    return mod


def forward(model, Z: np.ndarray) -> np.ndarray:
    """Scaled (M, width, F) windows -> scaled (M, D) outputs of a learned window model."""
    mod = _module_of(model)
    with torch.inference_mode():
        return mod(torch.from_numpy(np.asarray(Z, np.float32))).double().numpy()
