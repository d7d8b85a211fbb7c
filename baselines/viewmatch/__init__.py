"""``viewmatch``: a learned conformity baseline built on the benchmark's camera protocol.

The cloud is projected into the drawing's image plane at every candidate azimuth of the
split (:class:`builder.camera.Camera`) and splatted into depth and normal images
(:mod:`~.render`); a two-branch CNN (:mod:`~.net`) compares the drawing with each
projection, fused on pixel-aligned feature maps, giving one logit per azimuth; the
pair's score pools the azimuths (max, the view pooling of multi-view CNNs). Training
shows each pair at the drawing's own azimuth and a few random others; scoring searches
all azimuths of the split, as the ``silhouette`` baseline does.

Modules: :mod:`~.render` (inputs), :mod:`~.net` (network), :mod:`~.baseline` (settings,
training, scoring, checkpoints), :mod:`~.model_card`; one way: baseline -> net ->
render, baseline -> model_card.
"""

from baselines.viewmatch.baseline import SETTINGS, Settings, ViewMatch

__all__ = ["SETTINGS", "Settings", "ViewMatch"]
