"""The online recogniser: a window and the object order → pair probabilities, verb, target.

``ActionPrimitiveRecogniser`` runs the trained network on each new window, takes the
marginals (eqs. 4–5), and mode-filters the argmax verb and target slot over the previous
m = 12 steps (eqs. 6–7) with :func:`predict.filtered_outputs`, the function the batch path
(:func:`predict.predict_trial`) uses on whole recordings: the system keeps the last m + 1
marginals in its state and takes that function's last row. A window with any NaN (too few
valid samples, the first w steps) gives NaN probabilities and an invalid output — verb and
target names "invalid", class -1, confidence NaN — never a guess.

Timing: it samples ``offset_s`` (default 3 ms) after each gaze sample, after the
FeatureExtractor (2 ms). Its output after sample k is the prediction for step k + 1 (the
paper's window t_{i-w} … t_{i-1} predicts t_i).
"""

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import LeafSystem

from gaze_autonomy.features.config import VERB_CLASSES
from gaze_autonomy.recognition.inference import MODE_FILTER_STEPS, marginals
from gaze_autonomy.recognition.predict import filtered_outputs
from gaze_autonomy.recognition.training import TrainedRecogniser

DEFAULT_RECOGNISER_OFFSET_S = 3e-3
DEFAULT_PERIOD_S = 1.0 / 60.0
INVALID_NAME = "invalid"


