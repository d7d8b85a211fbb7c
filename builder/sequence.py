"""Time series as MCAP files, openable in Foxglove.

Messages are JSON with JSON-schema schemas (no code generation needed to read
them). Point clouds use Foxglove's ``foxglove.PointCloud`` (``x y z normal_x
normal_y normal_z`` as little-endian float32, 24-byte stride, base64 in JSON), the
drawing ``foxglove.CompressedImage`` (png), and a step channel carries what
happened at each step. Time is synthetic and deterministic: step ``i`` at ``i``
seconds, so two runs give identical bytes.

:func:`write_sequence` records a furniture's correct assembly order;
:class:`EpisodeWriter` is the general writer (RL episodes: cloud per step, the
goal drawing, actions and rewards).
"""

from __future__ import annotations

import base64
import contextlib
import json
import os
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

from builder.errors import DatasetError
from builder.store import atomic_path

FRAME_ID = "furniture"
#: MCAP profile and library strings: fixed, so bytes do not follow the mcap version.
PROFILE = ""
LIBRARY = "assembly2d"

_TIME = {
    "type": "object",
    "title": "time",
    "properties": {
        "sec": {"type": "integer", "minimum": 0},
        "nsec": {"type": "integer", "minimum": 0, "maximum": 999999999},
    },
}
_VECTOR3 = {
    "title": "foxglove.Vector3",
    "type": "object",
    "properties": {k: {"type": "number"} for k in "xyz"},
    "required": list("xyz"),
}
_QUATERNION = {
    "title": "foxglove.Quaternion",
    "type": "object",
    "properties": {k: {"type": "number"} for k in "xyzw"},
    "required": list("xyzw"),
}
_NUMERIC_TYPES = [
    "UNKNOWN",
    "UINT8",
    "INT8",
    "UINT16",
    "INT16",
    "UINT32",
    "INT32",
    "FLOAT32",
    "FLOAT64",
]
FLOAT32 = _NUMERIC_TYPES.index("FLOAT32")

#: foxglove.PointCloud, as Foxglove publishes it (core fields).
POINT_CLOUD_SCHEMA = {
    "title": "foxglove.PointCloud",
    "description": "A collection of N-dimensional points with additional fields (normals)",
    "type": "object",
    "properties": {
        "timestamp": _TIME,
        "frame_id": {"type": "string"},
        "pose": {
            "title": "foxglove.Pose",
            "type": "object",
            "properties": {"position": _VECTOR3, "orientation": _QUATERNION},
            "required": ["position", "orientation"],
        },
        "point_stride": {"type": "integer", "minimum": 0},
        "fields": {
            "type": "array",
            "items": {
                "title": "foxglove.PackedElementField",
                "type": "object",
                "properties": {
                    "name": {"type": "string"},
                    "offset": {"type": "integer", "minimum": 0},
                    "type": {
                        "title": "foxglove.NumericType",
                        "oneOf": [{"title": t, "const": i} for i, t in enumerate(_NUMERIC_TYPES)],
                    },
                },
                "required": ["name", "offset", "type"],
            },
        },
        "data": {"type": "string", "contentEncoding": "base64"},
    },
    "required": ["timestamp", "frame_id", "pose", "point_stride", "fields", "data"],
}

#: foxglove.CompressedImage (core fields).
COMPRESSED_IMAGE_SCHEMA = {
    "title": "foxglove.CompressedImage",
    "description": "A compressed image",
    "type": "object",
    "properties": {
        "timestamp": _TIME,
        "frame_id": {"type": "string"},
        "data": {"type": "string", "contentEncoding": "base64"},
        "format": {"type": "string"},
    },
    "required": ["timestamp", "frame_id", "data", "format"],
}

#: One step of a furniture's correct assembly order.
ASSEMBLY_STEP_SCHEMA = {
    "title": "assembly2d.AssemblyStep",
    "description": "One step of the correct assembly order: the part placed and the state reached",
    "type": "object",
    "properties": {
        "timestamp": _TIME,
        "step": {"type": "integer", "minimum": 0},
        "part": {"type": "integer", "minimum": 0},
        "part_name": {"type": "string"},
        "state_id": {"type": "string"},
        "kind": {"type": "string", "enum": ["complete", "incomplete", "misassembled"]},
        "label": {"type": "integer"},
        "n_placed": {"type": "integer", "minimum": 1},
        "placed": {"type": "array", "items": {"type": "integer"}},
    },
    "required": ["timestamp", "step", "part", "state_id", "kind", "n_placed"],
}

