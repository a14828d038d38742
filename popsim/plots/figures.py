"""Figures for papers (matplotlib): gradient and jet velocity against the aortic opening area
with the population's median and 5-95% band, per-group distributions, one beat's waveforms with
the pressure-volume loop, Sobol indices, a calibration's fit and posterior.

Every figure function returns a matplotlib Figure and writes nothing; ``save`` writes one as
PNG, SVG or PDF by the file's suffix. Population figures carry a caption with n, the valve model
and the seed (``population_caption``). Figures are made with ``Figure()``, not pyplot, so a
figure that is never saved holds no global state.

One module per family, this one naming them all: popsim.plots.style (backend, formats,
labels, colours, ``save``, captions), gradient_area (``gradient_vs_area``), groups
(``distributions``), beat (``waveforms``), sobol (``sobol_bars``), calibration
(``population_fit``, ``corner``); the trial's figures are popsim.plots.trial.
"""

from __future__ import annotations

from popsim.plots.style import (  # noqa: F401
    DPI, FORMATS, KNOWN_ORDER, OUTPUT_LABELS, THRESHOLD_COLOR, _caption, _areas_repeat, _seed,
    ok_members, population_caption, save,
)
from popsim.plots.gradient_area import (  # noqa: F401
    AREA_LABEL, CLASS_COLORS, MAX_POINTS, MAX_WINDOW, MIN_WINDOW, gradient_vs_area,
)
from popsim.plots.groups import DISTRIBUTION_COLUMNS, box_statistics, distributions  # noqa: F401
from popsim.plots.beat import EVENT_STYLES, OPEN_FRACTION, WAVE_COLORS, waveforms  # noqa: F401
from popsim.plots.sobol import sobol_bars  # noqa: F401
from popsim.plots.calibration import corner, population_fit  # noqa: F401
