"""Point clouds as arrays: .npy, PCL's .pcd (ascii and binary) and .ply (ascii and binary) files in,
PCL-loadable .pcd out. Numpy only: the PCD and PLY headers are parsed here."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..errors import FdError

SUFFIXES = (".npy", ".pcd", ".ply")
NORMAL_FIELDS = ("normal_x", "normal_y", "normal_z")
# PCD TYPE + SIZE -> numpy scalar type (PCD data is little-endian).
PCD_TYPES = {
    ("F", 4): "<f4", ("F", 8): "<f8",
    ("I", 1): "i1", ("I", 2): "<i2", ("I", 4): "<i4", ("I", 8): "<i8",
    ("U", 1): "u1", ("U", 2): "<u2", ("U", 4): "<u4", ("U", 8): "<u8",
}
PLY_TYPES = {
    "char": "i1", "int8": "i1", "uchar": "u1", "uint8": "u1",
    "short": "i2", "int16": "i2", "ushort": "u2", "uint16": "u2",
    "int": "i4", "int32": "i4", "uint": "u4", "uint32": "u4",
    "float": "f4", "float32": "f4", "double": "f8", "float64": "f8",
}
PLY_FORMATS = {"ascii": None, "binary_little_endian": "<", "binary_big_endian": ">"}


class PointCloudError(FdError):
    """A point-cloud file is missing, of an unknown or unsupported format, malformed, or empty."""


Cloud = tuple[np.ndarray, np.ndarray | None]


def read_cloud(path: str | Path) -> tuple[np.ndarray, np.ndarray | None]:
    """Points (N, 3) float64 and normals (N, 3) or None of a .npy/.pcd/.ply file, rows of non-finite points dropped."""
    p = Path(path)
    suffix = p.suffix.lower()
    if suffix not in SUFFIXES:
        raise PointCloudError(f"{p}: unknown point-cloud format {p.suffix or '(no extension)'!r} "
                              f"(use one of {', '.join(SUFFIXES)})")
    if not p.is_file():
        raise PointCloudError(f"{p}: point-cloud file not found")
    try:
        data = p.read_bytes()
    except OSError as exc:
        raise PointCloudError(f"{p}: cannot read the file ({exc.strerror or exc})") from None
    reader = {".npy": _parse_npy, ".pcd": _parse_pcd, ".ply": _parse_ply}[suffix]
    points, normals = reader(p, data)
    if len(points) == 0:
        raise PointCloudError(f"{p}: empty point cloud (0 points)")
    keep = np.isfinite(points).all(axis=1)
    if not keep.any():
        raise PointCloudError(f"{p}: empty point cloud (none of its {len(points)} points has finite coordinates)")
    points = np.ascontiguousarray(points[keep], dtype=np.float64)
    if normals is not None:
        normals = np.ascontiguousarray(normals[keep], dtype=np.float64)
    return points, normals


def write_pcd(path: str | Path, points: np.ndarray, normals: np.ndarray | None = None, binary: bool = True,
              *, curvature: np.ndarray | None = None) -> None:
    """Write a PCD v0.7 file PCL loads: x y z [normal_x normal_y normal_z curvature (0 unless given)] as F4."""
    pts = np.asarray(points, dtype=np.float64)
    if pts.ndim != 2 or pts.shape[1] != 3:
        raise PointCloudError(f"{path}: points must have shape (N, 3), got {pts.shape}")
    if len(pts) == 0:
        raise PointCloudError(f"{path}: refusing to write an empty point cloud")
    columns = [pts]
    fields = ["x", "y", "z"]
    if normals is not None:
        nrm = np.asarray(normals, dtype=np.float64)
        if nrm.shape != pts.shape:
            raise PointCloudError(f"{path}: normals must have the points' shape {pts.shape}, got {nrm.shape}")
        curv = np.zeros(len(pts)) if curvature is None else np.asarray(curvature, dtype=np.float64)
        if curv.shape != (len(pts),):
            raise PointCloudError(f"{path}: curvature must have shape ({len(pts)},), got {curv.shape}")
        columns += [nrm, curv[:, None]]
        fields += [*NORMAL_FIELDS, "curvature"]
    elif curvature is not None:
        raise PointCloudError(f"{path}: curvature is only written along with normals")
    table = np.hstack(columns).astype("<f4")
    k = len(fields)
    header = (
        "# .PCD v0.7 - Point Cloud Data file format\n"
        "VERSION 0.7\n"
        f"FIELDS {' '.join(fields)}\n"
        f"SIZE {' '.join(['4'] * k)}\n"
        f"TYPE {' '.join(['F'] * k)}\n"
        f"COUNT {' '.join(['1'] * k)}\n"
        f"WIDTH {len(table)}\n"
        "HEIGHT 1\n"
        "VIEWPOINT 0 0 0 1 0 0 0\n"
        f"POINTS {len(table)}\n"
        f"DATA {'binary' if binary else 'ascii'}\n"
    )
    if binary:
        body = table.tobytes()
    else:
        # numpy prints the shortest text that reads back as the same float32; PCL reads "nan" as NaN.
        body = "".join(" ".join(str(v) for v in row) + "\n" for row in table).encode()
    with open(path, "wb") as f:
        f.write(header.encode("ascii") + body)


def _parse_npy(p: Path, data: bytes) -> Cloud:
    """An (N, 3) points or (N, 6) points + normals array."""
    import io

    try:
        arr = np.load(io.BytesIO(data), allow_pickle=False)
    except (ValueError, OSError, EOFError) as exc:
        raise PointCloudError(f"{p}: not a readable .npy array ({exc})") from None
    if arr.dtype.kind not in "fiu" or arr.ndim != 2 or arr.shape[1] not in (3, 6):
        raise PointCloudError(f"{p}: expected a numeric array of shape (N, 3) or (N, 6), "
                              f"got shape {arr.shape} of dtype {arr.dtype}")
    arr = arr.astype(np.float64)
    return arr[:, :3], (arr[:, 3:] if arr.shape[1] == 6 else None)


def _header_lines(p: Path, data: bytes, last: bytes, kind: str) -> tuple[list[str], int]:
    """The header's lines up to and including the one starting with `last`, and the offset after it."""
    lines = []
    pos = 0
    while True:
        end = data.find(b"\n", pos)
        if end < 0:
            raise PointCloudError(f"{p}: malformed {kind} header (no {last.decode()} line)")
        raw = data[pos:end].strip()
        pos = end + 1
        try:
            line = raw.decode("ascii")
        except UnicodeDecodeError:
            raise PointCloudError(f"{p}: malformed {kind} header (non-text bytes before {last.decode()})") from None
        lines.append(line)
        if raw.split()[:1] == [last]:
            return lines, pos