#: A generic episode step: any JSON object with at least a step index.
EPISODE_STEP_SCHEMA = {
    "title": "assembly2d.EpisodeStep",
    "description": "One environment step: action, reward, termination and any extra fields",
    "type": "object",
    "properties": {
        "timestamp": _TIME,
        "step": {"type": "integer", "minimum": 0},
        "action": {},
        "reward": {"type": "number"},
        "terminated": {"type": "boolean"},
        "truncated": {"type": "boolean"},
    },
    "required": ["timestamp", "step"],
}


def _json(obj) -> bytes:
    def default(o):
        if isinstance(o, np.generic):
            return o.item()
        if isinstance(o, np.ndarray):
            return o.tolist()
        raise TypeError(f"{type(o).__name__} is not JSON serializable")

    return json.dumps(obj, sort_keys=True, separators=(",", ":"), default=default).encode()


def _stamp(t_ns: int) -> dict:
    return {"sec": t_ns // 1_000_000_000, "nsec": t_ns % 1_000_000_000}


def pointcloud_message(
    points: np.ndarray, normals: np.ndarray | None, t_ns: int, frame_id=FRAME_ID
):
    """A ``foxglove.PointCloud`` message (dict).

    Parameters
    ----------
    points : (n, 3) float
    normals : (n, 3) float, optional
        Packed as ``normal_x normal_y normal_z`` after the position.
    t_ns : int
        Timestamp, nanoseconds.
    """
    names = ["x", "y", "z"]
    cols = [np.asarray(points, dtype="<f4").reshape(-1, 3)]
    if normals is not None:
        names += ["normal_x", "normal_y", "normal_z"]
        cols.append(np.asarray(normals, dtype="<f4").reshape(-1, 3))
    packed = np.ascontiguousarray(np.concatenate(cols, axis=1), dtype="<f4")
    return {
        "timestamp": _stamp(t_ns),
        "frame_id": frame_id,
        "pose": {
            "position": {"x": 0.0, "y": 0.0, "z": 0.0},
            "orientation": {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0},
        },
        "point_stride": 4 * len(names),
        "fields": [{"name": n, "offset": 4 * i, "type": FLOAT32} for i, n in enumerate(names)],
        "data": base64.b64encode(packed.tobytes()).decode("ascii"),
    }


def decode_pointcloud(message: Mapping) -> np.ndarray:
    """The float32 fields of a ``foxglove.PointCloud`` written here.

    Returns
    -------
    values : (n, len(fields)) float32
    """
    width = len(message["fields"])
    raw = np.frombuffer(base64.b64decode(message["data"]), dtype="<f4")
    return raw.reshape(-1, width)


class EpisodeWriter:
    """Write one episode (or any step series) as an MCAP file, atomically.

    Channels, under ``prefix``: ``/pointcloud`` (``foxglove.PointCloud``),
    ``/drawing`` (``foxglove.CompressedImage``) and ``/step`` (JSON, ``step_schema``).
    Use as a context manager: the file appears at ``path`` only when the block
    ends without an exception.

    Parameters
    ----------
    path : path-like
    prefix : str
        Topic prefix, e.g. ``"/episode"``.
    step_schema : dict
        JSON schema of the step messages (its ``title`` is the schema name).
    metadata : mapping of str to str, optional
        Written as an MCAP metadata record named ``"assembly2d"``.
    """

    def __init__(
        self,
        path: str | os.PathLike,
        prefix: str = "/episode",
        step_schema: Mapping = EPISODE_STEP_SCHEMA,
        metadata: Mapping[str, str] | None = None,
        frame_id: str = FRAME_ID,
    ):
        self.path = Path(path)
        self.prefix = prefix.rstrip("/")
        self.frame_id = frame_id
        self._step_schema = dict(step_schema)
        self._metadata = {str(k): str(v) for k, v in (metadata or {}).items()}
        self._stack = contextlib.ExitStack()
        self._channels: dict[str, int] = {}
        self._writer = None

    def __enter__(self) -> EpisodeWriter:
        # lazy: only MCAP output needs it
        from mcap.writer import CompressionType, Writer

        tmp = self._stack.enter_context(atomic_path(self.path))
        self._file = self._stack.enter_context(open(tmp, "wb"))
        self._writer = Writer(self._file, compression=CompressionType.ZSTD)
        self._writer.start(profile=PROFILE, library=LIBRARY)
        if self._metadata:
            self._writer.add_metadata("assembly2d", self._metadata)
        return self

    def __exit__(self, exc_type, exc, tb) -> bool:
        if exc_type is None:
            try:
                self._writer.finish()
            except BaseException as err:  # drop the temporary file, keep the error
                self._stack.__exit__(type(err), err, err.__traceback__)
                raise
        return self._stack.__exit__(exc_type, exc, tb)

    def _channel(self, name: str, schema: Mapping) -> int:
        if name not in self._channels:
            sid = self._writer.register_schema(
                name=schema["title"], encoding="jsonschema", data=_json(schema)
            )
            self._channels[name] = self._writer.register_channel(
                topic=f"{self.prefix}/{name}", message_encoding="json", schema_id=sid
            )
        return self._channels[name]

    def _write(self, name: str, schema: Mapping, t_ns: int, message: Mapping) -> None:
        if self._writer is None:
            raise RuntimeError(
                "EpisodeWriter is used as a context manager: with EpisodeWriter(...)"
            )
        self._writer.add_message(
            self._channel(name, schema), log_time=t_ns, data=_json(message), publish_time=t_ns
        )

    def drawing(self, png: bytes, t: float = 0.0) -> None:
        """The goal drawing (PNG bytes) at ``t`` seconds."""
        if not png.startswith(b"\x89PNG\r\n\x1a\n"):
            raise DatasetError(f"{self.path}: the drawing is not PNG data")
        t_ns = _ns(t)
        message = {
            "timestamp": _stamp(t_ns),
            "frame_id": "drawing",
            "data": base64.b64encode(png).decode("ascii"),
            "format": "png",
        }
        self._write("drawing", COMPRESSED_IMAGE_SCHEMA, t_ns, message)

    def pointcloud(self, points: np.ndarray, normals: np.ndarray | None = None, t: float = 0.0):
        """A point cloud (``(n, 3)`` points, optional ``(n, 3)`` normals) at ``t`` seconds."""
        t_ns = _ns(t)
        self._write(
            "pointcloud",
            POINT_CLOUD_SCHEMA,
            t_ns,
            pointcloud_message(points, normals, t_ns, self.frame_id),
        )

    def step(self, step: int, t: float | None = None, **fields) -> None:
        """A step record (``action``, ``reward``, ... as keywords) at ``t`` (default ``step``) s."""
        t_ns = _ns(step if t is None else t)
        self._write(
            "step",
            self._step_schema,
            t_ns,
            {"timestamp": _stamp(t_ns), "step": int(step), **fields},
        )


def _ns(t: float) -> int:
    if not t >= 0:
        raise ValueError(f"time must be >= 0 seconds, got {t}")
    return round(t * 1e9)


def write_sequence(
    path: str | os.PathLike,
    furniture,
    steps: Sequence,
    drawing_png: bytes | None,
    clouds: Sequence[tuple[np.ndarray, np.ndarray]],
) -> Path:
    """Write a furniture's correct assembly order as ``mcap/<furniture>.mcap``.

    Step ``i`` (the state after the ``i``-th placement; step 0 is the seed part
    alone) is at ``i`` seconds on ``/assembly/pointcloud`` and ``/assembly/step``;
    the drawing, if given, is on ``/assembly/drawing`` at 0 s.

    Parameters
    ----------
    path : path-like
    furniture : builder.furniture.Furniture
    steps : sequence of builder.states.AssemblyState
        Each adds exactly one part to the previous one.
    drawing_png : bytes or None
    clouds : sequence of ((n, 3) float32, (n, 3) float32)
        Points and normals of each step's state (normalized frame).
    """
    if len(steps) != len(clouds):
        raise DatasetError(f"{furniture.id}: {len(steps)} steps but {len(clouds)} point clouds")
    metadata = {
        "furniture": furniture.id,
        "class": furniture.cls,
        "license": furniture.license,
        "frame": "normalized frame of the complete furniture (longest side 0.5 m, +z up)",
    }
    path = Path(path)
    previous: set[int] = set()
    with EpisodeWriter(path, "/assembly", ASSEMBLY_STEP_SCHEMA, metadata) as out:
        if drawing_png is not None:
            out.drawing(drawing_png, 0.0)
        for i, (state, (points, normals)) in enumerate(zip(steps, clouds, strict=True)):
            added = sorted(set(state.placed) - previous)
            if len(added) != 1 or not previous <= set(state.placed):
                raise DatasetError(
                    f"{furniture.id}: step {i} ({state.id}) does not add exactly one part"
                )
            previous = set(state.placed)
            out.pointcloud(points, normals, float(i))
            out.step(
                i,
                part=added[0],
                part_name=furniture.parts[added[0]].name,
                state_id=state.id,
                kind=state.kind,
                label=int(state.label),
                n_placed=state.n_placed,
                placed=list(state.placed),
            )
    return path
