"""The online feature extractor: the gaze sensor's outputs + hand objects → the next window.

``FeatureExtractor`` keeps the last w steps' channels, gaze objects and validity in discrete
state. At sample k it appends sample k's channels (:func:`windows.fill_step`), ranks the
objects by frequency in GOS(t_{k+1}) = GO(t_{k-w+1}) … GO(t_k), ties to the smaller GOA of
t_k (:func:`indexing.object_order_floats`, the one-step form of the batch path's
:func:`indexing.object_order`), and outputs the window t_{k-w+1} … t_k in that order (the
gather of :func:`windows.window_from_rows`, on rows kept channel-major so that it is one
index on the last axis): the input W(t_{k+1}) of the paper's prediction for the next step,
the batch path's window of step k + 1. Stepped over a recording it gives the batch windows
(:mod:`gaze_autonomy.features.dataset`) exactly.

Timing: it samples ``offset_s`` (default 2 ms) after each gaze sample, after the
GazeObjectSensor (1 ms) has this sample's gaze object, GOA and GOAS (the reason is the
sensor's: simultaneous discrete updates see the pre-update state).
"""

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import LeafSystem

from gaze_autonomy.errors import GazeError, allowed
from gaze_autonomy.features.config import CHANNELS, FeatureConfig
from gaze_autonomy.features.indexing import object_order_floats
from gaze_autonomy.features.windows import (
    GOA_UNKNOWN_RAD,
    N_CHANNELS,
    fill_step,
    slot_columns,
    slot_columns_floats,
)

DEFAULT_EXTRACTOR_OFFSET_S = 2e-3
DEFAULT_PERIOD_S = 1.0 / 60.0


