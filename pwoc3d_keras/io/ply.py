"""PLY point clouds (binary little-endian) of 3D points with colours and motion."""

import numpy as np

from pwoc3d_keras.io.atomic import atomic_open


def write_ply(path, points, colors=None, motion=None, valid=None):
    """Write 3D points as a binary little-endian PLY point cloud, atomically.

    `points` `(..., 3)` in metres, e.g. `(height, width, 3)`; optional
    `colors` `(..., 3)` RGB, uint8 or float in [0, 1] (stored as
    round(255 * c)); optional `motion` `(..., 3)` stored as float properties
    `vx vy vz`; optional `valid` `(...)` selecting the points to write
    (default: those whose point and motion are finite). Vertex properties:
    `float x y z`, then `uchar red green blue`, then `float vx vy vz`.
    Returns the number of vertices written. Raises ValueError on mismatched
    shapes or on a non-finite point or motion that `valid` selects.
    """
    points = _vectors(points, "points")
    arrays = {"points": points}
    if colors is not None:
        arrays["colors"] = _colors(colors, points.shape)
    if motion is not None:
        arrays["motion"] = _vectors(motion, "motion", points.shape)
    keep = _kept_vertices(points, arrays.get("motion"), valid)
    vertices = _vertex_records(arrays, keep)
    with atomic_open(path, "wb") as f:
        f.write(_ply_header(vertices.dtype, len(vertices)))
        f.write(vertices.tobytes())
    return len(vertices)


def _vectors(array, name, shape=None):
    """`array` as float64 `(..., 3)`, matching `shape` if given."""
    array = np.asarray(array, dtype=np.float64)
    if array.ndim < 1 or array.shape[-1] != 3 or (shape is not None and array.shape != shape):
        expected = "(..., 3)" if shape is None else str(shape)
        raise ValueError(f"{name}: expected shape {expected}, got {array.shape}")
    return array


def _colors(colors, shape):
    """Colours as uint8 `shape` `(..., 3)`; floats must lie in [0, 1]."""
    colors = np.asarray(colors)
    if colors.shape != shape:
        raise ValueError(f"colors: expected shape {shape}, got {colors.shape}")
    if colors.dtype == np.uint8:
        return colors
    colors = colors.astype(np.float64)
    if not np.all(np.isfinite(colors)) or colors.min(initial=0) < 0 or colors.max(initial=0) > 1:
        raise ValueError("colors: float colours must lie in [0, 1] without NaN")
    return np.round(255 * colors).astype(np.uint8)


def _kept_vertices(points, motion, valid):
    """Flat boolean mask of the vertices to write."""
    finite = np.all(np.isfinite(points), axis=-1)
    if motion is not None:
        finite &= np.all(np.isfinite(motion), axis=-1)
    if valid is None:
        return finite.reshape(-1)
    valid = np.asarray(valid)
    if valid.shape != points.shape[:-1]:
        raise ValueError(f"valid: expected shape {points.shape[:-1]}, got {valid.shape}")
    valid = valid.astype(bool)
    if np.any(valid & ~finite):
        raise ValueError(f"{int(np.sum(valid & ~finite))} points marked valid have a NaN or infinite value")
    return valid.reshape(-1)


def _vertex_records(arrays, keep):
    """Packed structured records, one per kept vertex, in PLY property order."""
    fields = [("x", "<f4"), ("y", "<f4"), ("z", "<f4")]
    columns = {"points": ("x", "y", "z")}
    if "colors" in arrays:
        fields += [("red", "u1"), ("green", "u1"), ("blue", "u1")]
        columns["colors"] = ("red", "green", "blue")
    if "motion" in arrays:
        fields += [("vx", "<f4"), ("vy", "<f4"), ("vz", "<f4")]
        columns["motion"] = ("vx", "vy", "vz")
    records = np.empty(int(keep.sum()), dtype=np.dtype(fields))
    for key, names in columns.items():
        flat = arrays[key].reshape(-1, 3)[keep]
        for i, name in enumerate(names):
            records[name] = flat[:, i]
    return records


def _ply_header(dtype, count):
    """ASCII PLY header declaring `count` vertices with the fields of `dtype`."""
    ply_types = {np.dtype("<f4"): "float", np.dtype("u1"): "uchar"}
    lines = ["ply", "format binary_little_endian 1.0", "comment written by pwoc3d_keras", f"element vertex {count}"]
    lines += [f"property {ply_types[dtype.fields[name][0]]} {name}" for name in dtype.names]
    lines.append("end_header")
    return ("\n".join(lines) + "\n").encode("ascii")