class ActionPrimitiveRecogniser(LeafSystem):
    """Verb and target-object recognition from the FeatureExtractor's window.

    Input ports:
        window (w · F): the FeatureExtractor's window (NaN when not usable).
        object_order (abstract tuple[str, ...]): the object of each slot (Object 1 … n,
            then the support surface).

    Output ports:
        pair_probabilities (C): the verb × target pair probabilities (C = 16); NaN if invalid.
        verb_probabilities (4), target_probabilities (K = 4): their marginals.
        verb (1), target (1): the filtered verb class and target slot, -1 when invalid.
        verb_name (abstract str): reach, move, set_down, manipulate, or "invalid".
        target_object (abstract str): the filtered target's object name (the support
            surface's name for its slot) in the current ``object_order`` (the extractor's,
            updated in the same step), or "invalid".
        confidence (1): the smaller of the verb and target marginals at the filtered
            classes; NaN when invalid.

    ``threads``: torch's process-wide thread count is set to it (None leaves it alone).
    ``calibrated``: the pair probabilities are the network's class-balanced softmax turned
    into the posterior under the training class frequencies (``TrainedRecogniser.
    predict_proba(calibrated=True)``; the card's ``class_prior``): what a trigger threshold
    needs. Off by default, the paper's output.

    State: discrete ``pair`` (C), ``history`` ((m + 1) · (4 + K) marginals, oldest first),
    ``verb`` (1), ``target`` (1), ``confidence`` (1); sampled every ``period_s`` from
    ``offset_s`` on.
    """

    def __init__(
        self,
        trained: TrainedRecogniser,
        m: int = MODE_FILTER_STEPS,
        period_s: float = DEFAULT_PERIOD_S,
        offset_s: float = DEFAULT_RECOGNISER_OFFSET_S,
        threads: int | None = 1,
        calibrated: bool = False,
    ):
        super().__init__()
        if calibrated:
            trained.require_prior()  # a clear error now, not at the first sample
        self._calibrated = calibrated
        if threads is not None:
            import torch

            # One window at a time: a second thread only adds hand-over cost (and on a busy
            # machine far more); this sets torch's process-wide intra-op thread count.
            torch.set_num_threads(threads)
        config = trained.feature_config
        self._trained = trained
        self._m = m
        self._shape = (1, config.window_steps, config.n_features)
        self._n_verbs = len(VERB_CLASSES)
        self._n_targets = len(config.target_names)
        self._support_slot = config.n_target_slots
        n_classes = len(config.class_names)
        self._n_classes = n_classes
        width = self._n_verbs + self._n_targets

        self._window = self.DeclareVectorInputPort("window", int(np.prod(self._shape)))
        self._order = self.DeclareAbstractInputPort("object_order", AbstractValue.Make(tuple()))
        self._pair = self.DeclareDiscreteState(np.full(n_classes, np.nan))
        self._history = self.DeclareDiscreteState(np.full((m + 1) * width, np.nan))
        self._verb = self.DeclareDiscreteState(np.array([-1.0]))
        self._target = self.DeclareDiscreteState(np.array([-1.0]))
        self._confidence = self.DeclareDiscreteState(np.array([np.nan]))
        self.DeclareStateOutputPort("pair_probabilities", self._pair)
        self.DeclareVectorOutputPort(
            "verb_probabilities", self._n_verbs, self._calc_verb_probs,
            prerequisites_of_calc={self.discrete_state_ticket(self._history)},
        )
        self.DeclareVectorOutputPort(
            "target_probabilities", self._n_targets, self._calc_target_probs,
            prerequisites_of_calc={self.discrete_state_ticket(self._history)},
        )
        self.DeclareStateOutputPort("verb", self._verb)
        self.DeclareStateOutputPort("target", self._target)
        self.DeclareStateOutputPort("confidence", self._confidence)
        self.DeclareAbstractOutputPort(
            "verb_name", lambda: AbstractValue.Make(INVALID_NAME), self._calc_verb_name,
            prerequisites_of_calc={self.discrete_state_ticket(self._verb)},
        )
        self.DeclareAbstractOutputPort(
            "target_object", lambda: AbstractValue.Make(INVALID_NAME), self._calc_target_object,
            prerequisites_of_calc={
                self.discrete_state_ticket(self._target), self._order.ticket(),
            },
        )
        self.DeclarePeriodicDiscreteUpdateEvent(period_s, offset_s, self._sample)

    def _probabilities(self, window: np.ndarray) -> np.ndarray:
        return self._trained.predict_proba(window.reshape(self._shape),
                                           calibrated=self._calibrated)[0]

    def _sample(self, context, discrete_state) -> None:
        window = self._window.Eval(context)
        if np.isfinite(window).all():
            pair = self._probabilities(window).astype(float)
        else:
            pair = np.full(self._n_classes, np.nan)
        verb_p, target_p = marginals(pair, self._n_verbs)
        width = self._n_verbs + self._n_targets
        history = context.get_discrete_state(self._history).get_value().reshape(-1, width)
        history = np.concatenate([history[1:], np.concatenate([verb_p, target_p])[None]])
        _, _, verb, target, confidence = filtered_outputs(
            history[:, : self._n_verbs], history[:, self._n_verbs :], self._m
        )
        discrete_state.set_value(self._pair, pair)
        discrete_state.set_value(self._history, history.ravel())
        discrete_state.set_value(self._verb, [float(verb[-1])])
        discrete_state.set_value(self._target, [float(target[-1])])
        discrete_state.set_value(self._confidence, [float(confidence[-1])])

    def _calc_verb_name(self, context, output) -> None:
        verb = int(context.get_discrete_state(self._verb).get_value()[0])
        output.set_value(VERB_CLASSES[verb] if verb >= 0 else INVALID_NAME)

    def _calc_target_object(self, context, output) -> None:
        target = int(context.get_discrete_state(self._target).get_value()[0])
        if target < 0:
            output.set_value(INVALID_NAME)
            return
        order = self._order.Eval(context)
        output.set_value(order[-1] if target == self._support_slot else order[target])

    def _last_marginals(self, context) -> np.ndarray:
        width = self._n_verbs + self._n_targets
        return context.get_discrete_state(self._history).get_value().reshape(-1, width)[-1]

    def _calc_verb_probs(self, context, output) -> None:
        output.SetFromVector(self._last_marginals(context)[: self._n_verbs])

    def _calc_target_probs(self, context, output) -> None:
        output.SetFromVector(self._last_marginals(context)[self._n_verbs :])
