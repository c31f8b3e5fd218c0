"""The online recogniser: a window and the object order → pair probabilities, verb, target.

``ActionPrimitiveRecogniser`` runs the trained network on each new window, takes the
marginals (eqs. 4–5), and mode-filters the argmax verb and target slot over the previous
m = 12 steps (eqs. 6–7) with :func:`predict.filtered_step`, the one-step form of
:func:`predict.filtered_outputs` that the batch path (:func:`predict.predict_trial`) uses on
whole recordings (tested equal): the system keeps the last m raw verb and target classes in
its state. The network runs through :class:`model.WindowProbabilities`, the one-window form
of the batch path's ``Recogniser.probabilities`` (tested equal bit for bit). A window with
any NaN (too few valid samples, the first w steps) gives NaN probabilities and an invalid
output — verb and target names "invalid", class -1, confidence NaN — never a guess.

Timing: it samples ``offset_s`` (default 3 ms) after each gaze sample, after the
FeatureExtractor (2 ms). Its output after sample k is the prediction for step k + 1 (the
paper's window t_{i-w} … t_{i-1} predicts t_i).
"""

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import LeafSystem

from gaze_autonomy.features.config import VERB_CLASSES
from gaze_autonomy.recognition.inference import INVALID, MODE_FILTER_STEPS, marginals
from gaze_autonomy.recognition.model import WindowProbabilities
from gaze_autonomy.recognition.predict import filtered_step
from gaze_autonomy.recognition.training import TrainedRecogniser, calibrate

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

    State: discrete ``pair`` (C), ``verb_probabilities`` (4), ``target_probabilities`` (K),
    ``raw`` (2 m: the last m steps' argmax verb classes, then their target classes, oldest
    first, -1 invalid), ``verb`` (1), ``target`` (1), ``confidence`` (1); sampled every
    ``period_s`` from ``offset_s`` on.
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
        if threads is not None:
            import torch

            # One window at a time: a second thread only adds hand-over cost (and on a busy
            # machine far more); this sets torch's process-wide intra-op thread count.
            torch.set_num_threads(threads)
        config = trained.feature_config
        self._prior = trained.class_prior if calibrated else None
        self._network = WindowProbabilities(trained.model)
        self._m = m
        window_size = config.window_steps * config.n_features
        self._n_verbs = len(VERB_CLASSES)
        self._n_targets = len(config.target_names)
        self._support_slot = config.n_target_slots
        n_classes = len(config.class_names)
        self._nan_pair = np.full(n_classes, np.nan)
        self._nan_pair.flags.writeable = False

        self._window = self.DeclareVectorInputPort("window", window_size)
        self._order = self.DeclareAbstractInputPort("object_order", AbstractValue.Make(tuple()))
        self._pair = self.DeclareDiscreteState(np.full(n_classes, np.nan))
        self._verb_p = self.DeclareDiscreteState(np.full(self._n_verbs, np.nan))
        self._target_p = self.DeclareDiscreteState(np.full(self._n_targets, np.nan))
        self._raw = self.DeclareDiscreteState(np.full(2 * m, float(INVALID)))
        self._verb = self.DeclareDiscreteState(np.array([-1.0]))
        self._target = self.DeclareDiscreteState(np.array([-1.0]))
        self._confidence = self.DeclareDiscreteState(np.array([np.nan]))
        self.DeclareStateOutputPort("pair_probabilities", self._pair)
        self.DeclareStateOutputPort("verb_probabilities", self._verb_p)
        self.DeclareStateOutputPort("target_probabilities", self._target_p)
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

    def _sample(self, context, discrete_state) -> None:
        window = self._window.Eval(context)
        if np.isfinite(window).all():
            # TrainedRecogniser.predict_proba of this one window (float32, then float64).
            pair = self._network(window.astype(np.float32))
            if self._prior is not None:
                pair = calibrate(pair, self._prior)
            pair = pair.astype(float)
        else:
            pair = self._nan_pair
        verb_p, target_p = marginals(pair, self._n_verbs)
        m = self._m
        raw = context.get_discrete_state(self._raw).get_value().astype(int).tolist()
        verb_raw, target_raw, verb, target, confidence = filtered_step(
            verb_p, target_p, raw[:m], raw[m:])
        discrete_state.set_value(self._pair, pair)
        discrete_state.set_value(self._verb_p, verb_p)
        discrete_state.set_value(self._target_p, target_p)
        discrete_state.set_value(self._raw, raw[1:m] + [verb_raw] + raw[m + 1:] + [target_raw])
        discrete_state.set_value(self._verb, [float(verb)])
        discrete_state.set_value(self._target, [float(target)])
        discrete_state.set_value(self._confidence, [float(confidence)])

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