def _parse_pcd(p: Path, data: bytes) -> Cloud:
    """A PCL .pcd file, DATA ascii or binary; fields x y z and, where all three are there, normal_x/y/z."""
    lines, offset = _header_lines(p, data, b"DATA", "PCD")
    head: dict[str, list[str]] = {}
    for line in lines:
        if not line or line.startswith("#"):
            continue
        key, *values = line.split()
        head[key.upper()] = values
    fields = head.get("FIELDS")
    if not fields:
        raise PointCloudError(f"{p}: malformed PCD header (no FIELDS line)")
    k = len(fields)
    sizes, types = head.get("SIZE"), head.get("TYPE")
    counts = head.get("COUNT", ["1"] * k)
    if sizes is None or types is None:
        raise PointCloudError(f"{p}: malformed PCD header (SIZE and TYPE lines are required)")
    if not len(sizes) == len(types) == len(counts) == k:
        raise PointCloudError(f"{p}: malformed PCD header ({k} FIELDS but {len(sizes)} SIZE, {len(types)} TYPE "
                              f"and {len(counts)} COUNT entries)")
    try:
        sizes_i = [int(s) for s in sizes]
        counts_i = [int(c) for c in counts]
        width = int(head["WIDTH"][0]) if "WIDTH" in head else None
        height = int(head["HEIGHT"][0]) if "HEIGHT" in head else 1
        n = int(head["POINTS"][0]) if "POINTS" in head else None
    except (ValueError, IndexError):
        raise PointCloudError(f"{p}: malformed PCD header (SIZE, COUNT, WIDTH, HEIGHT, POINTS must be "
                              "integers)") from None
    if n is None:
        if width is None:
            raise PointCloudError(f"{p}: malformed PCD header (neither POINTS nor WIDTH is given)")
        n = width * height
    elif width is not None and width * height != n:
        raise PointCloudError(f"{p}: malformed PCD header (WIDTH {width} x HEIGHT {height} != POINTS {n})")
    if n < 0 or min(counts_i) < 1:
        raise PointCloudError(f"{p}: malformed PCD header (negative POINTS or COUNT below 1)")
    dtype_fields = []
    for i, (name, t, size, count) in enumerate(zip(fields, types, sizes_i, counts_i, strict=True)):
        scalar = PCD_TYPES.get((t.upper(), size))
        if scalar is None:
            raise PointCloudError(f"{p}: malformed PCD header (field {name!r} has TYPE {t} with SIZE {size})")
        unique = f"f{i}_{name}"
        dtype_fields.append((unique, scalar, (count,)) if count > 1 else (unique, scalar))
    names = {name: f"f{i}_{name}" for i, name in enumerate(fields) if name != "_"}
    for axis in ("x", "y", "z"):
        if axis not in names:
            raise PointCloudError(f"{p}: PCD file has no {axis!r} field (FIELDS {' '.join(fields)})")
    for name in ("x", "y", "z", *NORMAL_FIELDS):
        if name in names and counts_i[fields.index(name)] != 1:
            raise PointCloudError(f"{p}: malformed PCD header (field {name!r} has COUNT "
                                  f"{counts_i[fields.index(name)]}, expected 1)")
    have_normals = [f in names for f in NORMAL_FIELDS]
    if any(have_normals) and not all(have_normals):
        raise PointCloudError(f"{p}: PCD file has only some of normal_x normal_y normal_z "
                              f"(FIELDS {' '.join(fields)})")
    dtype = np.dtype(dtype_fields)
    wanted = ("x", "y", "z", *NORMAL_FIELDS) if all(have_normals) else ("x", "y", "z")
    mode = head["DATA"][0].lower() if head.get("DATA") else ""
    if mode == "binary_compressed":
        raise PointCloudError(f"{p}: PCD 'DATA binary_compressed' is not supported; convert it first, e.g. "
                              f"`pcl_convert_pcd_ascii_binary {p} OUT.pcd 1` (binary)")
    if mode == "binary":
        need = n * dtype.itemsize
        if len(data) - offset < need:
            raise PointCloudError(f"{p}: truncated PCD data ({len(data) - offset} bytes after the header, "
                                  f"{n} points of {dtype.itemsize} bytes need {need})")
        table = np.frombuffer(data, dtype=dtype, count=n, offset=offset)
        cols = {name: table[names[name]].astype(np.float64) for name in wanted}
    elif mode == "ascii":
        tokens = data[offset:].split()
        per_point = sum(counts_i)
        if len(tokens) != n * per_point:
            raise PointCloudError(f"{p}: PCD ascii data has {len(tokens)} values, expected {n} points x "
                                  f"{per_point} values = {n * per_point}")
        try:
            values = np.array(tokens, dtype=np.float64).reshape(n, per_point) if n else np.zeros((0, per_point))
        except ValueError:
            raise PointCloudError(f"{p}: PCD ascii data holds a value that is not a number") from None
        # As PCL does, a value is of its field's type: text written from a float32 reads back as that float32.
        starts = np.cumsum([0, *counts_i])
        cols = {name: values[:, starts[fields.index(name)]].astype(dtype[names[name]].base).astype(np.float64)
                for name in wanted}
    else:
        raise PointCloudError(f"{p}: malformed PCD header (DATA {mode or '(missing)'!r}; "
                              "expected ascii or binary)")
    points = np.stack([cols[a] for a in ("x", "y", "z")], axis=1)
    normals = np.stack([cols[f] for f in NORMAL_FIELDS], axis=1) if all(have_normals) else None
    return points, normals


