"""The named choices of the conformity network's head and drawing inputs, torch-free.

Option checks (:mod:`baselines.assemblerl2d.config`, no torch at import) and the network
and image pipeline (:mod:`baselines.models`) read one list each, without an import cycle.
"""

#: How the head sees the drawing feature ``d`` and the cloud feature ``c``
#: (:class:`baselines.models.ConformityNet`): ``"sum"``, ``d + c`` (the thesis);
#: ``"compare"``, ``[d + c, sqrt(dim) * unit(d) * unit(c)]``, the sum and the element-wise
#: product of the unit-length features, whose entries add up to their cosine (the
#: matching features of Mou et al. 2016).
FUSIONS = ("sum", "compare")

#: What :func:`baselines.models.prepare_views` crops before resizing: ``"frame"``, the
#: camera's frame as drawn (the thesis); ``"content"``, a square around the drawing's ink
#: (:func:`baselines.models.crop_to_content`).
DRAWING_CROPS = ("frame", "content")
