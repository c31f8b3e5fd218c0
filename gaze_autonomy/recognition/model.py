"""The paper's recogniser network: one LSTM (64), three dense layers (30), a 16-way softmax.

minGPT-style: a config dataclass, ``forward(x, targets=None) -> (logits, loss)``, shapes in
the comments. The input normalisation (fitted on the training windows) and the mask of the
classes seen in training live in the module as buffers, so a checkpoint is self-contained and
a caller feeds raw windows. Classes never seen in training get logit −∞ (probability 0):
the paper's "verb-TO pairs that never occur during the training process … can be easily
eliminated".
"""

import random
from dataclasses import asdict, dataclass

import numpy as np
import torch
from torch import nn
from torch.nn import functional as F


@dataclass(frozen=True)
class RecogniserConfig:
    """Network shape (the paper's: LSTM 64, three dense 30, dropout 0.3)."""

    n_features: int = 25
    n_classes: int = 16
    lstm_hidden: int = 64
    dense: int = 30
    n_dense: int = 3
    dropout: float = 0.3

    def to_json(self) -> dict:
        return asdict(self)


def set_seed(seed: int) -> None:
    """Seeds Python, numpy and torch (CPU) for a reproducible run."""
    random.seed(seed)
    np.random.seed(seed % 2**32)
    torch.manual_seed(seed)


class Recogniser(nn.Module):
    """LSTM → dense × n_dense → logits over the verb × target pairs."""

    def __init__(self, config: RecogniserConfig):
        super().__init__()
        self.config = config
        self.lstm = nn.LSTM(config.n_features, config.lstm_hidden, batch_first=True)
        sizes = [config.lstm_hidden] + [config.dense] * config.n_dense
        self.dense = nn.ModuleList(nn.Linear(a, b) for a, b in zip(sizes, sizes[1:], strict=False))
        self.head = nn.Linear(sizes[-1], config.n_classes)
        self.drop = nn.Dropout(config.dropout)
        self.register_buffer("feature_mean", torch.zeros(config.n_features))
        self.register_buffer("feature_std", torch.ones(config.n_features))
        self.register_buffer("class_mask", torch.ones(config.n_classes, dtype=torch.bool))

    def forward(self, x: torch.Tensor, targets: torch.Tensor | None = None, weight=None):
        """x (B, w, F) raw windows; targets (B,) pair classes → logits (B, C), loss or None."""
        z = (x - self.feature_mean) / self.feature_std  # (B, w, F)
        _, (h, _) = self.lstm(z)  # h (1, B, H): the state after t_{i-1}
        y = self.drop(h[-1])  # (B, H)
        for layer in self.dense:
            y = self.drop(F.relu(layer(y)))  # (B, dense)
        logits = self.head(y).masked_fill(~self.class_mask, float("-inf"))  # (B, C)
        loss = None if targets is None else F.cross_entropy(logits, targets, weight=weight)
        return logits, loss

    def probabilities(self, x: torch.Tensor) -> torch.Tensor:
        """Inference: x (B, w, F) raw windows → pair probabilities (B, C), as ``forward`` in
        eval mode followed by a softmax, with the functional calls only (each module call
        costs tens of µs of Python, which the one-window online step notices)."""
        z = (x - self.feature_mean) / self.feature_std  # (B, w, F)
        _, (h, _) = self.lstm(z)
        y = h[-1]  # (B, H); dropout is the identity in eval mode
        for layer in self.dense:
            y = F.relu(F.linear(y, layer.weight, layer.bias))  # (B, dense)
        logits = F.linear(y, self.head.weight, self.head.bias)
        return torch.softmax(logits.masked_fill(~self.class_mask, float("-inf")), dim=-1)

    def n_params(self) -> int:
        return sum(p.numel() for p in self.parameters())


class WindowProbabilities:
    """:meth:`Recogniser.probabilities` of one window at a time, for the online step.

    The same kernel calls on the same tensors, hence the same numbers
    (tests/test_recognition_systems.py checks them bit for bit), with what the modules redo on
    every call done once here: the LSTM's zero initial state and its weight list, its
    argument checks, the inverted class mask (left out when every class was seen: masking
    nothing changes nothing), the module attribute look-ups. It holds the model's tensors, so
    in-place weight updates (``load_state_dict``) are seen; a replaced submodule is not.
    """

    def __init__(self, model: Recogniser):
        lstm = model.lstm
        if lstm.num_layers != 1 or lstm.bidirectional or lstm.proj_size or not lstm.batch_first:
            raise ValueError("WindowProbabilities takes the Recogniser's one-layer LSTM")
        self._shape = (1, -1, lstm.input_size)
        self._mean, self._std = model.feature_mean, model.feature_std
        h0 = torch.zeros(1, 1, lstm.hidden_size)
        self._hx = (h0, torch.zeros_like(h0))
        self._lstm_weights = lstm.all_weights[0]  # w_ih, w_hh, b_ih, b_hh
        self._lstm_bias = lstm.bias
        self._dense = [(layer.weight, layer.bias) for layer in model.dense]
        self._head = (model.head.weight, model.head.bias)
        self._unseen = None if bool(model.class_mask.all()) else ~model.class_mask

    def __call__(self, x: np.ndarray) -> np.ndarray:
        """(C,) float32 pair probabilities of one raw float32 window x (w, F) or (1, w, F)."""
        with torch.inference_mode():
            z = (torch.from_numpy(x).reshape(self._shape) - self._mean) / self._std
            # nn.LSTM's own call in eval mode: (input, hx, weights, has_biases, num_layers,
            # dropout, train, bidirectional, batch_first) -> (output, h, c).
            _, h, _ = torch.lstm(z, self._hx, self._lstm_weights, self._lstm_bias, 1, 0.0,
                                 False, False, True)
            y = h[0]  # (1, H)
            for weight, bias in self._dense:
                y = F.relu(F.linear(y, weight, bias))
            logits = F.linear(y, *self._head)
            if self._unseen is not None:
                logits = logits.masked_fill(self._unseen, float("-inf"))
            return torch.softmax(logits, dim=-1)[0].numpy()