class FeatureExtractor(LeafSystem):
    """The recogniser's input window and the current object order, at the gaze rate.

    Input ports (sensor columns: its targets' objects in order, then the support surface):
        gaze_object_index (1): the GazeObjectSensor's gaze-object column, -1 when none.
        goa (m + 1): gaze object angles (rad), NaN when invalid.
        goas (m + 1): their rates (rad/s), NaN when unknown.
        gaze_valid (1): > 0.5 when this sample's ray was valid.
        hand_objects (2, optional): left and right hand objects as positions in ``objects``,
            -1 for an empty hand; unconnected means both empty. (In the closed loop the
            gripper's object fills the dominant hand's entry.)

    Output ports:
        window (w · F): W(t_{k+1}) row-major (w rows of F features, see FeatureConfig);
            NaN until w samples are in, or when fewer than ``min_valid_fraction`` are valid.
        window_valid (1): 1 when the window is usable.
        object_order (abstract tuple[str, ...]): the object of each slot, Object 1 … n then
            the support surface ('' for an absent slot).

    State: discrete groups ``rows`` (w · 5 · (n + 2): each step's channels, channel-major),
    ``gaze_objects`` (w), ``sample_valid`` (w), ``last_goa`` (n + 1), ``count`` (1),
    ``window`` (w · F), ``window_valid`` (1), ``slots`` (n_feature_objects + 1); sampled every
    ``period_s`` from ``offset_s`` on.
    """

    def __init__(
        self,
        objects: tuple[str, ...],
        sensor_columns: tuple[str, ...],
        config: FeatureConfig | None = None,
        period_s: float = DEFAULT_PERIOD_S,
        offset_s: float = DEFAULT_EXTRACTOR_OFFSET_S,
    ):
        super().__init__()
        config = config or FeatureConfig()
        self._config = config
        objects = tuple(objects)
        support = sensor_columns[-1]
        missing = [name for name in objects if name not in sensor_columns[:-1]]
        if missing:
            raise GazeError(
                f"the gaze sensor does not see {allowed(missing)}; its targets: "
                f"{allowed(sensor_columns)}"
            )
        n, w = len(objects), config.window_steps
        self._n = n
        self._w = w
        # Sensor column → activity code (0..n-1 objects, n the support), -1 for the rest; the
        # last entry serves index -1 (no gaze object).
        to_code = np.full(len(sensor_columns) + 1, -1)
        to_code[[sensor_columns.index(name) for name in objects]] = np.arange(n)
        to_code[len(sensor_columns) - 1] = n
        self._to_code = to_code
        self._columns = np.array([sensor_columns.index(name) for name in objects]
                                 + [len(sensor_columns) - 1])
        self._names = (*objects, support, "")
        self._rows_shape = (w, N_CHANNELS, n + 2)
        # The window's (channel, slot) gather from the rows, feature-major like the batch's.
        self._channels = np.array([CHANNELS.index(c) for c in config.channels])[:, None]
        self._nan_columns = np.full(n + 1, np.nan)
        self._nan_window = np.full(w * config.n_features, np.nan)
        self._nan_columns.flags.writeable = self._nan_window.flags.writeable = False

        m1 = len(sensor_columns)
        self._index = self.DeclareVectorInputPort("gaze_object_index", 1)
        self._goa = self.DeclareVectorInputPort("goa", m1)
        self._goas = self.DeclareVectorInputPort("goas", m1)
        self._valid_in = self.DeclareVectorInputPort("gaze_valid", 1)
        self._hands = self.DeclareVectorInputPort("hand_objects", 2)

        self._rows = self.DeclareDiscreteState(np.zeros(int(np.prod(self._rows_shape))))
        self._gos = self.DeclareDiscreteState(np.full(w, -1.0))
        self._sample_valid = self.DeclareDiscreteState(np.zeros(w))
        self._last_goa = self.DeclareDiscreteState(np.full(n + 1, GOA_UNKNOWN_RAD))
        self._count = self.DeclareDiscreteState(np.zeros(1))
        self._window = self.DeclareDiscreteState(np.full(w * config.n_features, np.nan))
        self._window_valid = self.DeclareDiscreteState(np.zeros(1))
        self._slots = self.DeclareDiscreteState(
            np.asarray(slot_columns(np.arange(n), config.n_feature_objects), dtype=float)
        )
        self.DeclareStateOutputPort("window", self._window)
        self.DeclareStateOutputPort("window_valid", self._window_valid)
        self.DeclareAbstractOutputPort(
            "object_order", lambda: AbstractValue.Make(tuple()), self._calc_order,
            prerequisites_of_calc={self.discrete_state_ticket(self._slots)},
        )
        self.DeclarePeriodicDiscreteUpdateEvent(period_s, offset_s, self._sample)

    @property
    def config(self) -> FeatureConfig:
        return self._config

    def _sample(self, context, discrete_state) -> None:
        state = context.get_discrete_state()
        n, w, config = self._n, self._w, self._config
        valid = self._valid_in.Eval(context)[0] > 0.5
        if valid:
            go_code = int(self._to_code[int(self._index.Eval(context)[0])])
            goa = self._goa.Eval(context)[self._columns]
            goas = self._goas.Eval(context)[self._columns]
        else:
            go_code, goa, goas = -1, self._nan_columns, self._nan_columns
        hands = self._hands.Eval(context) if self._hands.HasValue(context) else (-1.0, -1.0)
        row = fill_step(go_code, goa, goas, (int(hands[0]), int(hands[1])),
                        state.get_value(self._last_goa))
        rows = state.get_value(self._rows).reshape(self._rows_shape)
        rows = np.concatenate([rows[1:], row.T[None]])  # oldest … t_k
        gos = state.get_value(self._gos).tolist()[1:] + [go_code]
        sample_valid = state.get_value(self._sample_valid).tolist()[1:] + [float(valid)]
        count = state.get_value(self._count)[0] + 1
        order = object_order_floats([gos.count(j) for j in range(n)], goa[:n].tolist())
        slots = slot_columns_floats(order, config.n_feature_objects)
        window_ok = count >= w and sum(sample_valid) >= config.min_valid_fraction * w
        # windows.window_from_rows of the rows t_{k-w+1} … t_k and these slots; the rows hold
        # float32 values, as the batch's channels.
        window = rows[:, self._channels, slots].ravel() if window_ok else self._nan_window
        discrete_state.set_value(self._rows, rows.ravel())
        discrete_state.set_value(self._gos, gos)
        discrete_state.set_value(self._sample_valid, sample_valid)
        discrete_state.set_value(self._last_goa, row[: n + 1, 3])
        discrete_state.set_value(self._count, [count])
        discrete_state.set_value(self._window, window)
        discrete_state.set_value(self._window_valid, [float(window_ok)])
        discrete_state.set_value(self._slots, [float(s) for s in slots])

    def _calc_order(self, context, output) -> None:
        slots = context.get_discrete_state(self._slots).get_value().astype(int)
        output.set_value(tuple(self._names[s] for s in slots))
