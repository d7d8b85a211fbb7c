"""``linedraw``: a learned conformity baseline that redraws the cloud as a line drawing.

The drawings are line drawings of furniture (:mod:`builder.render`): outlines, the edges
of each part, the lines where parts meet. A cloud's outline alone misses the lines
inside it, and those are what tell a right attach from a wrong one in most assembly
decisions. This baseline learns to draw them from the cloud:

1. the cloud is splatted at an azimuth of the view protocol as oriented disks
   (:mod:`~.splat`: coverage, depth, normal; pixel-aligned with that view's drawing);
2. a small fully convolutional network (:mod:`~.net`) predicts the drawing's line
   pixels from the splat. It is trained on training states redrawn by the dataset's own
   renderer from their USD meshes and poses at random azimuths of the training split:
   free supervision, no labels and nothing of the test furniture;
3. a pair's score compares the predicted lines with the given drawing as the privileged
   ``redraw2d`` reward compares a true redrawing: ``phi = recall_weight * recall -
   distance`` (:func:`builder.difficulty.distance_and_recall`), the best over the
   split's azimuths, through a logistic.

At scoring time it reads only the drawing and the cloud (its training reads the
training states' meshes, as every trained baseline reads its training data). Modules:
:mod:`~.splat` (inputs), :mod:`~.net` (network), :mod:`~.baseline` (settings, training,
scoring, checkpoints), :mod:`~.model_card`; one way: baseline -> net -> splat,
baseline -> model_card.
"""

from baselines.linedraw.baseline import SETTINGS, LineDraw, Settings

__all__ = ["SETTINGS", "LineDraw", "Settings"]