def _parse_ply(p: Path, data: bytes) -> Cloud:
    """A .ply file (ascii, binary little or big endian): vertex x y z and, where all three are, nx ny nz."""
    if not data.startswith(b"ply"):
        raise PointCloudError(f"{p}: malformed PLY header (the file does not start with 'ply')")
    lines, offset = _header_lines(p, data, b"end_header", "PLY")
    fmt = None
    elements: list[tuple[str, int, list[tuple[str, str, str | None]]]] = []  # name, count, (name, type, list count)
    for line in lines[1:-1]:
        words = line.split()
        if not words or words[0] in ("comment", "obj_info"):
            continue
        try:
            if words[0] == "format":
                fmt = words[1]
            elif words[0] == "element":
                elements.append((words[1], int(words[2]), []))
            elif words[0] == "property" and words[1] == "list":
                elements[-1][2].append((words[4], words[3], words[2]))
            elif words[0] == "property":
                elements[-1][2].append((words[2], words[1], None))
            else:
                raise ValueError(line)
        except (IndexError, ValueError):
            raise PointCloudError(f"{p}: malformed PLY header line {line!r}") from None
    if fmt not in PLY_FORMATS:
        raise PointCloudError(f"{p}: malformed PLY header (format {fmt!r}; expected one of {', '.join(PLY_FORMATS)})")
    for _, _, props in elements:
        for name, t, list_t in props:
            if t not in PLY_TYPES or (list_t is not None and list_t not in PLY_TYPES):
                raise PointCloudError(f"{p}: malformed PLY header (property {name!r} has unknown type)")
    vertex = next((e for e in elements if e[0] == "vertex"), None)
    if vertex is None:
        raise PointCloudError(f"{p}: PLY file has no vertex element")
    _, n, props = vertex
    prop_names = [name for name, _, _ in props]
    for axis in ("x", "y", "z"):
        if axis not in prop_names:
            raise PointCloudError(f"{p}: PLY vertex element has no {axis!r} property")
    has = [a in prop_names for a in ("nx", "ny", "nz")]
    if any(has) and not all(has):
        raise PointCloudError(f"{p}: PLY vertex element has only some of nx ny nz")
    if any(list_t is not None for _, _, list_t in props):
        raise PointCloudError(f"{p}: PLY vertex element has list properties (not supported)")
    endian = PLY_FORMATS[fmt]
    if endian is None:
        rows = [r for r in data[offset:].split(b"\n") if r.strip()]
        skip = 0
        for name, count, _ in elements:
            if name == "vertex":
                break
            skip += count
        body = rows[skip:skip + n]
        try:
            table = np.array([r.split()[:len(props)] for r in body], dtype=np.float64).reshape(-1, len(props))
        except ValueError:
            raise PointCloudError(f"{p}: PLY ascii vertex data is malformed (ragged or not numbers)") from None
        if table.shape != (n, len(props)):
            raise PointCloudError(f"{p}: PLY ascii data has fewer than the {n} vertices its header announces")
        column = {name: table[:, i].astype(PLY_TYPES[t]).astype(np.float64) for i, (name, t, _) in enumerate(props)}
    else:
        for name, count, eprops in elements:
            if name == "vertex":
                break
            offset = _skip_binary_element(p, data, offset, count, eprops, endian)
        dtype = np.dtype([(f"p{i}", endian + PLY_TYPES[t]) for i, (_, t, _) in enumerate(props)])
        if len(data) - offset < n * dtype.itemsize:
            raise PointCloudError(f"{p}: truncated PLY data ({n} vertices of {dtype.itemsize} bytes announced)")
        table = np.frombuffer(data, dtype=dtype, count=n, offset=offset)
        column = {name: table[f"p{i}"].astype(np.float64) for i, name in enumerate(prop_names)}
    points = np.stack([column[a] for a in ("x", "y", "z")], axis=1)
    normals = np.stack([column[a] for a in ("nx", "ny", "nz")], axis=1) if all(has) else None
    return points, normals


def _skip_binary_element(p: Path, data: bytes, offset: int, count: int,
                         props: list[tuple[str, str, str | None]], endian: str) -> int:
    """The offset after `count` binary items of an element that precedes the vertices."""
    if all(list_t is None for _, _, list_t in props):
        return offset + count * sum(np.dtype(PLY_TYPES[t]).itemsize for _, t, _ in props)
    for _ in range(count):
        for _, t, list_t in props:
            item = np.dtype(PLY_TYPES[t]).itemsize
            if list_t is None:
                offset += item
                continue
            length_type = np.dtype(endian + PLY_TYPES[list_t])
            if offset + length_type.itemsize > len(data):
                raise PointCloudError(f"{p}: truncated PLY data")
            length = int(np.frombuffer(data, dtype=length_type, count=1, offset=offset)[0])
            offset += length_type.itemsize + length * item
    return offset
